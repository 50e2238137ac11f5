//! Integration tests: `sim` (dataset generation through the public API).

use doorwatch::Direction;
use doorwatch::sim::{
    Fault, FaultKind, OperationSpec, PlanOptions, SimConfig, Simulator, operation_seed,
    write_dataset,
};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sim-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn folder_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn write_dataset_is_deterministic_serial_and_parallel() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let plan = PlanOptions {
        operations: 6,
        severity: [0.2, 1.0],
        seed: 11,
        ..PlanOptions::default()
    };
    let specs = plan.build().unwrap();
    let (a, b, c) = (tmp("serial"), tmp("parallel"), tmp("other"));
    let sa = write_dataset(&sim, &specs, 11, &a, false, &|_| {}).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let sb = pool
        .install(|| write_dataset(&sim, &specs, 11, &b, true, &|_| {}))
        .unwrap();
    assert_eq!(sa, sb);
    assert_eq!(sa.operations, 6);
    assert_eq!(sa.strokes, 12);
    assert_eq!(sa.labels.values().sum::<usize>(), 6);
    assert!(
        folder_bytes(&a) == folder_bytes(&b),
        "serial and parallel bytes differ"
    );
    write_dataset(&sim, &specs, 12, &c, true, &|_| {}).unwrap();
    assert!(
        folder_bytes(&a) != folder_bytes(&c),
        "another seed, same bytes"
    );
    // Each written operation is the one simulate_operation gives for its seed.
    let (op, truth, _) = sim
        .simulate_operation(&specs[3], operation_seed(11, 3))
        .unwrap();
    let truth_csv = std::fs::read_to_string(a.join("truth.csv")).unwrap();
    let row = format!(
        "{},{},{},{},{},{}",
        truth[1].operation_id,
        Direction::Close,
        ryu::Buffer::new().format(truth[1].j),
        ryu::Buffer::new().format(truth[1].alpha),
        ryu::Buffer::new().format(truth[1].beta),
        ryu::Buffer::new().format(truth[1].ke)
    );
    assert!(
        truth_csv.lines().any(|l| l == row),
        "{row} not in truth.csv"
    );
    let stroke =
        std::fs::read_to_string(a.join(format!("strokes/{}_open.csv", op.operation_id))).unwrap();
    assert_eq!(stroke.lines().count(), op.strokes.open.len() + 1);
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn write_dataset_refuses_duplicates_and_existing_datasets() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let s = OperationSpec {
        operation_id: "7".into(),
        door_id: "D".into(),
        profile_s: 3.0,
        fault: Some(Fault::new(FaultKind::Nut, 1.0).unwrap()),
    };
    let dir = tmp("dup");
    let e = write_dataset(&sim, &[s.clone(), s.clone()], 1, &dir, false, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("appears twice"), "{e}");
    write_dataset(&sim, std::slice::from_ref(&s), 1, &dir, false, &|_| {}).unwrap();
    let e = write_dataset(&sim, &[s], 1, &dir, false, &|_| {}).unwrap_err();
    assert!(e.to_string().contains("already exists"), "{e}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn simulated_operations_pass_the_format_rules() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let specs = PlanOptions {
        operations: 4,
        mix: vec![("obstruction".into(), 1.0), ("motor".into(), 1.0)],
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    for (k, spec) in specs.iter().enumerate() {
        let (op, truth, answer) = sim
            .simulate_operation(spec, operation_seed(3, k as u64))
            .unwrap();
        op.validate().unwrap();
        assert_eq!(op.label.as_deref(), Some(answer.label.as_str()));
        assert_eq!(truth[0].direction, Direction::Open);
        assert_eq!(truth[1].direction, Direction::Close);
        // Opening increases the angle, closing decreases it.
        let o = &op.strokes.open.angle_rad;
        let c = &op.strokes.close.angle_rad;
        assert!(o[o.len() - 1] > o[0] + 80.0 && c[c.len() - 1] < c[0] - 80.0);
    }
}

#[test]
fn a_door_that_cannot_reach_the_end_stop_is_written_and_counted() {
    // An obstruction far beyond the motor's torque: the EDCU gives up on its timeout.
    let mut cfg = SimConfig::default();
    cfg.faults.obstruction.force_n = 2000.0;
    let sim = Simulator::new(cfg.clone()).unwrap();
    let specs = PlanOptions {
        operations: 2,
        mix: vec![("normal".into(), 1.0), ("obstruction".into(), 1.0)],
        profiles: vec![2.5],
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    let dir = tmp("timeout");
    let summary = write_dataset(&sim, &specs, 1, &dir, false, &|_| {}).unwrap();
    assert_eq!(summary.operations, 2);
    assert_eq!(
        summary.timeouts, 2,
        "both strokes of the obstructed operation"
    );
    // The obstructed strokes last until the timeout, then the standstill.
    let longest = 2.5 + cfg.edcu.pre_roll_s + cfg.edcu.timeout_s + cfg.edcu.standstill_s;
    assert!(
        (summary.stroke_duration_s[1] - longest).abs() < 0.01,
        "{summary:?}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
