//! Feedback becomes training data: a fault class the model was never trained on raises
//! alarms, a maintainer closes them with the class they found, the export of the closed
//! alarms is added to the training set, and the retrained model identifies the class.

use crate::doors::{model, rig, train};
use crate::support::{TestServer, get, post};
use doorwatch::Operation;
use doorwatch::diagnose::{Diagnoser, Verdict};
use doorwatch::sim::{Fault, FaultKind, OperationSpec, SimConfig, Simulator, operation_seed};
use std::sync::Arc;

fn ops(door: &str, fault: Option<f64>, n: usize, seed: u64) -> Vec<Operation> {
    let sim = Simulator::new(SimConfig::default()).expect("sim");
    (0..n)
        .map(|k| {
            let spec = OperationSpec {
                operation_id: format!("{k:03}"),
                door_id: door.into(),
                profile_s: 3.0,
                fault: fault.map(|s| Fault::new(FaultKind::Lubrication, s).expect("fault")),
            };
            sim.simulate_operation(&spec, operation_seed(seed, k as u64))
                .expect("simulate")
                .0
        })
        .collect()
}

#[test]
fn a_class_confirmed_by_maintainers_is_identified_after_retraining() {
    let before = model();
    assert!(!before.classes().iter().any(|c| c == "lubrication"));
    let d: Arc<dyn Diagnoser> = before.clone();
    let s = TestServer::start_engine("learn", |c| c.keep_samples = true, d.into());
    let url = format!("{}/api/v1/operations", s.url);
    for (k, door) in ["L-D1", "L-D2"].iter().enumerate() {
        for op in ops(door, None, 8, 900 + k as u64).into_iter().chain(
            ops(door, Some(0.9), 10, 950 + k as u64)
                .into_iter()
                .map(|mut o| {
                    o.operation_id = format!("f{}", o.operation_id);
                    o
                }),
        ) {
            let a = post(&url, &serde_json::to_vec(&op).expect("json"));
            assert_eq!(a.status, 201, "{}", a.text);
        }
    }
    let open = get(&format!("{}/api/v1/alarms?state=open", s.url));
    let alarms = open.json.as_array().expect("array").clone();
    assert_eq!(alarms.len(), 2, "one alarm per door: {}", open.text);
    for a in &alarms {
        let id = a["alarm_id"].as_i64().expect("id");
        let c = post(
            &format!("{}/api/v1/alarms/{id}/close", s.url),
            br#"{"finding": "lubrication", "note": "guide dry", "by": "maintainer"}"#,
        );
        assert_eq!(c.status, 200, "{}", c.text);
    }
    let export = get(&format!("{}/api/v1/export/labelled", s.url));
    assert_eq!(export.status, 200, "{}", export.text);
    let confirmed: Vec<Operation> = export
        .text
        .lines()
        .map(|l| doorwatch::dataset::parse_operation_json(l.as_bytes()).expect("an operation"))
        .collect();
    let lub = confirmed
        .iter()
        .filter(|o| o.label.as_deref() == Some("lubrication"))
        .count();
    let normal = confirmed
        .iter()
        .filter(|o| o.label.as_deref() == Some("normal"))
        .count();
    assert!(
        lub >= 12,
        "the alarms' fault operations are exported: {lub}"
    );
    assert_eq!(
        normal, 16,
        "the doors' healthy operations before the alarms"
    );

    let mut set = rig();
    set.extend(confirmed);
    let after = train(&set);
    assert!(after.classes().iter().any(|c| c == "lubrication"));
    let held_out = ops("L-D9", Some(0.9), 20, 999);
    let (mut found_before, mut found_after, mut detected) = (0, 0, 0);
    for op in &held_out {
        let a = after.diagnose(op);
        if a.verdict == Verdict::Fault {
            detected += 1;
            found_after += usize::from(a.class == "lubrication");
        }
        found_before += usize::from(before.diagnose(op).class == "lubrication");
    }
    assert_eq!(found_before, 0);
    assert!(detected >= 16, "detected {detected} of 20");
    assert!(
        found_after * 10 >= detected * 8,
        "identified {found_after} of {detected} detected"
    );
}
