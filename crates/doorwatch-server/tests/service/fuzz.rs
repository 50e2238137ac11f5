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
