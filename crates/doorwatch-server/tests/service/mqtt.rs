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
        },
        rate: 0.0,
        concurrency: 4,
        repeat: 1,
        timeout_s: 10.0,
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
