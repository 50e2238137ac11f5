//! The service's payload path with the real model: the payload parser on arbitrary bytes
//! and, for every payload it accepts, the diagnosis with the model trained on the
//! simulated rig — stateless and with a door's state (commissioned on the rig's healthy
//! operations) — which must not panic and must give a verdict.
#![no_main]

use doorwatch::diagnose::{Diagnoser, DoorModel, Scratch, TrainConfig};
use doorwatch::door::{DoorState, Fleet, HistoryConfig, observation};
use doorwatch::sim::{PlanOptions, SimConfig, Simulator, door_ids, operation_seed};
use doorwatch_server::payload::{PayloadLimits, parse_operation};
use libfuzzer_sys::fuzz_target;
use std::sync::OnceLock;

fn model() -> &'static DoorModel {
    static M: OnceLock<DoorModel> = OnceLock::new();
    M.get_or_init(|| {
        let sim = Simulator::new(SimConfig::default()).expect("sim");
        let specs = PlanOptions {
            operations: 80,
            mix: vec![("normal".into(), 6.0), ("roller".into(), 1.0), ("nut".into(), 1.0)],
            severity: [0.5, 1.0],
            doors: door_ids("3", "R-D").expect("doors"),
            seed: 501,
            ..PlanOptions::default()
        }
        .build()
        .expect("plan");
        let ops: Vec<_> = specs
            .iter()
            .enumerate()
            .map(|(k, s)| {
                let (mut op, _, a) = sim
                    .simulate_operation(s, operation_seed(501, k as u64))
                    .expect("simulate");
                op.label = Some(a.label);
                op
            })
            .collect();
        let mut cfg = TrainConfig::default();
        cfg.estimate.torque_constant = 0.2024;
        cfg.fit(&ops).expect("train")
    })
}

fuzz_target!(|data: &[u8]| {
    let limits = PayloadLimits {
        max_body_bytes: 1 << 20,
        ..PayloadLimits::default()
    };
    let Ok(op) = parse_operation(data, &limits) else {
        return;
    };
    let m = model();
    let d = m.diagnose(&op);
    assert_eq!(d.door_id, op.door_id);
    // The same operation as the next of a fresh door (commissioning) and of a door
    // whose state has seen it once already.
    let fleet = Fleet::new(m, HistoryConfig::default()).expect("fleet");
    let mut state = DoorState::new(&op.door_id);
    let mut scratch = Scratch::default();
    for _ in 0..2 {
        let (d, _report) = fleet.step(&mut state, &op, observation(&op), &mut scratch);
        assert_eq!(d.operation_id, op.operation_id);
    }
});
