//! MQTT ingestion through a real Mosquitto broker: QoS 1 with acknowledgement after the
//! commit, malformed payloads acknowledged and stored nowhere, and a v5 shared
//! subscription splitting one stream between two services.

use crate::support::*;
use doorwatch_server::MqttConfig;
use doorwatch_server::replay::{Prepared, ReplayConfig, Target, replay};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::{Client, MqttOptions};
use std::collections::BTreeSet;
use std::time::Duration;

fn mqtt_server(name: &str, broker: &Broker, share: Option<&str>) -> TestServer {
    TestServer::start_with(name, |c| {
        c.mqtt = Some(MqttConfig {
            url: broker.url.clone(),
            share_group: share.map(str::to_string),
            ..MqttConfig::default()
        })
    })
}

/// The dead letter with `code` (messages are handled concurrently: in any order).
fn by_code<'a>(dead: &'a [serde_json::Value], code: &str) -> &'a serde_json::Value {
    dead.iter()
        .find(|r| r["code"] == code)
        .unwrap_or_else(|| panic!("no {code} dead letter: {dead:?}"))
}

fn health(s: &TestServer) -> serde_json::Value {
    get(&format!("{}/api/v1/health", s.url)).json
}

/// Publishes raw payloads at QoS 1 and waits for every PUBACK from the broker.
fn publish_raw(broker: &Broker, msgs: &[(String, Vec<u8>)]) {
    let port: u16 = broker
        .url
        .rsplit(':')
        .next()
        .and_then(|p| p.parse().ok())
        .expect("port");
    let mut opts = MqttOptions::new(format!("raw-{}", free_port()), "127.0.0.1", port);
    opts.set_max_packet_size(Some(1 << 26));
    let (client, mut conn) = Client::new(opts, 64);
    for (topic, payload) in msgs {
        client
            .publish(topic.clone(), QoS::AtLeastOnce, false, payload.clone())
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
fn operations_over_mqtt_are_stored_and_bad_payloads_are_acknowledged_not_stored() {
    let broker = Broker::start();
    let s = mqtt_server("mqtt-one", &broker, None);
    assert_eq!(health(&s)["mqtt"]["connected"], true);
    let mut msgs: Vec<(String, Vec<u8>)> = (0..5)
        .map(|k| {
            let op = operation(
                "T05-D2",
                &format!("m{k}"),
                80,
                if k == 4 { 2.5 } else { 0.8 },
            );
            ("doorwatch/T05-D2/operations".to_string(), body(&op))
        })
        .collect();
    msgs.push(("doorwatch/T05-D2/operations".into(), msgs[0].1.clone())); // duplicate
    msgs.push(("doorwatch/T05-D2/operations".into(), b"{not json".to_vec()));
    msgs.push((
        "doorwatch/T05-D2/operations".into(),
        body(&operation("T05-D2", "short", 10, 0.8)),
    ));
    msgs.push((
        "elsewhere/T05-D2/operations".into(),
        body(&operation("T05-D2", "ignored", 80, 0.8)),
    ));
    publish_raw(&broker, &msgs);
    wait_until(20.0, "8 MQTT acknowledgements", || {
        health(&s)["counters"]["mqtt_acked"] == 8
    });
    let h = health(&s);
    assert_eq!(h["counters"]["rejected_mqtt"], 2, "{h}");
    assert_eq!(h["counters"]["duplicates"], 1, "{h}");
    assert_eq!(count(&s.db(), "operations"), 5);
    let ops = get(&format!("{}/api/v1/doors/T05-D2/operations", s.url));
    let rows = ops.json.as_array().expect("rows");
    assert!(rows.iter().all(|r| r["source"] == "mqtt"));
    assert_eq!(rows.iter().filter(|r| r["verdict"] == "fault").count(), 1);
    // The two refused messages are dead letters, newest first.
    let dead = get(&format!("{}/api/v1/rejected", s.url));
    assert_eq!(dead.status, 200, "{}", dead.text);
    let dead = dead.json.as_array().expect("rows").clone();
    assert_eq!(dead.len(), 2, "{dead:?}");
    let (bad, invalid) = (by_code(&dead, "bad_json"), by_code(&dead, "invalid"));
    assert_eq!(bad["payload_head"], "{not json");
    assert_eq!(bad["payload_bytes"], 9);
    assert_eq!(bad["door_id"], serde_json::Value::Null);
    assert_eq!(
        invalid["door_id"], "T05-D2",
        "read from the invalid payload"
    );
    assert_eq!(invalid["topic"], "doorwatch/T05-D2/operations");
    assert_eq!(count(&s.db(), "rejected"), 2);
}

#[test]
fn a_payload_for_another_door_than_its_topic_is_a_counted_dead_letter() {
    let broker = Broker::start();
    let s = mqtt_server("mqtt-forged", &broker, None);
    let forged = operation("T01-D1", "f1", 80, 0.8);
    let mut newline = operation("T01-D1", "f2", 80, 0.8);
    newline.door_id = "T01\nINFO forged".into();
    let honest = operation("T09-D9", "h1", 80, 0.8);
    publish_raw(
        &broker,
        &[
            // T01-D1's operation sent on T09-D9's topic: refused.
            ("doorwatch/T09-D9/operations".into(), body(&forged)),
            ("doorwatch/T09-D9/operations".into(), body(&newline)),
            ("doorwatch/T09-D9/operations".into(), body(&honest)),
        ],
    );
    wait_until(20.0, "3 MQTT acknowledgements", || {
        health(&s)["counters"]["mqtt_acked"] == 3
    });
    let h = health(&s);
    assert_eq!(h["counters"]["rejected_mqtt"], 2, "{h}");
    assert_eq!(h["counters"]["stored"], 1, "{h}");
    let ids: Vec<(String, String)> = {
        let c = rusqlite::Connection::open(s.db()).expect("db");
        let mut st = c
            .prepare("SELECT door_id, operation_id FROM operations")
            .expect("sql");
        st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .expect("query")
            .map(|r| r.expect("row"))
            .collect()
    };
    assert_eq!(ids, [("T09-D9".to_string(), "h1".to_string())]);
    assert_eq!(
        get(&format!("{}/api/v1/doors/T01-D1", s.url)).status,
        404,
        "the forged door got nothing"
    );
    let dead = get(&format!("{}/api/v1/rejected?limit=10", s.url)).json;
    let dead = dead.as_array().expect("rows");
    assert_eq!(dead.len(), 2, "{dead:?}");
    assert!(dead[0]["rejected_id"].as_i64() > dead[1]["rejected_id"].as_i64());
    let mismatch = by_code(dead, "door_mismatch");
    assert_eq!(mismatch["code"], "door_mismatch");
    assert_eq!(mismatch["topic_door"], "T09-D9");
    assert_eq!(mismatch["door_id"], "T01-D1");
    assert_eq!(mismatch["origin"], "mqtt");
    assert_eq!(
        mismatch["payload_bytes"].as_u64(),
        Some(body(&forged).len() as u64)
    );
    assert_eq!(mismatch["payload_head"].as_str().map(str::len), Some(1024));
    // The id with a newline is refused by the id rules, and stored escaped.
    assert_eq!(by_code(dead, "invalid")["door_id"], "T01\\nINFO forged");
    // Paging: after the newest, only the older one.
    let newest = dead[0]["rejected_id"].as_i64().expect("id");
    let page = get(&format!("{}/api/v1/rejected?after={newest}", s.url)).json;
    assert_eq!(page.as_array().map(Vec::len), Some(1));
    assert_eq!(page[0], dead[1]);
    for bad in ["?limit=0", "?limit=1001", "?after=x", "?before=1"] {
        let a = get(&format!("{}/api/v1/rejected{bad}", s.url));
        assert_eq!(a.status, 400, "{bad}: {}", a.text);
    }
}

#[test]
fn a_topic_filter_needs_exactly_one_door_level() {
    for (topic, ok) in [
        ("doorwatch/+/operations", true),
        ("fleet/+/doorwatch/#", true),
        ("doorwatch/operations", false),
        ("doorwatch/+/+/operations", false),
        ("doorwatch/#", false),
    ] {
        let c = MqttConfig {
            topic: topic.into(),
            ..MqttConfig::default()
        };
        assert_eq!(c.check().is_ok(), ok, "{topic}: {:?}", c.check().err());
    }
    let c = MqttConfig {
        topic: "fleet/+/doorwatch/#".into(),
        ..MqttConfig::default()
    };
    assert_eq!(c.door_of("fleet/T01-D2/doorwatch/x/y"), Some("T01-D2"));
    // The password is neither serialised nor shown.
    let c = MqttConfig {
        auth: doorwatch_server::mqtt_connect::MqttAuth {
            username: Some("u".into()),
            password: Some("pw-not-shown".into()),
            ..Default::default()
        },
        ..MqttConfig::default()
    };
    let text = format!("{c:?} {}", serde_json::to_string(&c).expect("json"));
    assert!(
        !text.contains("pw-not-shown") && text.contains("<redacted>"),
        "{text}"
    );
}

#[test]
fn a_shared_subscription_splits_the_stream_between_two_services() {
    let broker = Broker::start();
    let a = mqtt_server("mqtt-a", &broker, Some("fleet"));
    let b = mqtt_server("mqtt-b", &broker, Some("fleet"));
    let ops: Vec<Prepared> = (0..20)
        .map(|k| {
            Prepared::new(&operation(
                &format!("T0{}-D{}", k % 4, k % 3),
                &format!("s{k}"),
                60,
                0.8,
            ))
            .expect("prepare")
        })
        .collect();
    let cfg = ReplayConfig {
        target: Target::Mqtt {
            url: broker.url.clone(),
            topic: "doorwatch/{door}/operations".into(),
            auth: Default::default(),
        },
        rate: 0.0,
        concurrency: 4,
        repeat: 1,
        timeout_s: 10.0,
        token: None,
        ca: None,
    };
    let report = replay(&ops, &cfg, None, &|_| {}).expect("replay");
    assert_eq!((report.accepted, report.failed), (20, 0), "{report:?}");
    wait_until(20.0, "all 20 stored", || {
        count(&a.db(), "operations") + count(&b.db(), "operations") == 20
    });
    let ids = |s: &TestServer| -> BTreeSet<String> {
        let c = rusqlite::Connection::open(s.db()).expect("db");
        let mut st = c
            .prepare("SELECT door_id || '/' || operation_id FROM operations")
            .expect("sql");
        st.query_map([], |r| r.get(0))
            .expect("query")
            .map(|r| r.expect("row"))
            .collect()
    };
    let (ia, ib) = (ids(&a), ids(&b));
    assert!(
        !ia.is_empty() && !ib.is_empty(),
        "both instances get a share: {} / {}",
        ia.len(),
        ib.len()
    );
    assert!(ia.is_disjoint(&ib), "no message delivered twice");
    assert_eq!(ia.len() + ib.len(), 20);
}

#[test]
fn an_unreachable_broker_is_a_clear_start_error() {
    let dir = TempDir::new("mqtt-down");
    let port = free_port();
    let cfg = doorwatch_server::ServiceConfig {
        db: dir.join("d.sqlite"),
        listen: "127.0.0.1:0".into(),
        mqtt: Some(MqttConfig {
            url: format!("mqtt://127.0.0.1:{port}"),
            ..MqttConfig::default()
        }),
        ..Default::default()
    };
    let e = doorwatch_server::Server::start(
        cfg,
        std::sync::Arc::new(doorwatch_server::fake::FakeDiagnoser::default()),
    )
    .err()
    .expect("must fail");
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("127.0.0.1:{port}")) && msg.contains("cannot connect"),
        "{msg}"
    );
}

/// Diagnoses like the fake, slowly, and records how many diagnoses ran at once.
#[derive(Default)]
struct Counting {
    now: std::sync::atomic::AtomicUsize,
    most: std::sync::atomic::AtomicUsize,
}

impl doorwatch::diagnose::Diagnoser for Counting {
    fn diagnose(&self, op: &doorwatch::Operation) -> doorwatch::diagnose::Diagnosis {
        use std::sync::atomic::Ordering::SeqCst;
        let n = self.now.fetch_add(1, SeqCst) + 1;
        self.most.fetch_max(n, SeqCst);
        std::thread::sleep(Duration::from_millis(40));
        self.now.fetch_sub(1, SeqCst);
        doorwatch_server::fake::FakeDiagnoser::default().diagnose(op)
    }
}

/// The most diagnoses at once while 12 messages are handled with `max_inflight`.
fn most_at_once(broker: &Broker, max_inflight: u16) -> usize {
    let counting = std::sync::Arc::new(Counting::default());
    let s = TestServer::start_engine(
        &format!("mqtt-inflight-{max_inflight}"),
        |c| {
            c.mqtt = Some(MqttConfig {
                url: broker.url.clone(),
                max_inflight,
                ..MqttConfig::default()
            })
        },
        counting.clone().into(),
    );
    let msgs: Vec<(String, Vec<u8>)> = (0..12)
        .map(|k| {
            let door = format!("T07-D{k}");
            (
                format!("doorwatch/{door}/operations"),
                body(&operation(&door, "1", 60, 0.8)),
            )
        })
        .collect();
    publish_raw(broker, &msgs);
    wait_until(30.0, "12 stored", || count(&s.db(), "operations") == 12);
    counting.most.load(std::sync::atomic::Ordering::SeqCst)
}

#[test]
fn messages_in_flight_are_bounded_by_max_inflight() {
    let broker = Broker::start();
    let bounded = most_at_once(&broker, 2);
    assert!(
        (1..=2).contains(&bounded),
        "{bounded} diagnoses at once with max_inflight 2"
    );
    // The measure can see more: with a wider window, more run at once.
    let wide = most_at_once(&broker, 8);
    assert!(wide > 2, "{wide} diagnoses at once with max_inflight 8");
    let c = MqttConfig {
        max_inflight: 0,
        ..MqttConfig::default()
    };
    assert!(c.check().is_err(), "max_inflight 0 is refused");
}
