//! Property tests over the payload parser and the ingestion path: arbitrary bytes and
//! mutated valid bodies never panic, and never leave a partial write — after each
//! payload the database holds exactly the operations accepted so far, each complete.

use crate::support::*;
use doorwatch_server::fake::FakeDiagnoser;
use doorwatch_server::payload::{PayloadLimits, parse_operation};

fn limits() -> PayloadLimits {
    PayloadLimits {
        max_body_bytes: 1 << 20,
        ..PayloadLimits::default()
    }
}
use doorwatch_server::{IngestError, Origin, Service, ServiceConfig};
use proptest::prelude::*;
use std::sync::Arc;

fn small_valid() -> Vec<u8> {
    body(&operation("T01-D1", "base", 50, 0.8))
}

/// Tokens that are likely to make interesting JSON when spliced in.
const TOKENS: &[&str] = &[
    "null",
    "\"x\"",
    "1e999",
    "-",
    "[",
    "]",
    "{",
    "}",
    ",",
    ":",
    "true",
    "0",
    "-0.0",
    "\"\"",
    "\"strokes\"",
    "\"open\"",
    "\"time_s\"",
    "NaN",
    "\u{0}",
    "\\u0000",
    "\"T01/D1\"",
    "1e-400",
];

#[derive(Debug, Clone)]
enum Mutation {
    Flip(usize, u8),
    Delete(usize, usize),
    Insert(usize, usize),
    Truncate(usize),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        (any::<usize>(), any::<u8>()).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<usize>(), 1usize..40).prop_map(|(i, n)| Mutation::Delete(i, n)),
        (any::<usize>(), 0..TOKENS.len()).prop_map(|(i, t)| Mutation::Insert(i, t)),
        any::<usize>().prop_map(Mutation::Truncate),
    ]
}

fn apply(mut b: Vec<u8>, muts: &[Mutation]) -> Vec<u8> {
    for m in muts {
        if b.is_empty() {
            break;
        }
        match *m {
            Mutation::Flip(i, x) => {
                let i = i % b.len();
                b[i] ^= x.max(1);
            }
            Mutation::Delete(i, n) => {
                let i = i % b.len();
                let j = (i + n).min(b.len());
                b.drain(i..j);
            }
            Mutation::Insert(i, t) => {
                let i = i % (b.len() + 1);
                b.splice(i..i, TOKENS[t].bytes());
            }
            Mutation::Truncate(i) => b.truncate(i % b.len()),
        }
    }
    b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_the_parser(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        // Anything this short cannot hold two strokes of 50 samples.
        prop_assert!(parse_operation(&bytes, &limits()).is_err());
    }

    #[test]
    fn mutated_bodies_never_panic_the_parser(muts in proptest::collection::vec(mutation(), 1..6)) {
        let b = apply(small_valid(), &muts);
        if let Ok(op) = parse_operation(&b, &limits()) {
            // Whatever passes is a valid operation.
            prop_assert!(op.validate().is_ok());
        }
    }
}

/// The ingestion path under mutated payloads: accepted ⇔ stored, complete; refused ⇒
/// nothing stored.
#[test]
fn mutated_payloads_never_leave_a_partial_write() {
    let dir = TempDir::new("fuzz-ingest");
    let cfg = ServiceConfig {
        db: dir.join("f.sqlite"),
        keep_samples: true,
        ..ServiceConfig::default()
    };
    let svc =
        Arc::new(Service::new(cfg, Arc::new(FakeDiagnoser::default()).into()).expect("service"));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: 150,
        ..ProptestConfig::default()
    });
    let base = small_valid();
    let strategy = (proptest::collection::vec(mutation(), 0..4), 0u32..1000);
    let stored = std::cell::RefCell::new(std::collections::BTreeSet::new());
    let (accepted, refused) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner
        .run(&strategy, |(muts, salt)| {
            // Give each case its own id so that an accepted one is a new row.
            let text = String::from_utf8_lossy(&base).replace("\"base\"", &format!("\"c{salt}\""));
            let b = apply(text.into_bytes(), &muts);
            let r = rt.block_on(svc.ingest(axum::body::Bytes::from(b), Origin::Http));
            match r {
                Ok(ing) => {
                    accepted.set(accepted.get() + 1);
                    stored.borrow_mut().insert((ing.diagnosis.door_id.clone(), ing.diagnosis.operation_id.clone()));
                }
                Err(IngestError::Payload(_)) | Err(IngestError::Store(doorwatch_server::StoreError::Conflict { .. })) => refused.set(refused.get() + 1),
                Err(e) => return Err(proptest::test_runner::TestCaseError::fail(format!("unexpected {e}"))),
            }
            let c = rusqlite::Connection::open(dir.join("f.sqlite")).expect("db");
            let (ops, samples, doors): (i64, i64, i64) = c
                .query_row(
                    "SELECT (SELECT count(*) FROM operations), (SELECT count(*) FROM samples), (SELECT COALESCE(sum(operations), 0) FROM doors)",
                    [],
                    |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
                )
                .expect("counts");
            prop_assert_eq!(ops, stored.borrow().len() as i64);
            prop_assert_eq!(samples, ops);
            prop_assert_eq!(doors, ops);
            Ok(())
        })
        .expect("property");
    let (a, r) = (accepted.get(), refused.get());
    assert!(
        a > 0 && r > 0,
        "both outcomes exercised: {a} accepted, {r} refused"
    );
}

/// The real model (the rig's), with per-door state, behind the whole ingestion path:
/// mutated copies of a real simulated operation are parsed, estimated, judged with the
/// door's state and stored — or refused — and never panic (a diagnoser panic would be
/// `IngestError::Internal`). `bench/fuzz/run.sh` runs the same for a stated time.
#[test]
fn mutated_real_operations_never_panic_the_real_model() {
    let dir = TempDir::new("fuzz-model");
    let cfg = ServiceConfig {
        db: dir.join("m.sqlite"),
        ..ServiceConfig::default()
    };
    let engine = doorwatch_server::Engine::PerDoor {
        judge: doorwatch_server::store::PerDoor {
            model: crate::doors::model(),
            config: doorwatch::door::HistoryConfig::default(),
        },
        mode: doorwatch_server::HistoryMode::On,
    };
    let svc = Arc::new(Service::new(cfg, engine).expect("service"));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .expect("runtime");
    let first = crate::doors::rig().swap_remove(0);
    let base = String::from_utf8_lossy(&body(&first)).into_owned();
    let id = serde_json::to_string(&first.operation_id).expect("id");
    // bench/fuzz/run.sh sets more cases and a new seed per round; CI runs 60 of seed 0.
    let env = |k: &str, d: u64| {
        std::env::var(k)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let seed = env("DOORWATCH_FUZZ_SEED", 0);
    let mut seed_bytes = [0u8; 32];
    seed_bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let mut runner = proptest::test_runner::TestRunner::new_with_rng(
        ProptestConfig {
            cases: env("DOORWATCH_FUZZ_CASES", 60) as u32,
            ..ProptestConfig::default()
        },
        proptest::test_runner::TestRng::from_seed(
            proptest::test_runner::RngAlgorithm::ChaCha,
            &seed_bytes,
        ),
    );
    let strategy = (proptest::collection::vec(mutation(), 0..6), 0u32..100_000);
    let (accepted, refused) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
    runner
        .run(&strategy, |(muts, salt)| {
            let text = base.replacen(&id, &format!("\"m{salt}\""), 1);
            let b = apply(text.into_bytes(), &muts);
            match rt.block_on(svc.ingest(axum::body::Bytes::from(b), Origin::Http)) {
                Ok(_) => accepted.set(accepted.get() + 1),
                Err(IngestError::Payload(_) | IngestError::Store(_)) => {
                    refused.set(refused.get() + 1)
                }
                Err(e) => {
                    return Err(proptest::test_runner::TestCaseError::fail(format!(
                        "unexpected {e}"
                    )));
                }
            }
            Ok(())
        })
        .expect("property");
    assert!(accepted.get() > 0, "some mutated operations are accepted");
    println!(
        "fuzz seed {seed}: {} accepted, {} refused, no panic",
        accepted.get(),
        refused.get()
    );
}
