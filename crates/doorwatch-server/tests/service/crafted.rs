//! The crafted inputs of issue 16, each over HTTP: a 4xx naming the problem (never a
//! panic or a 500), nothing stored, and a clean log (no raw control characters, no
//! forged line).

use crate::support::*;
use serde_json::{Value, json};
use std::io::Write;
use std::sync::{Mutex, OnceLock};

/// Everything the service logs during the test binary (one global subscriber).
static LOG: OnceLock<&'static Mutex<Vec<u8>>> = OnceLock::new();

struct Sink(&'static Mutex<Vec<u8>>);

impl Write for Sink {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        if let Ok(mut v) = self.0.lock() {
            v.extend_from_slice(b);
        }
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

fn log_capture() -> &'static Mutex<Vec<u8>> {
    LOG.get_or_init(|| {
        let buf: &'static Mutex<Vec<u8>> = Box::leak(Box::new(Mutex::new(Vec::new())));
        let _ = tracing_subscriber::fmt()
            .with_max_level(tracing::Level::INFO)
            .with_ansi(false)
            .with_writer(move || Sink(buf))
            .try_init();
        buf
    })
}

fn crafted() -> Vec<(&'static str, Vec<u8>, u16, &'static str)> {
    let good = serde_json::to_value(operation("T09-D1", "c-1", 60, 0.8)).expect("json");
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v = good.clone();
        f(&mut v);
        serde_json::to_vec(&v).expect("json")
    };
    // 4,097 samples 2^-70 s apart: overflowed the estimator's sample counts (a panic).
    let ts = 5.421010862427521e-22;
    let t: Vec<f64> = (0..4097).map(|k| k as f64 * ts).collect();
    let th: Vec<f64> = (0..4097).map(|k| k as f64 * 1e-3).collect();
    let overflow = json!({"time_s": t, "current_a": th, "voltage_v": th, "angle_rad": th});
    vec![
        (
            "overflowing sample period",
            edit(&|v| v["strokes"]["open"] = overflow.clone()),
            422,
            "sample period 5.421010862427521e-22 s is outside",
        ),
        (
            "look-alike door id",
            edit(&|v| v["door_id"] = json!("T09\u{2010}D1")),
            422,
            "U+2010",
        ),
        (
            "Cyrillic door id",
            edit(&|v| v["door_id"] = json!("\u{422}09-D1")),
            422,
            "U+0422",
        ),
        (
            "newline door id",
            edit(&|v| v["door_id"] = json!("T09-D1\n2026-01-01T00:00:00Z ERROR forged")),
            422,
            "contains '\\n'",
        ),
        (
            "newline operation id",
            edit(&|v| v["operation_id"] = json!("c-2\r\nINFO forged")),
            422,
            "contains '\\r'",
        ),
        (
            "dot id",
            edit(&|v| v["door_id"] = json!("..")),
            422,
            "may not be `..`",
        ),
        (
            "huge label",
            edit(&|v| v["label"] = json!("x".repeat(1 << 20))),
            422,
            "`label` has 1048576 bytes",
        ),
        (
            "long id",
            edit(&|v| v["operation_id"] = json!("9".repeat(65))),
            422,
            "`operation_id` has 65 bytes",
        ),
    ]
}

#[test]
fn every_crafted_input_is_a_4xx_with_nothing_stored_and_a_clean_log() {
    let log = log_capture();
    let s = TestServer::start("crafted", true);
    let url = format!("{}/api/v1/operations", s.url);
    for (what, body, status, fragment) in crafted() {
        let a = post(&url, &body);
        assert_eq!(a.status, status, "{what}: {}", a.text);
        let msg = a.json["message"].as_str().unwrap_or_default();
        assert!(msg.contains(fragment), "{what}: {msg:?} lacks {fragment:?}");
        assert!(
            !msg.contains('\n') && !msg.contains('\r'),
            "{what}: {msg:?}"
        );
    }
    // A text/plain POST (what a web page may send across origins without a preflight).
    let good = body(&operation("T09-D1", "c-3", 60, 0.8));
    for ct in ["text/plain", "application/x-www-form-urlencoded", ""] {
        let mut req = ureq::http::Request::builder().method("POST").uri(&url);
        if !ct.is_empty() {
            req = req.header("content-type", ct);
        }
        let a = send_request(req.body(good.clone()).expect("request"));
        assert_eq!(a.status, 415, "{ct}: {}", a.text);
        assert_eq!(a.json["code"], "unsupported_media_type", "{ct}");
    }
    // With a charset parameter, JSON is accepted.
    let req = ureq::http::Request::builder()
        .method("POST")
        .uri(&url)
        .header("content-type", "application/json; charset=utf-8");
    let a = send_request(req.body(good).expect("request"));
    assert_eq!(a.status, 201, "{}", a.text);
    for table in ["samples", "doors"] {
        assert_eq!(count(&s.db(), table), 1, "{table}");
    }
    let h = get(&format!("{}/api/v1/health", s.url));
    assert_eq!(h.json["counters"]["rejected_http"], crafted().len() + 3);
    let text = String::from_utf8_lossy(&log.lock().expect("log")).into_owned();
    assert!(text.contains("operation refused"), "{text}");
    assert!(
        text.contains("T09-D1\\n2026-01-01T00:00:00Z ERROR forged"),
        "{text}"
    );
    for line in text.lines() {
        assert!(
            !line.contains("forged") || line.contains("operation refused"),
            "{line}"
        );
        assert!(!line.contains('\r'), "{line:?}");
    }
}
