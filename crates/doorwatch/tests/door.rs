//! Integration tests of per-door state (`doorwatch::door`) on the simulated rig: doors
//! that differ from each other, commissioning, a fault that grows linearly, the trend
//! and its prognosis, maintenance, determinism of the state.

use doorwatch::Operation;
use doorwatch::diagnose::{DoorModel, DoorSeries, Scratch, TrainConfig, Verdict};
use doorwatch::door::{
    DoorEvent, DoorHistory, DoorState, Fleet, FleetRow, HistoryConfig, Observation, Phase,
    calibrate, calibration_row, fleet_figures,
};
use doorwatch::sim::{
    AmbientConfig, Fault, FaultKind, OperationSpec, PlanOptions, SimConfig, Simulator, door_ids,
    friction_factors, operation_seed,
};
use rayon::prelude::*;
use std::sync::OnceLock;

const KT: f64 = 0.2024;
/// Six hours between a door's operations (a thinned history).
const STEP_S: f64 = 6.0 * 3600.0;

fn rig(operations: usize, seed: u64) -> Vec<Operation> {
    rig_with(operations, seed, "3", |_| None)
}

/// Rig operations of `doors` doors; `ambient(k)` gives operation `k` an ambient
/// temperature, with the simulator's documented friction law applied (α and β scaled by
/// `exp(k (T_ref − T))`, J unchanged).
fn rig_with(
    operations: usize,
    seed: u64,
    doors: &str,
    ambient: impl Fn(usize) -> Option<f64> + Sync,
) -> Vec<Operation> {
    let amb = AmbientConfig::default();
    let sim = Simulator::new(SimConfig::default()).expect("sim");
    let specs = PlanOptions {
        operations,
        mix: vec![
            ("normal".into(), 6.0),
            ("roller".into(), 1.0),
            ("nut".into(), 1.0),
        ],
        severity: [0.5, 1.0],
        doors: door_ids(doors, "R-D").expect("doors"),
        seed,
        ..PlanOptions::default()
    }
    .build()
    .expect("plan");
    specs
        .par_iter()
        .enumerate()
        .map(|(k, s)| {
            let t = ambient(k);
            let [fa, fb] = t.map_or([1.0; 2], |t| friction_factors(&amb, t));
            let (mut op, _, ans, _) = sim
                .simulate_operation_scaled(
                    s,
                    operation_seed(seed, k as u64),
                    &[1.0, fa, fb, 1.0, fa, fb],
                )
                .expect("simulate");
            op.label = Some(ans.label);
            op.ambient_c = t;
            op
        })
        .collect()
}

fn model() -> &'static DoorModel {
    static M: OnceLock<DoorModel> = OnceLock::new();
    M.get_or_init(|| {
        let mut cfg = TrainConfig::default();
        cfg.estimate.torque_constant = KT;
        cfg.fit(&rig(96, 301)).expect("training")
    })
}

/// One door's operation `k` of a fleet: doors differ by `door_sigma`; `fault` gives the
/// fault kind and severity at `k`.
/// A fault kind and its severity at a door's operation `k`.
type Growth = (FaultKind, fn(usize) -> f64);

struct Door {
    id: String,
    fault: Option<Growth>,
}

/// A fleet history: per door, its operations with their severity, in time order.
fn fleet(doors: &[Door], ops: usize, seed: u64) -> Vec<Vec<(Operation, f64, f64)>> {
    let mut cfg = SimConfig::default();
    cfg.variation.door_sigma = 0.12;
    let sim = Simulator::new(cfg).expect("sim");
    doors
        .par_iter()
        .enumerate()
        .map(|(d, door)| {
            (0..ops)
                .map(|k| {
                    let sev = door.fault.map_or(0.0, |(_, f)| f(k).clamp(0.0, 1.0));
                    let fault = door
                        .fault
                        .filter(|_| sev > 0.0)
                        .map(|(kind, _)| Fault::new(kind, sev).expect("fault"));
                    let spec = OperationSpec {
                        operation_id: format!("{}-{k:04}", door.id),
                        door_id: door.id.clone(),
                        profile_s: 3.0,
                        fault,
                    };
                    let (op, _, _) = sim
                        .simulate_operation(&spec, operation_seed(seed, (d * 10_000 + k) as u64))
                        .expect("simulate");
                    (op, sev, k as f64 * STEP_S)
                })
                .collect()
        })
        .collect()
}

fn ramp(k: usize) -> f64 {
    (k as f64 - 30.0) / 40.0
}

fn doors() -> Vec<Door> {
    let mut v: Vec<Door> = (1..=5)
        .map(|i| Door {
            id: format!("T01-D{i}"),
            fault: None,
        })
        .collect();
    v.push(Door {
        id: "T02-D1".into(),
        fault: Some((FaultKind::Roller, ramp)),
    });
    v
}

fn history() -> &'static Vec<Vec<(Operation, f64, f64)>> {
    static H: OnceLock<Vec<Vec<(Operation, f64, f64)>>> = OnceLock::new();
    H.get_or_init(|| fleet(&doors(), 80, 7))
}

fn calibrated() -> DoorModel {
    let m = model();
    calibrate(m, &commissioning(m), "test fleet").expect("calibrate")
}

/// The history's doors' commissioning operations as rows of a calibration, without
/// temperatures.
fn commissioning(m: &DoorModel) -> Vec<DoorSeries> {
    let n = HistoryConfig::default().commissioning_ops;
    let mut s = Scratch::new();
    history()
        .iter()
        .map(|door| DoorSeries {
            door_id: door[0].0.door_id.clone(),
            rows: door
                .iter()
                .take(n)
                .filter_map(|(op, _, _)| calibration_row(m, op, &mut s).ok().map(|z| (None, z)))
                .collect(),
        })
        .collect()
}

struct Run {
    rows: Vec<(String, Verdict, String, f64, Phase)>,
    reports: Vec<doorwatch::door::DoorReport>,
    states: Vec<DoorState>,
}

fn run(model: &DoorModel, events: &[(usize, f64)]) -> Run {
    let fleet = Fleet::new(model, HistoryConfig::default()).expect("fleet");
    let mut s = Scratch::new();
    let mut out = Run {
        rows: Vec::new(),
        reports: Vec::new(),
        states: Vec::new(),
    };
    for (d, door) in history().iter().enumerate() {
        let ev = events
            .iter()
            .filter(|(i, _)| *i == d)
            .map(|(_, t)| DoorEvent {
                t: *t,
                recommission: true,
                kind: "maintenance".into(),
            })
            .collect();
        let mut h = DoorHistory::new(&door[0].0.door_id, ev);
        for (op, sev, t) in door {
            let obs = Observation {
                t: Some(*t),
                ambient_c: None,
            };
            let (diag, rep, _) = h.step(&fleet, op, obs, &mut s);
            out.rows.push((
                op.door_id.clone(),
                diag.verdict,
                diag.class,
                *sev,
                rep.door_state,
            ));
            out.reports.push(rep);
        }
        out.states.push(h.state.clone());
    }
    out
}

fn figures(r: &Run) -> doorwatch::door::FleetFigures {
    let rows: Vec<FleetRow<'_>> = r
        .rows
        .iter()
        .map(|(door, v, c, s, p)| FleetRow {
            door_id: door,
            verdict: *v,
            class: c,
            label: if *s > 0.0 { "roller" } else { "normal" },
            severity: *s,
            phase: *p,
        })
        .collect();
    fleet_figures(&rows, 0.3)
}

#[test]
fn doors_that_differ_are_judged_against_themselves() {
    let m = calibrated();
    let r = run(&m, &[]);
    let f = figures(&r);
    // 5 healthy doors × 60 operations after commissioning + 30 of the faulty door.
    assert!(f.healthy_monitored >= 300, "{f:?}");
    assert!(f.false_alarm_rate() <= 0.01, "{f:?}");
    // The static model on the same operations, doors spread by 12 %: many false alarms.
    let mut s = Scratch::new();
    let mut static_fa = 0;
    let mut healthy = 0;
    for door in history() {
        for (op, sev, _) in door.iter().skip(20) {
            if *sev == 0.0 {
                healthy += 1;
                static_fa +=
                    usize::from(model().diagnose_with(op, &mut s).verdict == Verdict::Fault);
            }
        }
    }
    assert!(
        static_fa as f64 / healthy as f64 > 5.0 * f.false_alarm_rate() + 0.05,
        "static {static_fa} of {healthy}, per door {f:?}"
    );
    // The roller fault growing over 40 operations: three in a row by a quarter of the
    // shift, and never absorbed (still alarmed at the end).
    let door = &f.faulty_doors[0];
    assert!(door.first_three.is_some_and(|s| s <= 0.25), "{door:?}");
    let last: Vec<_> = r
        .rows
        .iter()
        .filter(|x| x.0 == "T02-D1")
        .rev()
        .take(10)
        .collect();
    assert!(last.iter().all(|x| x.1 == Verdict::Fault), "{last:?}");
    assert!(f.class_accuracy() >= 0.9, "{f:?}");
    // Every door commissioned after its first 20 accepted operations.
    for st in &r.states {
        assert_eq!(st.phase, Phase::Monitoring, "{}", st.door_id);
        assert_eq!(st.operations_in_reference, 20);
    }
}

#[test]
fn prognosis_tightens_to_the_crossing_that_follows() {
    let m = calibrated();
    let r = run(&m, &[]);
    let n = 80;
    let base = 5 * n;
    let rows = &r.rows[base..base + n];
    let reps = &r.reports[base..base + n];
    let first = (0..n)
        .find(|&k| rows[k].3 > 0.0 && rows[k].1 == Verdict::Fault)
        .expect("alarm");
    // The crossing that follows: the first operation from which the health index stays
    // at or above the limit for three operations.
    let limit = HistoryConfig::default().limit;
    let cross = (first..n - 2)
        .find(|&k| (k..k + 3).all(|j| reps[j].health_index.is_some_and(|h| h >= limit)))
        .expect("crossing");
    let actual = (cross - first) as f64;
    // The prediction at the first alarm comes from a few rising points only: its median
    // is within ±25 % of the crossing in about half of such cases, and its 90 % interval
    // holds the crossing in about nine of ten (asserted over 200 simulated degradations
    // in door/trend.rs; on this door it misses by a third of an operation: 90 % interval
    // 26.3–103 operations, 26 followed — the index rises more slowly than linearly at the
    // lowest severities). What must hold here is that the prediction tightens as the wear
    // goes on — ten operations after the first alarm it is within ±25 %.
    let k = (first + 10).min(cross - 1);
    let pred = reps[k].ops_to_limit.expect("a prognosis while rising");
    let left = (cross - k) as f64;
    assert!(
        (pred - left).abs() <= 0.25 * left.max(4.0),
        "predicted {pred:.1} operations at op {k}, actual {left} (first alarm at op {first}, \
         {actual} before the crossing)"
    );
    let at = reps[first..cross]
        .iter()
        .find(|r| r.days_to_limit.is_some())
        .expect("days");
    assert!(
        at.days_lo <= at.days_to_limit && at.days_hi.is_none_or(|h| Some(h) >= at.days_to_limit)
    );
}

#[test]
fn maintenance_recommissions_and_the_state_is_deterministic() {
    let m = calibrated();
    // Maintenance on the faulty door after its 70th operation: healthy again is not
    // simulated here, so it re-commissions against a faulty door.
    let t = 69.5 * STEP_S;
    let a = run(&m, &[(5, t)]);
    let b = run(&m, &[(5, t)]);
    assert_eq!(a.states, b.states);
    let st = &a.states[5];
    assert_eq!(st.commissionings, 2);
    let after: Vec<_> = a.rows[5 * 80 + 70..6 * 80].iter().collect();
    assert!(
        after.iter().all(|x| x.4 == Phase::Commissioning),
        "{after:?}"
    );
    // A door at the full fault re-commissions: with six calibration doors the
    // between-door spread is wide (Student's t), so some of its operations pass the
    // fleet's test and some are refused.
    assert!(after.iter().any(|x| x.1 == Verdict::Fault), "{after:?}");
    // JSON round trip of every state.
    for s in &a.states {
        assert_eq!(&DoorState::from_json(&s.to_json()).expect("json"), s);
    }
    let bad = a.states[0]
        .to_json()
        .replace("\"version\":1", "\"version\":7");
    assert!(
        DoorState::from_json(&bad)
            .unwrap_err()
            .to_string()
            .contains("version 7")
    );
}

#[test]
fn calibrated_model_file_round_trips() {
    let m = calibrated();
    let text = m.to_json();
    let back = DoorModel::from_json(&text).expect("read back");
    assert_eq!(back.calibration(), m.calibration());
    let c = m.calibration().expect("calibration");
    assert_eq!(c.doors + c.excluded.len(), 6);
    assert!(c.temperature.is_none());
}

#[test]
fn train_fits_the_temperature_law_of_its_training_set() {
    // One rig door at temperatures on a grid over −10 … 30 °C (not in the operations'
    // order), rounded as a manifest has them.
    let ops = rig_with(96, 302, "1", |k| {
        Some((10.0 * (-10.0 + 40.0 * ((k * 37) % 96) as f64 / 96.0)).round() / 10.0)
    });
    let amb = AmbientConfig::default();
    let mut cfg = TrainConfig::default();
    cfg.estimate.torque_constant = KT;
    let m = cfg.fit(&ops).expect("training");
    let t = m.trained_temperature().expect("a temperature model");
    assert_eq!(t.doors, 1);
    assert!(t.operations >= 60, "{t:?}");
    // d ln α / dT = −alpha_per_c, d ln β / dT = −beta_per_c, d ln J / dT = 0: within
    // four standard errors (plus 10 % of the law for the estimator's own bias).
    let truth = [0.0, -amb.alpha_per_c, -amb.beta_per_c];
    for k in 0..6 {
        let want = truth[k % 3];
        assert!(
            (t.coef[k] - want).abs() <= 4.0 * t.se[k] + 0.1 * want.abs(),
            "parameter {k}: {} ± {} against {want}",
            t.coef[k],
            t.se[k]
        );
        assert!(t.se[k] > 0.0 && t.se[k] < 0.2 * amb.alpha_per_c, "{t:?}");
    }
    // Kept in the model file, and the one the per-door path compensates with.
    let back = DoorModel::from_json(&m.to_json()).expect("read back");
    assert_eq!(back.trained_temperature(), Some(t));
    assert_eq!(back.temperature(), Some(t));
    // A calibration from a history without temperatures keeps the trained law; the rig
    // model (no ambient_c) has none, and its file says nothing of temperature.
    assert!(model().trained_temperature().is_none());
    assert!(!model().to_json().contains("\"temperature\""));
    let c = calibrate(&m, &commissioning(&m), "test").expect("calibrate");
    assert_eq!(
        c.calibration().and_then(|c| c.temperature.as_ref()),
        Some(t)
    );
    assert_eq!(c.temperature(), Some(t));
}

/// The directional test on a door's own offsets (the static model's rate and fault
/// directions against the within-door covariance) alarms a growing fault no later than
/// the door's PCA alone and keeps the false alarms within 1 %.
#[test]
fn the_directional_test_on_a_door_alarms_no_later() {
    let m = calibrated();
    let off = crate::without_directional(&m);
    assert!(off.directional().is_none() && off.calibration().is_some());
    let (with, without) = (figures(&run(&m, &[])), figures(&run(&off, &[])));
    assert!(with.false_alarm_rate() <= 0.01, "{with:?}");
    let (a, b) = (&with.faulty_doors[0], &without.faulty_doors[0]);
    let first = |d: &doorwatch::door::FaultyDoor| d.first_alarm.unwrap_or(f64::INFINITY);
    assert!(first(a) <= first(b), "with {a:?}, without {b:?}");
    assert!(
        a.first_three.unwrap_or(f64::INFINITY) <= b.first_three.unwrap_or(f64::INFINITY),
        "with {a:?}, without {b:?}"
    );
}

/// A stalled door in a history: the class comes from the moving stroke (against the
/// door's own reference, as every monitored operation) — a healthy door (12 % off the
/// fleet) keeps `unknown`; the roller door at full severity is named `roller`. (The
/// fleet's reference gives the same answers on this history.)
#[test]
fn a_stalled_door_is_named_by_its_moving_stroke_against_its_own_reference() {
    let m = calibrated();
    let fleet = Fleet::new(&m, HistoryConfig::default()).expect("fleet");
    let mut s = Scratch::new();
    for door in history() {
        let id = &door[0].0.door_id;
        let mut h = DoorHistory::new(id, Vec::new());
        let obs = |t: f64| Observation {
            t: Some(t),
            ambient_c: None,
        };
        for (op, _, t) in door.iter().take(75) {
            h.step(&fleet, op, obs(*t), &mut s);
        }
        assert_eq!(h.state.phase, Phase::Monitoring, "{id}");
        let (op, sev, t) = &door[75];
        let mut op = op.clone();
        let c0 = op.strokes.close.angle_rad[0];
        op.strokes.close.angle_rad.iter_mut().for_each(|a| *a = c0);
        let (d, _, _) = h.step(&fleet, &op, obs(*t), &mut s);
        assert_eq!(d.verdict, Verdict::Fault, "{id}");
        assert!(
            d.reason
                .as_deref()
                .is_some_and(|r| r.contains("close stroke stalled"))
        );
        if *sev > 0.0 {
            assert_eq!(d.class, "roller", "{id}: {:?}", d.rules);
            assert!(
                d.rules[0].starts_with("open stroke alone: roller"),
                "{:?}",
                d.rules
            );
        } else {
            // Unknown: either it looks healthy or no class explains it.
            assert_eq!(d.class, "unknown", "{id}: {:?}", d.rules);
            assert!(
                d.rules[0].starts_with("open stroke alone"),
                "{id}: {:?}",
                d.rules
            );
        }
    }
}
