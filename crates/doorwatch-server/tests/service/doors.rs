//! Per-door state in the service, with the trained model: the service's verdicts, door
//! reports and door states equal the library's replay of the same history
//! (`doorwatch::door`, what `doorwatch diagnose` runs), across a restart; a late arrival
//! leaves the door alone; alarms open once per episode and follow the maintainer's
//! workflow; maintenance re-commissions the door.

use crate::support::{TestServer, get, post, post_typed};
use doorwatch::Operation;
use doorwatch::diagnose::{DoorModel, Scratch, TrainConfig};
use doorwatch::door::{DoorHistory, DoorState, Fleet, HistoryConfig, observation};
use doorwatch::sim::{
    Fault, FaultKind, OperationSpec, PlanOptions, SimConfig, Simulator, door_ids, operation_seed,
};
use doorwatch_server::store::PerDoor;
use doorwatch_server::{Engine, HistoryMode};
use serde_json::{Value, json};
use std::sync::{Arc, OnceLock};

const KT: f64 = 0.2024;
/// Six hours between a door's operations.
const STEP_S: i64 = 6 * 3600;
/// 2026-01-01T00:00:00Z.
const T0: i64 = 1_767_225_600;

/// The rig's training set: healthy, roller and nut operations of three doors.
pub fn rig() -> Vec<Operation> {
    let sim = Simulator::new(SimConfig::default()).expect("sim");
    let specs = PlanOptions {
        operations: 80,
        mix: vec![
            ("normal".into(), 6.0),
            ("roller".into(), 1.0),
            ("nut".into(), 1.0),
        ],
        severity: [0.5, 1.0],
        doors: door_ids("3", "R-D").expect("doors"),
        seed: 501,
        ..PlanOptions::default()
    }
    .build()
    .expect("plan");
    specs
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let (mut op, _, a) = sim
                .simulate_operation(s, operation_seed(501, k as u64))
                .expect("simulate");
            op.label = Some(a.label);
            op
        })
        .collect()
}

/// A model trained on `ops`.
pub fn train(ops: &[Operation]) -> DoorModel {
    let mut cfg = TrainConfig::default();
    cfg.estimate.torque_constant = KT;
    cfg.fit(ops).expect("train")
}

/// The model trained on the rig (once per test binary).
pub fn model() -> Arc<DoorModel> {
    static M: OnceLock<Arc<DoorModel>> = OnceLock::new();
    M.get_or_init(|| Arc::new(train(&rig()))).clone()
}

/// Three doors of 48 operations each, 6 h apart; `T02-D1` grows a roller fault from
/// its 24th operation on. Returned in arrival order: round robin over the doors.
pub fn history() -> Vec<Operation> {
    let mut cfg = SimConfig::default();
    cfg.variation.door_sigma = 0.1;
    let sim = Simulator::new(cfg).expect("sim");
    let doors = ["T01-D1", "T01-D2", "T02-D1"];
    let mut out = Vec::new();
    for k in 0..48 {
        for (d, door) in doors.iter().enumerate() {
            let sev = if d == 2 {
                ((k as f64 - 24.0) / 16.0).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let spec = OperationSpec {
                operation_id: format!("{door}-{k:03}"),
                door_id: door.to_string(),
                profile_s: 3.0,
                fault: (sev > 0.0).then(|| Fault::new(FaultKind::Roller, sev).expect("fault")),
            };
            let (mut op, _, _) = sim
                .simulate_operation(&spec, operation_seed(77, (d * 1000 + k) as u64))
                .expect("simulate");
            op.started_at = Some(
                jiff::Timestamp::from_second(T0 + k as i64 * STEP_S + d as i64 * 60).expect("time"),
            );
            op.ambient_c = Some(12.0 + 6.0 * ((k as f64) / 7.0).sin());
            out.push(op);
        }
    }
    out
}

pub fn config() -> HistoryConfig {
    HistoryConfig {
        commissioning_ops: 12,
        ..HistoryConfig::default()
    }
}

pub fn engine() -> Engine {
    Engine::PerDoor {
        judge: PerDoor {
            model: model(),
            config: config(),
        },
        mode: HistoryMode::Auto,
    }
}

/// The library's replay: per operation (in arrival order) its diagnosis and report as
/// JSON, and every door's final state.
fn replay(ops: &[Operation]) -> (Vec<(Value, Value)>, Vec<DoorState>) {
    let m = model();
    let fleet = Fleet::new(&m, config()).expect("fleet");
    let mut doors: std::collections::BTreeMap<String, DoorHistory> = Default::default();
    let mut s = Scratch::new();
    let mut rows = Vec::new();
    for op in ops {
        let h = doors
            .entry(op.door_id.clone())
            .or_insert_with(|| DoorHistory::new(&op.door_id, Vec::new()));
        let (d, r, _) = h.step(&fleet, op, observation(op), &mut s);
        rows.push((
            serde_json::to_value(&d).expect("json"),
            serde_json::to_value(&r).expect("json"),
        ));
    }
    (rows, doors.into_values().map(|h| h.state).collect())
}

fn stored_state(db: &std::path::Path, door: &str) -> DoorState {
    let c = rusqlite::Connection::open(db).expect("db");
    let text: String = c
        .query_row(
            "SELECT state FROM door_state WHERE door_id = ?1",
            [door],
            |r| r.get(0),
        )
        .expect("state row");
    DoorState::from_json(&text).expect("state")
}

/// The diagnosis part of an answer (the service adds seq, received_at, duplicate,
/// door, alarm_id, late).
fn diagnosis_of(answer: &Value) -> Value {
    let mut d = answer.clone();
    if let Some(o) = d.as_object_mut() {
        for k in [
            "seq",
            "received_at",
            "duplicate",
            "door",
            "alarm_id",
            "late",
        ] {
            o.remove(k);
        }
    }
    d
}

#[test]
fn the_service_keeps_door_state_equal_to_the_librarys_replay_across_a_restart() {
    let ops = history();
    let (expected, states) = replay(&ops);
    let mut s = TestServer::start_engine("doors-replay", |_| {}, engine());
    let half = ops.len() / 2;
    let mut faults = 0;
    for (k, (op, (d, r))) in ops.iter().zip(&expected).enumerate() {
        if k == half {
            s.restart(engine());
        }
        let a = post(
            &format!("{}/api/v1/operations", s.url),
            &serde_json::to_vec(op).expect("json"),
        );
        assert_eq!(a.status, 201, "{}", a.text);
        assert_eq!(
            &diagnosis_of(&a.json),
            d,
            "operation {k} ({})",
            op.operation_id
        );
        assert_eq!(&a.json["door"], r, "report of operation {k}");
        assert!(a.json.get("late").is_none(), "{}", a.text);
        if a.json["verdict"] == "fault" {
            faults += 1;
            assert!(a.json["alarm_id"].is_i64(), "{}", a.text);
        }
    }
    assert!(faults >= 5, "the roller door must fault: {faults}");
    for st in &states {
        assert_eq!(
            &stored_state(&s.db(), &st.door_id),
            st,
            "door {}",
            st.door_id
        );
    }
    // The API's view of the state.
    let door = get(&format!("{}/api/v1/doors/T02-D1", s.url));
    assert_eq!(door.status, 200, "{}", door.text);
    let st = &door.json["state"];
    assert_eq!(st["phase"], "monitoring", "{}", door.text);
    assert_eq!(st["operations"], 48);
    assert!(
        st["reference"]["J_c"].as_f64().is_some_and(|v| v > 0.0),
        "{st}"
    );
    assert!(st["trend"]["health_index"].as_f64().is_some(), "{st}");
    assert_eq!(st["trend"]["health_class"], "roller", "{st}");
    assert!(
        st["temperature"].is_null(),
        "no calibration, no compensation: {st}"
    );
    let healthy = get(&format!("{}/api/v1/doors/T01-D1", s.url));
    assert_eq!(
        healthy.json["latest"]["verdict"], "healthy",
        "{}",
        healthy.text
    );

    // One alarm for the fault episode, counting every fault verdict.
    let alarms = get(&format!("{}/api/v1/alarms?door=T02-D1", s.url));
    let list = alarms.json.as_array().expect("array");
    assert_eq!(list.len(), 1, "{}", alarms.text);
    assert_eq!(list[0]["faults"], faults, "{}", alarms.text);
    assert_eq!(list[0]["state"], "open");
    assert_eq!(
        get(&format!("{}/api/v1/alarms?door=T01-D1", s.url)).json,
        json!([]),
        "healthy doors raise no alarm"
    );
}

#[test]
fn a_late_arrival_is_stored_and_judged_without_changing_the_door() {
    let ops = history();
    let s = TestServer::start_engine("doors-late", |_| {}, engine());
    let door: Vec<&Operation> = ops.iter().filter(|o| o.door_id == "T01-D2").collect();
    // Everything but operation 20 in order, then 20 late.
    for op in door.iter().filter(|o| !o.operation_id.ends_with("-020")) {
        let a = post(
            &format!("{}/api/v1/operations", s.url),
            &serde_json::to_vec(op).expect("json"),
        );
        assert_eq!(a.status, 201, "{}", a.text);
    }
    let before = stored_state(&s.db(), "T01-D2");
    let late = door[20];
    let a = post(
        &format!("{}/api/v1/operations", s.url),
        &serde_json::to_vec(late).expect("json"),
    );
    assert_eq!(a.status, 201, "{}", a.text);
    assert_eq!(a.json["late"], true, "{}", a.text);
    assert!(
        a.json["reason"]
            .as_str()
            .is_some_and(|r| r.contains("late arrival")),
        "{}",
        a.text
    );
    assert_eq!(
        stored_state(&s.db(), "T01-D2"),
        before,
        "the door is not rewound"
    );
    let d = get(&format!("{}/api/v1/doors/T01-D2", s.url));
    assert_eq!(
        d.json["latest"]["operation_id"], "T01-D2-047",
        "the latest verdict is the latest start, not the latest arrival: {}",
        d.text
    );
    let listed = get(&format!(
        "{}/api/v1/doors/T01-D2/operations?latest=true&limit=1",
        s.url
    ));
    assert_eq!(listed.json[0]["late"], true, "{}", listed.text);
}

#[test]
fn alarms_follow_the_maintainers_workflow_and_maintenance_recommissions() {
    let ops = history();
    let s = TestServer::start_engine("doors-alarms", |_| {}, engine());
    for op in ops.iter().filter(|o| o.door_id == "T02-D1") {
        post(
            &format!("{}/api/v1/operations", s.url),
            &serde_json::to_vec(op).expect("json"),
        );
    }
    let open = get(&format!("{}/api/v1/alarms?state=open", s.url));
    let id = open.json[0]["alarm_id"].as_i64().expect("an open alarm");
    let u = |path: &str| format!("{}/api/v1/alarms/{id}/{path}", s.url);
    let j = |v: Value| serde_json::to_vec(&v).expect("json");

    assert_eq!(
        post_typed(&u("acknowledge"), b"{}", "text/plain").status,
        415
    );
    let a = post(&u("acknowledge"), &j(json!({"by": "anna"})));
    assert_eq!(a.status, 200, "{}", a.text);
    assert_eq!(a.json["state"], "acknowledged");
    assert_eq!(a.json["acknowledged"]["by"], "anna");
    let again = post(&u("acknowledge"), &j(json!({})));
    assert_eq!(again.status, 409, "{}", again.text);
    assert_eq!(again.json["code"], "illegal_transition");
    for bad in [
        json!({}),
        json!({"finding": "normal"}),
        json!({"finding": "a b"}),
        json!({"finding": "roller", "note": "x".repeat(2000)}),
    ] {
        let r = post(&u("close"), &j(bad.clone()));
        assert_eq!(r.status, 422, "{bad}: {}", r.text);
    }
    assert_eq!(post(&u("close"), b"{\"finding\": 3}").status, 400);
    let huge = format!(r#"{{"finding": "roller", "note": "{}"}}"#, "x".repeat(9000));
    let r = post(&u("close"), huge.as_bytes());
    assert_eq!(r.status, 413, "a body over 8 KiB: {}", r.text);
    let r = post(
        &format!("{}/api/v1/doors/T02-D1/events", s.url),
        format!(
            r#"{{"kind": "inspection", "at": "2026-01-13T00:00:00Z", "note": "{}"}}"#,
            "y".repeat(9000)
        )
        .as_bytes(),
    );
    assert_eq!(r.status, 413, "{}", r.text);
    let c = post(
        &u("close"),
        &j(json!({"finding": "roller", "note": "roller worn", "by": "ben"})),
    );
    assert_eq!(c.status, 200, "{}", c.text);
    assert_eq!(c.json["state"], "closed");
    assert_eq!(c.json["finding"], "roller");
    assert_eq!(
        post(&u("close"), &j(json!({"finding": "roller"}))).status,
        409
    );
    assert_eq!(
        post(
            &format!("{}/api/v1/alarms/99999/acknowledge", s.url),
            &j(json!({}))
        )
        .status,
        404
    );
    assert_eq!(
        get(&format!("{}/api/v1/alarms?state=closed", s.url)).json[0]["alarm_id"],
        id
    );
    assert_eq!(
        get(&format!("{}/api/v1/alarms?state=shut", s.url)).status,
        400
    );

    // Maintenance: recorded, and the door commissions again.
    let ev = post(
        &format!("{}/api/v1/doors/T02-D1/events", s.url),
        &j(json!({"kind": "maintenance", "at": "2026-01-13T00:00:00Z", "note": "new roller"})),
    );
    assert_eq!(ev.status, 201, "{}", ev.text);
    assert_eq!(ev.json["recommissioned"], true, "{}", ev.text);
    let bad = post(
        &format!("{}/api/v1/doors/T02-D1/events", s.url),
        &j(json!({"kind": "repair", "at": "2026-01-13T00:00:00Z"})),
    );
    assert_eq!(bad.status, 422, "{}", bad.text);
    let listed = get(&format!("{}/api/v1/doors/T02-D1/events", s.url));
    assert_eq!(
        listed.json.as_array().map(Vec::len),
        Some(1),
        "{}",
        listed.text
    );
    let door = get(&format!("{}/api/v1/doors/T02-D1", s.url));
    assert_eq!(
        door.json["state"]["phase"], "commissioning",
        "{}",
        door.text
    );
    assert_eq!(door.json["state"]["commissionings"], 2, "{}", door.text);
}

#[test]
fn operations_without_started_at_are_judged_by_the_fleet_model_in_auto_mode() {
    let mut op = history().remove(0);
    op.started_at = None;
    let s = TestServer::start_engine("doors-auto", |_| {}, engine());
    let a = post(
        &format!("{}/api/v1/operations", s.url),
        &serde_json::to_vec(&op).expect("json"),
    );
    assert_eq!(a.status, 201, "{}", a.text);
    assert!(a.json.get("door").is_none(), "{}", a.text);
    let m = model();
    let expected =
        serde_json::to_value(doorwatch::diagnose::Diagnoser::diagnose(&*m, &op)).expect("json");
    assert_eq!(diagnosis_of(&a.json), expected);
    let d = get(&format!("{}/api/v1/doors/{}", s.url, op.door_id));
    assert!(d.json["state"].is_null(), "{}", d.text);
}
