//! The HTTP API end to end: accepted operations, idempotency, queries, every kind of bad
//! input (answered 4xx with a message naming the problem, nothing stored).

use crate::support::*;
use serde_json::{Value, json};
use std::io::{Read, Write};

fn post_op(s: &TestServer, op: &doorwatch::Operation) -> Answer {
    post(&format!("{}/api/v1/operations", s.url), &body(op))
}

#[test]
fn health_answers_on_an_empty_database() {
    let s = TestServer::start("health", false);
    let a = get(&format!("{}/api/v1/health", s.url));
    assert_eq!(a.status, 200, "{}", a.text);
    assert_eq!(a.json["status"], "ok");
    assert_eq!(a.json["totals"]["operations"], 0);
    assert_eq!(a.json["last_seq"], 0);
    assert_eq!(a.json["keep_samples"], false);
}

#[test]
fn an_accepted_operation_is_answered_stored_and_listed() {
    let s = TestServer::start("accept", false);
    let healthy = operation("T01-D3", "op-1", 200, 0.8);
    let faulty = operation("T01-D3", "op-2", 200, 2.5);
    let a = post_op(&s, &healthy);
    assert_eq!(a.status, 201, "{}", a.text);
    assert_eq!(a.json["verdict"], "healthy");
    assert_eq!(a.json["class"], "normal");
    assert_eq!(a.json["duplicate"], false);
    assert_eq!(a.json["operation_id"], "op-1");
    assert!(
        a.json["received_at"]
            .as_str()
            .is_some_and(|t| t.ends_with('Z'))
    );
    assert_eq!(
        a.location.as_deref(),
        Some("/api/v1/operations/T01-D3/op-1")
    );
    let b = post_op(&s, &faulty);
    assert_eq!(b.status, 201, "{}", b.text);
    assert_eq!(
        (b.json["verdict"].as_str(), b.json["class"].as_str()),
        (Some("fault"), Some("roller"))
    );
    assert!(b.json["seq"].as_i64() > a.json["seq"].as_i64());

    let doors = get(&format!("{}/api/v1/doors", s.url));
    assert_eq!(doors.status, 200);
    let d = &doors.json[0];
    assert_eq!(d["door_id"], "T01-D3");
    assert_eq!(d["train"], "T01");
    assert_eq!(d["latest"]["operation_id"], "op-2");
    assert_eq!(d["latest"]["verdict"], "fault");
    assert_eq!(
        d["counts"],
        json!({"operations": 2, "healthy": 1, "fault": 1, "undetermined": 0})
    );

    let ops = get(&format!("{}/api/v1/doors/T01-D3/operations", s.url));
    assert_eq!(ops.status, 200, "{}", ops.text);
    let rows = ops.json.as_array().expect("array");
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0]["operation_id"], "op-1", "oldest first");
    for (row, posted) in rows.iter().zip([&a.json, &b.json]) {
        for k in [
            "operation_id",
            "received_at",
            "verdict",
            "class",
            "spe",
            "t2",
            "seq",
        ] {
            assert_eq!(row[k], posted[k], "field {k}");
        }
        assert_eq!(row["limits"]["spe"], posted["limits"]["spe"]);
        assert_eq!(row["limits"]["t2"], posted["limits"]["t2"]);
        let p = &posted["params"];
        assert_eq!(row["params"]["J_c"], p["close"]["J"]);
        assert_eq!(row["params"]["beta_o"], p["open"]["beta"]);
    }

    let alarms = get(&format!("{}/api/v1/alarms", s.url));
    assert_eq!(
        alarms.json.as_array().map(Vec::len),
        Some(1),
        "{}",
        alarms.text
    );
    assert_eq!(
        alarms.json[0]["opened_seq"], b.json["seq"],
        "{}",
        alarms.text
    );
    assert_eq!(alarms.json[0]["alarm_id"], b.json["alarm_id"]);
    assert_eq!(alarms.json[0]["state"], "open");
    assert_eq!(alarms.json[0]["class"], "roller");
    assert!(
        a.json.get("alarm_id").is_none(),
        "a healthy verdict has no alarm"
    );

    let detail = get(&format!("{}/api/v1/operations/T01-D3/op-2", s.url));
    assert_eq!(detail.status, 200, "{}", detail.text);
    assert_eq!(detail.json["diagnosis"]["rules"], b.json["rules"]);
    assert_eq!(
        detail.json["samples"],
        Value::Null,
        "samples are not kept by default"
    );
    assert_eq!(count(&s.db(), "samples"), 0);
}

#[test]
fn kept_samples_come_back_bit_for_bit() {
    let s = TestServer::start("samples", true);
    let op = operation("T02-D1", "7", 120, 0.9);
    assert_eq!(post_op(&s, &op).status, 201);
    let d = get(&format!("{}/api/v1/operations/T02-D1/7", s.url));
    let back: doorwatch::Strokes =
        serde_json::from_value(d.json["samples"].clone()).expect("strokes");
    assert_eq!(back, op.strokes);
    let none = get(&format!(
        "{}/api/v1/operations/T02-D1/7?samples=false",
        s.url
    ));
    assert_eq!(none.json["samples"], Value::Null);
    assert_eq!(count(&s.db(), "samples"), 1);
}

#[test]
fn a_duplicate_is_idempotent_and_a_reused_id_is_a_conflict() {
    let s = TestServer::start("dup", false);
    let op = operation("T01-D1", "42", 100, 0.8);
    let first = post_op(&s, &op);
    assert_eq!(first.status, 201, "{}", first.text);
    let again = post_op(&s, &op);
    assert_eq!(again.status, 200, "{}", again.text);
    assert_eq!(again.json["duplicate"], true);
    for k in [
        "seq",
        "received_at",
        "verdict",
        "class",
        "spe",
        "t2",
        "params",
    ] {
        assert_eq!(again.json[k], first.json[k], "{k}");
    }
    let mut other = op.clone();
    other.strokes.open.current_a[10] += 0.5;
    let c = post_op(&s, &other);
    assert_eq!(c.status, 409, "{}", c.text);
    assert_eq!(c.json["code"], "conflict");
    assert!(
        c.json["message"].as_str().unwrap_or("").contains("`42`"),
        "{}",
        c.text
    );
    assert_eq!(count(&s.db(), "operations"), 1);
    let d = get(&format!("{}/api/v1/doors", s.url));
    assert_eq!(d.json[0]["counts"]["operations"], 1);
    // The same id on another door is another operation.
    let mut elsewhere = op.clone();
    elsewhere.door_id = "T01-D2".into();
    assert_eq!(post_op(&s, &elsewhere).status, 201);
    assert_eq!(count(&s.db(), "operations"), 2);
}

/// Each bad body, the status it must get, and a fragment its message must contain.
fn bad_bodies() -> Vec<(&'static str, Vec<u8>, u16, &'static str)> {
    let good = serde_json::to_value(operation("T01-D1", "1", 60, 0.8)).expect("json");
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v = good.clone();
        f(&mut v);
        serde_json::to_vec(&v).expect("json")
    };
    let mut truncated = serde_json::to_vec(&good).expect("json");
    truncated.truncate(truncated.len() / 2);
    vec![
        (
            "syntax",
            b"{\"operation_id\": \"1\",, }".to_vec(),
            400,
            "bad JSON at line 1, column",
        ),
        ("truncated", truncated, 400, "EOF"),
        ("empty", Vec::new(), 400, "empty"),
        ("array", b"[1, 2]".to_vec(), 400, "expected a JSON object"),
        (
            "trailing",
            [serde_json::to_vec(&good).expect("json"), b"x".to_vec()].concat(),
            400,
            "trailing characters",
        ),
        (
            "missing stroke",
            edit(&|v| {
                v["strokes"].as_object_mut().map(|o| o.remove("close"));
            }),
            400,
            "missing field `close`",
        ),
        (
            "missing door",
            edit(&|v| {
                v.as_object_mut().map(|o| o.remove("door_id"));
            }),
            400,
            "missing field `door_id`",
        ),
        (
            "non-numeric",
            edit(&|v| v["strokes"]["open"]["current_a"][5] = json!("1.5A")),
            400,
            "strokes.open.current_a[5]",
        ),
        (
            "null sample",
            edit(&|v| v["strokes"]["close"]["angle_rad"][0] = Value::Null),
            400,
            "strokes.close.angle_rad[0]",
        ),
        (
            "mismatched",
            edit(&|v| {
                v["strokes"]["open"]["voltage_v"]
                    .as_array_mut()
                    .map(|a| a.pop());
            }),
            422,
            "`voltage_v` has 59 samples but `time_s` has 60",
        ),
        (
            "too few",
            serde_json::to_vec(&operation("T01-D1", "1", 20, 0.8)).expect("json"),
            422,
            "20 samples, at least 50",
        ),
        (
            "time backwards",
            edit(&|v| v["strokes"]["open"]["time_s"][3] = json!(0.0)),
            422,
            "does not increase",
        ),
        (
            "bad profile",
            edit(&|v| v["profile_s"] = json!(-3.0)),
            422,
            "profile_s",
        ),
        (
            "empty id",
            edit(&|v| v["operation_id"] = json!("")),
            422,
            "`operation_id` is empty",
        ),
        (
            "unknown stroke",
            edit(&|v| v["strokes"]["middle"] = v["strokes"]["open"].clone()),
            400,
            "unknown field `middle`",
        ),
        (
            "time without offset",
            edit(&|v| v["started_at"] = json!("2026-01-05T07:31:12")),
            400,
            "started_at",
        ),
        (
            "temperature as text",
            edit(&|v| v["ambient_c"] = json!("4.5")),
            400,
            "ambient_c",
        ),
    ]
}

#[test]
fn an_operation_with_time_and_temperature_is_accepted() {
    let s = TestServer::start("timed", false);
    let mut op = operation("T01-D3", "op-t", 200, 0.8);
    op.started_at = Some("2026-01-05T08:31:12+01:00".parse().expect("time"));
    op.ambient_c = Some(-3.5);
    let b = body(&op);
    let text = String::from_utf8_lossy(&b);
    assert!(
        text.contains(r#""started_at":"2026-01-05T07:31:12Z","ambient_c":-3.5,"#),
        "{}",
        &text[..text.len().min(160)]
    );
    let a = post_op(&s, &op);
    assert_eq!(a.status, 201, "{}", a.text);
    assert_eq!(a.json["verdict"], "healthy");
    assert_eq!(a.json["operation_id"], "op-t");
}

#[test]
fn every_bad_body_is_refused_with_a_message_and_nothing_is_stored() {
    let s = TestServer::start("bad", true);
    for (what, body, status, fragment) in bad_bodies() {
        let a = post(&format!("{}/api/v1/operations", s.url), &body);
        assert_eq!(a.status, status, "{what}: {}", a.text);
        assert!(a.content_type.starts_with("application/json"), "{what}");
        let msg = a.json["message"].as_str().unwrap_or_default();
        assert!(
            msg.contains(fragment),
            "{what}: message {msg:?} lacks {fragment:?}"
        );
        assert_eq!(a.json["status"], status, "{what}");
    }
    for table in ["operations", "samples", "doors"] {
        assert_eq!(count(&s.db(), table), 0, "{table}");
    }
    let h = get(&format!("{}/api/v1/health", s.url));
    assert_eq!(h.json["counters"]["rejected_http"], bad_bodies().len());
}

#[test]
fn an_oversize_body_gets_413_with_or_without_a_length() {
    let s = TestServer::start_with("big", |c| c.max_body_bytes = 64 * 1024);
    let op = operation("T01-D1", "big", 2000, 0.8);
    let data = body(&op);
    // With a Content-Length (refused before reading), and chunked without one (the limit
    // is enforced while reading). The server may answer and close before the whole body
    // is sent, so write errors are tolerated and the answer read from the socket.
    for chunked in [false, true] {
        let mut tcp =
            std::net::TcpStream::connect(s.url.trim_start_matches("http://")).expect("connect");
        let framing = if chunked {
            "Transfer-Encoding: chunked".to_string()
        } else {
            format!("Content-Length: {}", data.len())
        };
        write!(tcp, "POST /api/v1/operations HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n{framing}\r\nConnection: close\r\n\r\n").expect("write");
        for chunk in data.chunks(8192) {
            let ok = if chunked {
                write!(tcp, "{:x}\r\n", chunk.len()).is_ok()
                    && tcp.write_all(chunk).is_ok()
                    && tcp.write_all(b"\r\n").is_ok()
            } else {
                tcp.write_all(chunk).is_ok()
            };
            if !ok {
                break;
            }
        }
        if chunked {
            let _ = tcp.write_all(b"0\r\n\r\n");
        }
        let mut reply = Vec::new();
        let _ = tcp.read_to_end(&mut reply);
        let reply = String::from_utf8_lossy(&reply);
        assert!(
            reply.starts_with("HTTP/1.1 413"),
            "chunked={chunked}: {reply}"
        );
        assert!(reply.contains("65536"), "chunked={chunked}: {reply}");
    }
    assert_eq!(count(&s.db(), "operations"), 0);
    // A small one still passes.
    assert_eq!(
        post(
            &format!("{}/api/v1/operations", s.url),
            &body(&operation("T01-D1", "ok", 60, 0.8))
        )
        .status,
        201
    );
}

#[test]
fn queries_page_filter_and_refuse_nonsense() {
    let s = TestServer::start("query", false);
    for k in 0..10 {
        let beta = if k % 3 == 0 { 2.5 } else { 0.8 };
        assert_eq!(
            post_op(&s, &operation("T03-D2", &format!("{k}"), 60, beta)).status,
            201
        );
    }
    let url = |q: &str| format!("{}/api/v1/doors/T03-D2/operations{q}", s.url);
    let ids = |a: &Answer| -> Vec<String> {
        a.json
            .as_array()
            .expect("array")
            .iter()
            .map(|r| r["operation_id"].as_str().unwrap_or("").to_string())
            .collect()
    };
    assert_eq!(ids(&get(&url("?limit=3"))), ["0", "1", "2"]);
    assert_eq!(ids(&get(&url("?limit=3&latest=true"))), ["7", "8", "9"]);
    let all = get(&url(""));
    let seq3 = all.json[3]["seq"].as_i64().expect("seq");
    assert_eq!(
        ids(&get(&url(&format!("?after_seq={seq3}&limit=2")))),
        ["4", "5"]
    );
    let t0 = all.json[0]["received_at"].as_str().expect("t").to_string();
    assert_eq!(
        get(&url(&format!("?since={t0}")))
            .json
            .as_array()
            .map(Vec::len),
        Some(10)
    );
    assert_eq!(
        get(&url("?since=2999-01-01T00:00:00Z"))
            .json
            .as_array()
            .map(Vec::len),
        Some(0)
    );
    assert_eq!(
        get(&url("?since=0")).json.as_array().map(Vec::len),
        Some(10)
    );
    // Faults at 0, 3, 6, 9: one alarm for the door's episode, counting all four.
    let alarms = get(&format!("{}/api/v1/alarms?door=T03-D2&limit=2", s.url));
    let list = alarms.json.as_array().expect("array");
    assert_eq!(list.len(), 1, "{}", alarms.text);
    assert_eq!(list[0]["faults"], 4, "{}", alarms.text);
    assert_eq!(list[0]["opened_seq"], all.json[0]["seq"]);
    assert_eq!(list[0]["last_seq"], all.json[9]["seq"]);
    assert_eq!(
        get(&format!("{}/api/v1/alarms?door=T03-D1", s.url)).json,
        serde_json::json!([])
    );

    for (q, fragment) in [
        ("?limit=0", "`limit=0`"),
        ("?limit=abc", "`limit=abc`"),
        ("?since=yesterday", "`since`"),
        ("?limt=3", "unknown query parameter `limt`"),
        ("?latest=maybe", "`latest=maybe`"),
        ("?limit=1&limit=2", "given twice"),
    ] {
        let a = get(&url(q));
        assert_eq!(a.status, 400, "{q}: {}", a.text);
        assert!(
            a.json["message"].as_str().unwrap_or("").contains(fragment),
            "{q}: {}",
            a.text
        );
    }
    let a = get(&format!("{}/api/v1/doors/T99-D9/operations", s.url));
    assert_eq!(a.status, 404, "{}", a.text);
    assert!(a.json["message"].as_str().unwrap_or("").contains("T99-D9"));
    assert_eq!(
        get(&format!("{}/api/v1/operations/T03-D2/nope", s.url)).status,
        404
    );
    let a = get(&format!("{}/api/v1/no/such/route", s.url));
    assert_eq!(
        (a.status, a.json["code"].as_str()),
        (404, Some("not_found"))
    );
    let a = send("DELETE", &format!("{}/api/v1/doors", s.url));
    assert_eq!(
        (a.status, a.json["code"].as_str()),
        (405, Some("method_not_allowed")),
        "{}",
        a.text
    );
}

#[test]
fn concurrent_posts_are_all_stored_once() {
    let s = TestServer::start("concurrent", false);
    let url = format!("{}/api/v1/operations", s.url);
    std::thread::scope(|scope| {
        for t in 0..6 {
            let url = url.clone();
            scope.spawn(move || {
                for k in 0..10 {
                    let a = post(
                        &url,
                        &body(&operation(&format!("T0{t}-D1"), &format!("{k}"), 80, 0.8)),
                    );
                    assert_eq!(a.status, 201, "{}", a.text);
                }
            });
        }
    });
    assert_eq!(count(&s.db(), "operations"), 60);
    let h = get(&format!("{}/api/v1/health", s.url));
    assert_eq!(h.json["totals"]["operations"], 60);
    assert_eq!(h.json["totals"]["doors"], 6);
    assert!(h.json["counters"]["commits"].as_i64().unwrap_or(0) <= 60);
}

#[test]
fn doors_come_a_page_at_a_time_by_id() {
    let s = TestServer::start("doors-page", false);
    for d in ["T02-D1", "T01-D2", "T01-D1", "T03-D1", "T01-D3"] {
        assert_eq!(post_op(&s, &operation(d, "1", 60, 0.8)).status, 201);
    }
    let ids = |q: &str| -> Vec<String> {
        let a = get(&format!("{}/api/v1/doors{q}", s.url));
        assert_eq!(a.status, 200, "{q}: {}", a.text);
        a.json
            .as_array()
            .expect("array")
            .iter()
            .map(|d| d["door_id"].as_str().expect("id").to_string())
            .collect()
    };
    assert_eq!(ids(""), ["T01-D1", "T01-D2", "T01-D3", "T02-D1", "T03-D1"]);
    assert_eq!(ids("?limit=2"), ["T01-D1", "T01-D2"]);
    assert_eq!(ids("?limit=2&after=T01-D2"), ["T01-D3", "T02-D1"]);
    assert_eq!(ids("?after=T02-D1"), ["T03-D1"]);
    assert!(ids("?after=T03-D1").is_empty());
    for bad in ["?limit=0", "?limit=100001", "?page=2"] {
        assert_eq!(
            get(&format!("{}/api/v1/doors{bad}", s.url)).status,
            400,
            "{bad}"
        );
    }
}

#[test]
fn retention_deletes_old_operations_and_samples() {
    let s = TestServer::start_with("retention", |c| {
        c.keep_samples = true;
        c.retain_days = Some(30.0);
        c.retain_samples_days = Some(7.0);
    });
    for k in 0..6 {
        assert_eq!(
            post_op(&s, &operation("T01-D1", &k.to_string(), 60, 0.8)).status,
            201
        );
    }
    // 0, 1: 40 days old; 2, 3: 10 days; 4, 5: new.
    let day = 86_400_000i64;
    let now = doorwatch_server::time::now_ms();
    let c = rusqlite::Connection::open(s.db()).expect("db");
    for (ids, age) in [("'0','1'", 40), ("'2','3'", 10)] {
        c.execute(
            &format!("UPDATE operations SET received_ms = ?1 WHERE operation_id IN ({ids})"),
            [now - age * day],
        )
        .expect("age");
    }
    let svc = s.server.as_ref().expect("server").service().clone();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("rt");
    let n = rt.block_on(doorwatch_server::retention::prune_now(&svc));
    assert_eq!((n.operations, n.samples), (2, 4), "{n:?}");
    assert_eq!(count(&s.db(), "operations"), 4);
    assert_eq!(count(&s.db(), "samples"), 2);
    let d = get(&format!("{}/api/v1/doors/T01-D1/operations", s.url));
    assert_eq!(d.json.as_array().map(Vec::len), Some(4));
    let again = rt.block_on(doorwatch_server::retention::prune_now(&svc));
    assert_eq!((again.operations, again.samples), (0, 0));
}
