//! CBOR on the wire: `POST /api/v1/operations` with `Content-Type: application/cbor`,
//! MQTT payloads recognised by their content-type property or their first byte, and
//! `replay --cbor` (the library's `Prepared::with_encoding`) over HTTP and MQTT.

use crate::support::*;
use doorwatch_server::MqttConfig;
use doorwatch_server::cbor::encode;
use doorwatch_server::payload::Encoding;
use doorwatch_server::replay::{Prepared, ReplayConfig, Target, replay};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::PublishProperties;
use rumqttc::v5::{Client, MqttOptions};
use std::time::Duration;

const CBOR: &str = "application/cbor";

fn ops_url(s: &TestServer) -> String {
    format!("{}/api/v1/operations", s.url)
}

fn fixture(name: &str) -> Vec<u8> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/cbor");
    std::fs::read(p.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn a_cbor_post_stores_the_same_operation_as_its_json() {
    let s = TestServer::start("cbor-http", true);
    let op = operation("T03-D2", "c1", 200, 0.8);
    let a = post_typed(&ops_url(&s), &encode::operation(&op), CBOR);
    assert_eq!(a.status, 201, "{}", a.text);
    assert_eq!(a.json["operation_id"], "c1");
    // The same operation as JSON is an idempotent duplicate: the stored content (its
    // fingerprint over every field and sample) is identical.
    let j = post(&ops_url(&s), &body(&op));
    assert_eq!(j.status, 200, "{}", j.text);
    assert_eq!(j.json["duplicate"], true);
    assert_eq!(j.json["verdict"], a.json["verdict"]);
    // One sample changed in the CBOR form: a conflict, not a duplicate.
    let mut other = op.clone();
    other.strokes.close.current_a[100] += 1e-9;
    let c = post_typed(&ops_url(&s), &encode::operation(&other), CBOR);
    assert_eq!(c.status, 409, "{}", c.text);
    // The kept samples come back bit for bit.
    let d = get(&format!("{}/api/v1/operations/T03-D2/c1", s.url));
    let back: doorwatch::Strokes =
        serde_json::from_value(d.json["samples"].clone()).expect("strokes");
    assert_eq!(back, op.strokes);
    // The fixture written by Python's cbor2 (typed float32) is accepted as well, and a
    // JSON copy of it is its duplicate.
    let f = post_typed(&ops_url(&s), &fixture("typed_f32_le.cbor"), CBOR);
    assert_eq!(f.status, 201, "{}", f.text);
    let fj = post(&ops_url(&s), &fixture("op32.json"));
    assert_eq!(
        (fj.status, &fj.json["duplicate"]),
        (200, &true.into()),
        "{}",
        fj.text
    );
    assert_eq!(count(&s.db(), "operations"), 2);
}

#[test]
fn bad_cbor_is_refused_with_a_status_code_and_a_message() {
    let s = TestServer::start_with("cbor-bad", |c| c.max_body_bytes = 64 * 1024);
    let good = encode::operation(&operation("T01-D1", "g", 60, 0.8));
    let mut trailing = good.clone();
    trailing.push(0);
    let short = encode::operation(&operation("T01-D1", "short", 10, 0.8));
    let cases: Vec<(&str, Vec<u8>, u16, &str, &str)> = vec![
        ("empty", vec![], 400, "empty", "empty"),
        (
            "truncated",
            good[..good.len() / 2].to_vec(),
            400,
            "bad_cbor",
            "bytes left",
        ),
        ("trailing", trailing, 400, "bad_cbor", "1 trailing bytes"),
        (
            "json sent as cbor",
            body(&operation("T01-D1", "j", 60, 0.8)),
            400,
            "bad_cbor",
            "looks like JSON",
        ),
        (
            "wrong tag",
            fixture("bad_tag.cbor"),
            400,
            "bad_cbor",
            "strokes.open.voltage_v: tag 84 is not accepted",
        ),
        (
            "ragged typed array",
            fixture("bad_length.cbor"),
            400,
            "bad_cbor",
            "not a multiple of 8",
        ),
        (
            "too few samples",
            short,
            422,
            "invalid",
            "10 samples, at least 50",
        ),
        (
            "oversize",
            encode::operation(&operation("T01-D1", "big", 2000, 0.8)),
            413,
            "too_large",
            "65536",
        ),
    ];
    for (what, bytes, status, code, needle) in &cases {
        let a = post_typed(&ops_url(&s), bytes, CBOR);
        assert_eq!(a.status, *status, "{what}: {}", a.text);
        assert_eq!(a.json["code"], *code, "{what}: {}", a.text);
        let msg = a.json["message"].as_str().unwrap_or_default();
        assert!(msg.contains(needle), "{what}: {msg}");
    }
    // Other media types are still 415, naming both accepted ones.
    let a = post_typed(&ops_url(&s), &good, "application/octet-stream");
    assert_eq!(a.status, 415, "{}", a.text);
    assert!(a.text.contains("application/cbor"), "{}", a.text);
    // The parameters of the media type are ignored, the case too.
    let a = post_typed(&ops_url(&s), &good, "Application/CBOR; foo=bar");
    assert_eq!(a.status, 201, "{}", a.text);
    assert_eq!(count(&s.db(), "operations"), 1);
}

fn broker_port(broker: &Broker) -> u16 {
    broker
        .url
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("port")
}

/// Publishes at QoS 1, with the content-type property when given; waits for the PUBACKs.
fn publish(broker: &Broker, msgs: &[(&str, Vec<u8>, Option<&str>)]) {
    let mut opts = MqttOptions::new(
        format!("cbor-{}", free_port()),
        "127.0.0.1",
        broker_port(broker),
    );
    opts.set_max_packet_size(Some(1 << 26));
    let (client, mut conn) = Client::new(opts, 64);
    for (topic, payload, ct) in msgs {
        let props = PublishProperties {
            content_type: ct.map(str::to_string),
            ..PublishProperties::default()
        };
        client
            .publish_with_properties(*topic, QoS::AtLeastOnce, false, payload.clone(), props)
            .expect("publish");
    }
    let mut acks = 0;
    while acks < msgs.len() {
        match conn.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(rumqttc::v5::Event::Incoming(rumqttc::v5::mqttbytes::v5::Packet::PubAck(_)))) => {
                acks += 1
            }
            Ok(Ok(_)) => {}
            other => panic!("publishing: {other:?}"),
        }
    }
    let _ = client.disconnect();
}

#[test]
fn mqtt_cbor_by_property_or_first_byte_is_stored_and_bad_cbor_is_a_dead_letter() {
    let broker = Broker::start();
    let s = TestServer::start_with("cbor-mqtt", |c| {
        c.keep_samples = true;
        c.mqtt = Some(MqttConfig {
            url: broker.url.clone(),
            ..MqttConfig::default()
        })
    });
    let t = "doorwatch/T07-D1/operations";
    let by_prop = operation("T07-D1", "p1", 80, 0.8);
    let by_byte = operation("T07-D1", "b1", 80, 0.8);
    let mut bad = encode::operation(&operation("T07-D1", "x1", 80, 0.8));
    bad.truncate(bad.len() - 5);
    publish(
        &broker,
        &[
            (t, encode::operation(&by_prop), Some(CBOR)),
            (t, encode::operation(&by_byte), None),
            (
                t,
                body(&operation("T07-D1", "j1", 80, 0.8)),
                Some("application/json"),
            ),
            (t, bad, Some(CBOR)),
        ],
    );
    wait_until(20.0, "4 MQTT acknowledgements", || {
        get(&format!("{}/api/v1/health", s.url)).json["counters"]["mqtt_acked"] == 4
    });
    assert_eq!(count(&s.db(), "operations"), 3);
    for op in [&by_prop, &by_byte] {
        let d = get(&format!(
            "{}/api/v1/operations/T07-D1/{}",
            s.url, op.operation_id
        ));
        assert_eq!(d.status, 200, "{}", d.text);
        let back: doorwatch::Strokes =
            serde_json::from_value(d.json["samples"].clone()).expect("strokes");
        assert_eq!(back, op.strokes);
    }
    let dead = get(&format!("{}/api/v1/rejected", s.url)).json;
    let dead = dead.as_array().expect("rows");
    assert_eq!(dead.len(), 1, "{dead:?}");
    assert_eq!(dead[0]["code"], "bad_cbor");
    assert!(
        dead[0]["message"]
            .as_str()
            .unwrap_or("")
            .contains("bytes left"),
        "{dead:?}"
    );
}

#[test]
fn replay_cbor_over_http_and_mqtt_stores_every_operation() {
    let broker = Broker::start();
    let s = TestServer::start_with("cbor-replay", |c| {
        c.mqtt = Some(MqttConfig {
            url: broker.url.clone(),
            ..MqttConfig::default()
        })
    });
    let ops: Vec<Prepared> = (0..6)
        .map(|k| {
            Prepared::with_encoding(
                &operation("T08-D4", &format!("r{k}"), 80, 0.8),
                Encoding::Cbor,
            )
            .expect("prepare")
        })
        .collect();
    let mut cfg = ReplayConfig {
        target: Target::Http(s.url.clone()),
        rate: 0.0,
        concurrency: 2,
        repeat: 1,
        timeout_s: 10.0,
        token: None,
        ca: None,
    };
    let r = replay(&ops, &cfg, None, &|_| {}).expect("replay http");
    assert_eq!((r.accepted, r.rejected, r.failed), (6, 0, 0), "{r:?}");
    cfg.target = Target::Mqtt {
        url: broker.url.clone(),
        topic: "doorwatch/{door}/operations".into(),
        auth: Default::default(),
    };
    cfg.repeat = 2; // the copy gets new ids (`.r1`): 6 new operations
    let r = replay(&ops, &cfg, None, &|_| {}).expect("replay mqtt");
    assert_eq!((r.accepted, r.failed), (12, 0), "{r:?}");
    wait_until(20.0, "12 operations stored, 6 duplicates", || {
        count(&s.db(), "operations") == 12
            && get(&format!("{}/api/v1/health", s.url)).json["counters"]["duplicates"] == 6
    });
    assert_eq!(count(&s.db(), "rejected"), 0);
}

/// The committed fixtures are what the cbor2 script writes (run with DOORWATCH_PYTHON,
/// a Python with tools/requirements.txt).
#[test]
fn the_fixtures_are_what_make_py_writes() {
    assert_make_py_reproduces("cbor", 11);
}
