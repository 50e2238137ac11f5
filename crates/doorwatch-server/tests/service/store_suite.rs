//! One test suite for both history backends: every test here runs against a SQLite
//! file and against a PostgreSQL database (the cluster of [`crate::pg_cluster`]),
//! through the same [`Store`] interface; then what only PostgreSQL has (several
//! instances on one database, retention by partitions) and the service end to end on
//! PostgreSQL.

use crate::pg_cluster::{database, sql};
use crate::support::{TempDir, TestServer, assert_make_py_reproduces, body, get, operation, post};
use doorwatch::Operation;
use doorwatch::diagnose::{Diagnoser, Scratch};
use doorwatch::door::Estimated;
use doorwatch::door::alarm::AlarmAction;
use doorwatch_server::auth::{Scope, Scopes};
use doorwatch_server::fake::FakeDiagnoser;
use doorwatch_server::store::export::{door_rows_at, labelled_at};
use doorwatch_server::store::prune::Prune;
use doorwatch_server::store::{
    AlarmQuery, DbTarget, Judgement, NewEvent, NewRejected, Origin, PerDoor, Reply, Store,
    StoreError, Tokens,
};
use serde_json::Value;
use std::path::PathBuf;
use std::sync::Arc;

#[derive(Debug, Clone, Copy)]
enum Backend {
    Sqlite,
    Postgres,
}

/// A fresh history of `b`: its `--db` (a file in `dir`, or a new database's URL).
fn fresh(b: Backend, name: &str, dir: &TempDir) -> PathBuf {
    match b {
        Backend::Sqlite => dir.join(&format!("{name}.sqlite")),
        Backend::Postgres => database(name),
    }
}

/// Runs `$body(Backend)` as two tests, `sqlite` and `postgres`.
macro_rules! both {
    ($name:ident) => {
        mod $name {
            #[test]
            fn sqlite() {
                super::$name(super::Backend::Sqlite)
            }
            #[test]
            fn postgres() {
                super::$name(super::Backend::Postgres)
            }
        }
    };
}

fn written(a: doorwatch_server::store::Answer) -> doorwatch_server::store::Written {
    match a.blocking_recv().expect("answered").expect("stored") {
        Reply::Operation(w) => *w,
        other => panic!("not an operation reply: {other:?}"),
    }
}

fn group_commit_duplicates_and_conflicts(b: Backend) {
    let dir = TempDir::new("suite-group");
    let db = fresh(b, "group", &dir);
    let store = Store::open(&db, true, 256, None).expect("open");
    let f = FakeDiagnoser::default();
    let jobs = 60;
    let prepared: Vec<_> = (0..jobs)
        .map(|k| {
            let o = operation("T01-D1", &format!("op-{k}"), 100, 0.8 + 0.02 * k as f64);
            let d = f.diagnose(&o);
            (Arc::new(o), d)
        })
        .collect();
    let answers: Vec<_> = prepared
        .iter()
        .map(|(o, d)| store.submit(o.clone(), Judgement::Done(d.clone()), Origin::Http))
        .collect();
    let mut seqs = Vec::new();
    for (k, a) in answers.into_iter().enumerate() {
        let w = written(a);
        assert!(!w.duplicate);
        // Answered ⇒ committed: read back on another connection.
        let got = store
            .operation("T01-D1", &format!("op-{k}"))
            .expect("read")
            .expect("stored");
        assert_eq!(got.summary.seq, w.seq);
        assert!(got.samples.is_some(), "samples kept");
        seqs.push(w.seq);
    }
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in submission order");
    assert!(store.commits() < jobs as i64, "{} commits", store.commits());
    assert_eq!(store.last_seq(), seqs[jobs - 1]);
    // A retry is answered with the first copy; other content under the id conflicts.
    let (o, d) = &prepared[3];
    let again = written(store.submit(o.clone(), Judgement::Done(d.clone()), Origin::Mqtt));
    assert!(again.duplicate);
    assert_eq!(again.seq, seqs[3]);
    let other = operation("T01-D1", "op-3", 100, 2.5);
    let d = f.diagnose(&other);
    match store
        .submit(Arc::new(other), Judgement::Done(d), Origin::Http)
        .blocking_recv()
        .expect("answered")
    {
        Err(StoreError::Conflict { operation_id, .. }) => assert_eq!(operation_id, "op-3"),
        other => panic!("expected a conflict, got {other:?}"),
    }
    let totals = store.totals().expect("totals");
    assert_eq!((totals.operations, totals.doors), (jobs as i64, 1));
    assert_eq!(totals.with_samples, jobs as i64);
    let page = store
        .door_operations(
            "T01-D1",
            doorwatch_server::store::OpsQuery {
                since_ms: None,
                after_seq: Some(seqs[9]),
                limit: 5,
                latest: false,
            },
        )
        .expect("page");
    let ids: Vec<_> = page.iter().map(|o| o.operation_id.as_str()).collect();
    assert_eq!(ids, ["op-10", "op-11", "op-12", "op-13", "op-14"]);
    assert!(store.has_door("T01-D1").expect("has"));
    assert!(!store.has_door("T09-D9").expect("has not"));
    assert!(store.latest_profile("T01-D1").expect("profile").is_some());
}
both!(group_commit_duplicates_and_conflicts);

fn per_door() -> PerDoor {
    PerDoor {
        model: crate::doors::model(),
        config: crate::doors::config(),
    }
}

fn estimated(op: &Operation) -> Judgement {
    Judgement::Estimated(Estimated::of(
        &crate::doors::model(),
        op,
        &mut Scratch::new(),
    ))
}

/// What a history holds after `ops` and a maintainer's work, without the times of
/// writing: door states, reports, alarms, events, door summaries.
fn digest(store: &Store, doors: &[&str]) -> Value {
    let mut out = serde_json::Map::new();
    for door in doors {
        let s = store.door_state(door).expect("state").expect("has state");
        let events: Vec<Value> = store
            .events(door)
            .expect("events")
            .into_iter()
            .map(|e| serde_json::json!([e.kind, e.at, e.recommissioned]))
            .collect();
        let summary = store.door(door).expect("door").expect("summary");
        out.insert(
            door.to_string(),
            serde_json::json!({
                "state": serde_json::from_str::<Value>(&s.state.to_json()).expect("json"),
                "report": s.report,
                "events": events,
                "counts": summary.counts,
                "latest": summary.latest.operation_id,
            }),
        );
    }
    let alarms: Vec<Value> = store
        .alarms(&AlarmQuery {
            limit: 100,
            ..AlarmQuery::default()
        })
        .expect("alarms")
        .into_iter()
        .map(|a| {
            serde_json::json!([
                a.alarm_id,
                a.door_id,
                a.state,
                a.faults,
                a.class,
                a.opened_at,
                a.last_fault_at,
                a.finding,
                a.closed.map(|c| c.by)
            ])
        })
        .collect();
    out.insert("alarms".into(), alarms.into());
    Value::Object(out)
}

/// Writes the per-door history (three doors, one growing a roller fault), a
/// maintenance event, and acknowledges and closes the first alarm.
fn write_history(store: &Store) {
    let ops = crate::doors::history();
    let (first, rest) = ops.split_at(60);
    let answers: Vec<_> = first
        .iter()
        .map(|o| store.submit(Arc::new(o.clone()), estimated(o), Origin::Http))
        .collect();
    for a in answers {
        written(a);
    }
    store
        .submit_event(NewEvent {
            door_id: "T01-D2".into(),
            kind: doorwatch::dataset::EventKind::Maintenance,
            at_ms: 1_767_300_000_000,
            note: Some("rollers".into()),
            by: Some("ana".into()),
        })
        .blocking_recv()
        .expect("answered")
        .expect("event");
    for o in rest {
        written(store.submit(Arc::new(o.clone()), estimated(o), Origin::Mqtt));
    }
    let alarms = store
        .alarms(&AlarmQuery {
            limit: 10,
            ..AlarmQuery::default()
        })
        .expect("alarms");
    let first = alarms.last().expect("the roller fault opened an alarm");
    for action in [
        AlarmAction::Acknowledge,
        AlarmAction::Close(doorwatch::door::alarm::Finding::parse("roller").expect("finding")),
    ] {
        match store
            .submit_alarm(first.alarm_id, action, None, Some("ana".into()))
            .blocking_recv()
            .expect("answered")
            .expect("alarm")
        {
            Reply::Alarm(_) => {}
            other => panic!("{other:?}"),
        }
    }
}

const DOORS: [&str; 3] = ["T01-D1", "T01-D2", "T02-D1"];

fn door_state_alarms_and_events(b: Backend) -> Value {
    let dir = TempDir::new("suite-doors");
    let db = fresh(b, "doors", &dir);
    let store = Store::open(&db, true, 64, Some(per_door())).expect("open");
    write_history(&store);
    let d = digest(&store, &DOORS);
    assert!(d["alarms"].as_array().is_some_and(|a| !a.is_empty()), "{d}");
    assert_eq!(
        d["T01-D2"]["events"][0][2], true,
        "maintenance re-commissions"
    );
    // Reopened, the history is the same (the book is read back from the database).
    drop(store);
    let store = Store::open(&db, true, 64, Some(per_door())).expect("reopen");
    assert_eq!(digest(&store, &DOORS), d);
    let labelled = store.labelled(&Default::default()).expect("labelled");
    assert_eq!(labelled.alarms, 1);
    assert!(!labelled.operations.is_empty());
    // What `export --db` and `calibrate --db` read, through the history's --db.
    let target = DbTarget::parse(&db, None).expect("target");
    let exported = labelled_at(&target, &Default::default()).expect("labelled_at");
    assert_eq!(
        (exported.alarms, exported.operations.len()),
        (labelled.alarms, labelled.operations.len())
    );
    let rows = door_rows_at(&target, 4).expect("door rows");
    assert_eq!(
        rows.iter().map(|(d, _)| d.as_str()).collect::<Vec<_>>(),
        DOORS.to_vec()
    );
    assert!(rows.iter().all(|(_, r)| r.len() == 4), "{rows:?}");
    let mut d = d;
    d["door_rows"] = serde_json::to_value(&rows).expect("json");
    d
}

#[test]
fn both_backends_store_the_same_door_states_alarms_and_events() {
    let sqlite = door_state_alarms_and_events(Backend::Sqlite);
    let postgres = door_state_alarms_and_events(Backend::Postgres);
    assert_eq!(sqlite, postgres);
}

fn tokens_and_dead_letters(b: Backend) {
    let dir = TempDir::new("suite-tokens");
    let db = fresh(b, "tokens", &dir);
    let tokens = Tokens::open(&db).expect("tokens");
    let (rec, text) = tokens
        .create("ops", Scopes::of(&[Scope::Read]), None)
        .expect("create");
    assert!(matches!(
        tokens.create("ops", Scopes::of(&[Scope::Read]), None),
        Err(StoreError::TokenExists { .. })
    ));
    let store = Store::open(&db, false, 16, None).expect("store");
    let id = text.split('_').nth(1).expect("id");
    let (found, hash) = store.token(id).expect("read").expect("found");
    assert_eq!(found, rec);
    assert_eq!(hash.len(), 32);
    assert!(tokens.revoke("ops").expect("revoke").revoked_at.is_some());
    assert!(store.tokens().expect("list")[0].revoked_at.is_some());
    for k in 0..3 {
        let r = NewRejected::new(
            Origin::Mqtt,
            Some("doorwatch/T01-D1/operations"),
            Some("T01-D1"),
            None,
            "bad_json",
            &format!("number {k}"),
            b"{",
        );
        match store.submit_rejected(r).blocking_recv().expect("answer") {
            Ok(Reply::Rejected(_)) => {}
            other => panic!("{other:?}"),
        }
    }
    let all = store.rejected(10, None).expect("list");
    assert_eq!(all.len(), 3);
    assert_eq!(all[0].message, "number 2");
    let page = store.rejected(10, Some(all[0].rejected_id)).expect("page");
    assert_eq!(page, all[1..].to_vec());
}
both!(tokens_and_dead_letters);

/// Two instances on one database writing one door's operations alternately leave the
/// door's state, reports and alarms as one instance writing them all.
#[test]
fn two_instances_on_one_database_advance_a_door_as_one() {
    let ops: Vec<Operation> = crate::doors::history()
        .into_iter()
        .filter(|o| o.door_id == "T02-D1")
        .collect();
    let one = database("one");
    let store = Store::open(&one, false, 16, Some(per_door())).expect("open");
    for o in &ops {
        written(store.submit(Arc::new(o.clone()), estimated(o), Origin::Http));
    }
    let alone = digest(&store, &["T02-D1"]);
    let two = database("two");
    let a = Store::open(&two, false, 16, Some(per_door())).expect("a");
    let b = Store::open(&two, false, 16, Some(per_door())).expect("b");
    for (k, o) in ops.iter().enumerate() {
        let s = if k % 2 == 0 { &a } else { &b };
        written(s.submit(Arc::new(o.clone()), estimated(o), Origin::Http));
    }
    // Both instances warm their books on the same door, then race on it.
    let retried: Vec<_> = ops
        .iter()
        .flat_map(|o| [&a, &b].map(|s| s.submit(Arc::new(o.clone()), estimated(o), Origin::Mqtt)))
        .collect();
    for r in retried {
        assert!(written(r).duplicate, "each retry is a duplicate");
    }
    assert_eq!(digest(&a, &["T02-D1"]), alone);
    assert_eq!(digest(&b, &["T02-D1"]), alone);
    assert_eq!(a.totals().expect("totals").operations, ops.len() as i64);
    assert!(
        alone["alarms"].as_array().is_some_and(|v| !v.is_empty()),
        "the fault opened an alarm: {alone}"
    );
}

/// Retention on PostgreSQL drops whole day partitions; the operations of alarms not
/// closed are kept (moved to the DEFAULT partition), the door summaries stay.
#[test]
fn retention_on_postgres_drops_day_partitions_and_keeps_open_alarms() {
    let db = database("retain");
    let store = Store::open(&db, true, 16, None).expect("open");
    let f = FakeDiagnoser::default();
    for k in 0..10 {
        // 8 and 9 are faults (the fake's threshold): they open an alarm, left open.
        let beta = if k >= 8 { 2.5 } else { 0.8 };
        let o = operation("T01-D1", &k.to_string(), 100, beta);
        let d = f.diagnose(&o);
        written(store.submit(Arc::new(o), Judgement::Done(d), Origin::Http));
    }
    // Age everything to 2020-01-01 (a day partition of its own).
    let old_ms: i64 = 1_577_836_800_000;
    sql(&db, |c| {
        c.batch_execute(&format!(
            "CREATE TABLE operations_p20200101 PARTITION OF operations
                 FOR VALUES FROM ({old_ms}) TO ({});
             CREATE TABLE samples_p20200101 PARTITION OF samples
                 FOR VALUES FROM ({old_ms}) TO ({});
             UPDATE operations SET received_ms = {old_ms} + seq;
             UPDATE samples SET received_ms = {old_ms} + seq;
             UPDATE operation_keys SET received_ms = {old_ms} + seq;",
            old_ms + 86_400_000,
            old_ms + 86_400_000
        ))
        .expect("age")
    });
    let step = Prune {
        operations_before_ms: Some(old_ms + 2 * 86_400_000),
        samples_before_ms: None,
        limit: 5000,
    };
    let pruned = match store.submit_prune(step).blocking_recv().expect("answer") {
        Ok(Reply::Pruned(p)) => p,
        other => panic!("{other:?}"),
    };
    assert_eq!((pruned.operations, pruned.samples), (8, 8));
    let (parts, kept, keys): (i64, i64, i64) = sql(&db, |c| {
        let r = c
            .query_one(
                "SELECT (SELECT count(*) FROM pg_class WHERE relname LIKE '%_p20200101'),
                        (SELECT count(*) FROM operations_default),
                        (SELECT count(*) FROM operation_keys)",
                &[],
            )
            .expect("count");
        (r.get(0), r.get(1), r.get(2))
    });
    assert_eq!(
        (parts, kept, keys),
        (0, 2, 2),
        "partitions gone, open alarm's kept"
    );
    assert!(store.operation("T01-D1", "9").expect("read").is_some());
    assert!(store.operation("T01-D1", "0").expect("read").is_none());
    assert_eq!(
        store.totals().expect("totals").operations,
        10,
        "counts stay"
    );
    // A second step finds nothing more.
    match store.submit_prune(step).blocking_recv().expect("answer") {
        Ok(Reply::Pruned(p)) => assert_eq!(p.operations, 0),
        other => panic!("{other:?}"),
    }
}

/// `serve` on PostgreSQL: operations posted over HTTP are stored and read back.
#[test]
fn the_service_runs_on_postgres_end_to_end() {
    let db = database("serve");
    let s = TestServer::start_with("serve-pg", |c| {
        c.db = db.clone();
        c.keep_samples = true;
    });
    let health = get(&format!("{}/api/v1/health", s.url));
    assert_eq!(health.status, 200, "{}", health.text);
    assert_eq!(health.json["db"], db.to_string_lossy().as_ref());
    for k in 0..5 {
        let o = operation(
            "T03-D2",
            &format!("op-{k}"),
            200,
            if k == 4 { 2.5 } else { 0.8 },
        );
        let a = post(&format!("{}/api/v1/operations", s.url), &body(&o));
        assert_eq!(a.status, 201, "{}", a.text);
        let again = post(&format!("{}/api/v1/operations", s.url), &body(&o));
        assert_eq!(again.json["duplicate"], true, "{}", again.text);
    }
    let ops = get(&format!("{}/api/v1/doors/T03-D2/operations", s.url));
    assert_eq!(ops.status, 200, "{}", ops.text);
    assert_eq!(ops.json.as_array().map(Vec::len), Some(5), "{}", ops.text);
    let one = get(&format!("{}/api/v1/operations/T03-D2/op-4", s.url));
    assert_eq!(one.status, 200, "{}", one.text);
    assert_eq!(one.json["verdict"], "fault");
    let doors = get(&format!("{}/api/v1/doors", s.url));
    assert_eq!(doors.json[0]["counts"]["operations"], 5, "{}", doors.text);
    let alarms = get(&format!("{}/api/v1/alarms", s.url));
    assert_eq!(alarms.status, 200, "{}", alarms.text);
    assert_eq!(
        alarms.json.as_array().map(Vec::len),
        Some(1),
        "{}",
        alarms.text
    );
}

/// `sslmode=verify-full` with the server's CA (`sslrootcert`) connects over TLS;
/// `require` against the system's roots, which do not know that CA, is refused: the
/// certificate is verified whenever TLS is used.
#[test]
fn postgres_over_tls_verifies_the_server_certificate() {
    let dir = TempDir::new("pg-tls");
    let p = crate::transport::pki(&dir, "pg");
    let c = doorwatch_server::store::pg::cluster::TestCluster::start_with(
        false,
        Some((&p.cert, &p.key)),
    )
    .expect("a cluster with TLS");
    c.create_db("tls").expect("database");
    let base = format!("postgres://postgres@127.0.0.1:{}/tls", c.port);
    let verified = PathBuf::from(format!(
        "{base}?sslmode=verify-full&sslrootcert={}",
        p.ca.display()
    ));
    let store = Store::open(&verified, false, 16, None).expect("TLS store");
    let f = FakeDiagnoser::default();
    let o = operation("T01-D1", "tls-1", 100, 0.8);
    let d = f.diagnose(&o);
    written(store.submit(Arc::new(o), Judgement::Done(d), Origin::Http));
    assert_eq!(store.totals().expect("totals").operations, 1);
    let plain = PathBuf::from(format!("{base}?sslmode=disable"));
    let tls_sessions: i64 = {
        let conn = format!("host=127.0.0.1 port={} user=postgres dbname=tls", c.port);
        std::thread::scope(|s| {
            s.spawn(move || {
                let mut cl = postgres::Client::connect(&conn, postgres::NoTls).expect("plain");
                cl.query_one(
                    "SELECT count(*) FROM pg_stat_ssl s JOIN pg_stat_activity a USING (pid)
                     WHERE s.ssl AND a.application_name = 'doorwatch'",
                    &[],
                )
                .expect("count")
                .get(0)
            })
            .join()
            .expect("thread")
        })
    };
    assert!(
        tls_sessions >= 2,
        "writer and reader over TLS: {tls_sessions}"
    );
    let refused = Store::open(
        &PathBuf::from(format!("{base}?sslmode=require")),
        false,
        16,
        None,
    )
    .err()
    .expect("an unknown CA is refused");
    assert!(
        refused.to_string().to_lowercase().contains("certificate"),
        "{refused}"
    );
    drop(store);
    assert!(
        Store::open(&plain, false, 16, None).is_ok(),
        "plain TCP still allowed"
    );
}

/// The kept-samples fixtures (codec 0 and 1, `src/store/codec.rs`) are what the numpy +
/// lz4 script writes.
#[test]
fn the_samples_fixtures_are_what_make_py_writes() {
    assert_make_py_reproduces("samples", 2);
}
