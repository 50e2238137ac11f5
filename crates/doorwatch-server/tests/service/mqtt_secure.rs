//! MQTT with a login and TLS, through a real Mosquitto with a `password_file` and TLS
//! listeners whose certificates the test makes (rcgen): the right login over mqtts://
//! stores, a wrong one is a clear start error, a client certificate is presented when
//! the broker requires one, and a malformed payload is a dead letter that a restart
//! with the same (persistent) client id does not see again.

use crate::support::*;
use doorwatch_server::mqtt_connect::MqttAuth;
use doorwatch_server::replay::{Prepared, ReplayConfig, Target, replay};
use doorwatch_server::{MqttConfig, Server, ServiceConfig};
use rcgen::{BasicConstraints, CertificateParams, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::Packet;
use rumqttc::v5::{Client, Event};
use std::path::{Path, PathBuf};
use std::time::Duration;

const USER: &str = "doorwatch";
const PASSWORD: &str = "right-horse-battery";

/// PEM files of a test CA, a broker certificate for 127.0.0.1 and a client certificate.
/// (`server.pem` and `server.key` are written beside them; the NATS tests use them too.)
pub struct Pki {
    pub ca: PathBuf,
    pub client_cert: PathBuf,
    pub client_key: PathBuf,
}

pub fn make_pki(dir: &Path) -> Pki {
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write PEM");
        p
    };
    let ca_key = KeyPair::generate().expect("CA key");
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).expect("CA params");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params
        .distinguished_name
        .push(rcgen::DnType::CommonName, "doorwatch test CA");
    let ca_cert = ca_params.self_signed(&ca_key).expect("CA cert");
    let issuer = Issuer::new(ca_params, ca_key);
    let leaf = |names: Vec<String>, usage: ExtendedKeyUsagePurpose| {
        let key = KeyPair::generate().expect("key");
        let mut p = CertificateParams::new(names).expect("params");
        p.extended_key_usages = vec![usage];
        let cert = p.signed_by(&key, &issuer).expect("sign");
        (cert.pem(), key.serialize_pem())
    };
    let (server_pem, server_key) = leaf(
        vec!["127.0.0.1".into(), "localhost".into()],
        ExtendedKeyUsagePurpose::ServerAuth,
    );
    let (client_pem, client_key) = leaf(
        vec!["doorwatch-client".into()],
        ExtendedKeyUsagePurpose::ClientAuth,
    );
    write("server.pem", server_pem);
    write("server.key", server_key);
    Pki {
        ca: write("ca.pem", ca_cert.pem()),
        client_cert: write("client.pem", client_pem),
        client_key: write("client.key", client_key),
    }
}

/// A broker with a password file (one user) and two TLS listeners: the first takes any
/// client, the second requires a client certificate signed by the CA. Returns the
/// broker (its URL: the first listener) and the second listener's port.
fn secure_broker(pki_dir: &Path) -> (Broker, u16) {
    let second = free_port();
    let pki = pki_dir.to_path_buf();
    let broker = Broker::start_custom("mqtts", |port, dir| {
        let passwd = dir.join("passwd");
        let st = std::process::Command::new("mosquitto_passwd")
            .arg("-b")
            .arg("-c")
            .arg(&passwd)
            .arg(USER)
            .arg(PASSWORD)
            .status()
            .expect("mosquitto_passwd (mosquitto package)");
        assert!(st.success(), "mosquitto_passwd failed");
        let tls = |p: u16, require: bool| {
            format!(
                "listener {p} 127.0.0.1\ncafile {ca}\ncertfile {cert}\nkeyfile {key}\nrequire_certificate {require}\n",
                ca = pki.join("ca.pem").display(),
                cert = pki.join("server.pem").display(),
                key = pki.join("server.key").display(),
            )
        };
        format!(
            "user root\nper_listener_settings false\nallow_anonymous false\npassword_file {}\npersistence false\n{}{}",
            passwd.display(),
            tls(port, false),
            tls(second, true)
        )
    });
    wait_until(10.0, "the second TLS listener", || {
        std::net::TcpStream::connect(("127.0.0.1", second)).is_ok()
    });
    (broker, second)
}

fn auth(pki: &Pki, password: &str) -> MqttAuth {
    MqttAuth {
        username: Some(USER.into()),
        password: Some(password.into()),
        ca_file: Some(pki.ca.clone()),
        ..MqttAuth::default()
    }
}

fn mqtt_config(url: &str, a: &MqttAuth, client_id: Option<&str>) -> MqttConfig {
    MqttConfig {
        url: url.to_string(),
        client_id: client_id.map(str::to_string),
        auth: a.clone(),
        ..MqttConfig::default()
    }
}

fn start_error(dir: &TempDir, mqtt: MqttConfig) -> String {
    let cfg = ServiceConfig {
        db: dir.join("refused.sqlite"),
        listen: "127.0.0.1:0".into(),
        mqtt: Some(mqtt),
        ..ServiceConfig::default()
    };
    Server::start(
        cfg,
        std::sync::Arc::new(doorwatch_server::fake::FakeDiagnoser::default()),
    )
    .err()
    .expect("the start must fail")
    .to_string()
}

fn health(s: &TestServer) -> serde_json::Value {
    get(&format!("{}/api/v1/health", s.url)).json
}

/// Publishes raw payloads at QoS 1 over the login and TLS of `a`; waits for the PUBACKs.
fn publish_tls(url: &str, a: &MqttAuth, msgs: &[(&str, Vec<u8>)]) {
    let mut opts = a
        .options(url, format!("raw-{}", free_port()))
        .expect("options");
    opts.set_max_packet_size(Some(1 << 26));
    let (client, mut conn) = Client::new(opts, 64);
    for (topic, payload) in msgs {
        client
            .publish(*topic, QoS::AtLeastOnce, false, payload.clone())
            .expect("publish");
    }
    let mut acks = 0;
    while acks < msgs.len() {
        match conn.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(Event::Incoming(Packet::PubAck(_)))) => acks += 1,
            Ok(Ok(_)) => {}
            other => panic!("publishing: {other:?}"),
        }
    }
    let _ = client.disconnect();
}

#[test]
fn the_right_login_over_mqtts_stores_and_a_wrong_one_is_a_clear_start_error() {
    let pki_dir = TempDir::new("pki");
    let pki = make_pki(pki_dir.path());
    let (broker, _) = secure_broker(pki_dir.path());
    let good = auth(&pki, PASSWORD);
    let s = TestServer::start_with("mqtts-ok", |c| {
        c.mqtt = Some(mqtt_config(&broker.url, &good, None))
    });
    assert_eq!(health(&s)["mqtt"]["connected"], true, "{}", broker.log());
    // `replay --mqtt mqtts://…` with the same login publishes.
    let ops: Vec<Prepared> = (0..6)
        .map(|k| Prepared::new(&operation("T02-D1", &format!("t{k}"), 60, 0.8)).expect("op"))
        .collect();
    let target = |a: &MqttAuth| ReplayConfig {
        target: Target::Mqtt {
            url: broker.url.clone(),
            topic: "doorwatch/{door}/operations".into(),
            auth: a.clone(),
        },
        rate: 0.0,
        concurrency: 4,
        repeat: 1,
        timeout_s: 10.0,
        token: None,
        ca: None,
    };
    let report = replay(&ops, &target(&good), None, &|_| {}).expect("replay over TLS");
    assert_eq!((report.accepted, report.failed), (6, 0), "{report:?}");
    wait_until(20.0, "6 operations stored", || {
        count(&s.db(), "operations") == 6
    });
    assert_eq!(health(&s)["counters"]["mqtt_acked"], 6);

    // A wrong password: refused at start, with a message that says so.
    let dir = TempDir::new("mqtts-refused");
    let msg = start_error(&dir, mqtt_config(&broker.url, &auth(&pki, "wrong"), None));
    assert!(
        msg.contains("refused the login") && msg.contains(&broker.url),
        "{msg}"
    );
    // No login at all (the broker allows no anonymous clients).
    let anonymous = MqttAuth {
        ca_file: Some(pki.ca.clone()),
        ..MqttAuth::default()
    };
    let msg = start_error(&dir, mqtt_config(&broker.url, &anonymous, None));
    assert!(msg.contains("refused the login"), "{msg}");
    // replay with the wrong password fails too, with the same reason.
    let e =
        replay(&ops, &target(&auth(&pki, "wrong")), None, &|_| {}).expect_err("replay must fail");
    assert!(e.to_string().contains("refused the login"), "{e}");
    // Without the test CA the broker's certificate is not trusted.
    let untrusted = MqttAuth {
        ca_file: None,
        ..good.clone()
    };
    let msg = start_error(&dir, mqtt_config(&broker.url, &untrusted, None));
    assert!(msg.contains("TLS") || msg.contains("--mqtt-ca"), "{msg}");
    // The password appears in no error and in no Debug output of the settings.
    let cfg = mqtt_config(&broker.url, &good, None);
    assert!(!format!("{cfg:?}").contains(PASSWORD));
    assert_eq!(count(&s.db(), "operations"), 6);
}

#[test]
fn a_client_certificate_is_presented_when_the_broker_requires_one() {
    let pki_dir = TempDir::new("pki-client");
    let pki = make_pki(pki_dir.path());
    let (_broker, second) = secure_broker(pki_dir.path());
    let url = format!("mqtts://127.0.0.1:{second}");
    let with_cert = MqttAuth {
        cert_file: Some(pki.client_cert.clone()),
        key_file: Some(pki.client_key.clone()),
        ..auth(&pki, PASSWORD)
    };
    let s = TestServer::start_with("mqtts-cert", |c| {
        c.mqtt = Some(mqtt_config(&url, &with_cert, None))
    });
    publish_tls(
        &url,
        &with_cert,
        &[(
            "doorwatch/T03-D1/operations",
            body(&operation("T03-D1", "c1", 60, 0.8)),
        )],
    );
    wait_until(20.0, "the operation stored", || {
        count(&s.db(), "operations") == 1
    });
    let dir = TempDir::new("mqtts-nocert");
    let msg = start_error(&dir, mqtt_config(&url, &auth(&pki, PASSWORD), None));
    assert!(msg.contains("cannot connect"), "{msg}");
    // A key that is not the certificate's is refused before connecting.
    let wrong_key = MqttAuth {
        key_file: Some(pki_dir.join("server.key")),
        ..with_cert.clone()
    };
    let msg = start_error(&dir, mqtt_config(&url, &wrong_key, None));
    assert!(msg.contains("client certificate"), "{msg}");
}

#[test]
fn a_malformed_payload_is_a_dead_letter_and_a_restart_does_not_see_it_again() {
    let pki_dir = TempDir::new("pki-dead");
    let pki = make_pki(pki_dir.path());
    let (broker, _) = secure_broker(pki_dir.path());
    let good = auth(&pki, PASSWORD);
    let id = format!("doorwatch-dead-{}", free_port());
    let mqtt = mqtt_config(&broker.url, &good, Some(&id));
    let m = mqtt.clone();
    let mut s = TestServer::start_with("mqtts-dead", move |c| c.mqtt = Some(m));
    let topic = "doorwatch/T04-D1/operations";
    publish_tls(
        &broker.url,
        &good,
        &[
            (topic, b"{\"door_id\": \"T04-D1\", oops".to_vec()),
            (topic, body(&operation("T04-D1", "a", 60, 0.8))),
        ],
    );
    wait_until(20.0, "both acknowledged", || {
        health(&s)["counters"]["mqtt_acked"] == 2
    });
    assert_eq!(health(&s)["counters"]["rejected_mqtt"], 1);
    let dead = get(&format!("{}/api/v1/rejected", s.url)).json;
    assert_eq!(dead.as_array().map(Vec::len), Some(1), "{dead}");
    assert_eq!(dead[0]["code"], "bad_json");
    assert_eq!(dead[0]["topic_door"], "T04-D1");
    // Stop; publish one operation while the service is down; restart with the same
    // client id: the session is persistent (the operation published meanwhile arrives),
    // and the acknowledged dead letter does not come back.
    s.stop();
    publish_tls(
        &broker.url,
        &good,
        &[(topic, body(&operation("T04-D1", "while-down", 60, 0.8)))],
    );
    let m = mqtt.clone();
    s.restart_with(
        std::sync::Arc::new(doorwatch_server::fake::FakeDiagnoser::default()).into(),
        move |c| c.mqtt = Some(m),
    );
    wait_until(20.0, "the operation published while down", || {
        count(&s.db(), "operations") == 2
    });
    // Anything redelivered would have come with (before) it; give it a moment more.
    std::thread::sleep(Duration::from_millis(500));
    let h = health(&s);
    assert_eq!(h["counters"]["rejected_mqtt"], 0, "{h}");
    assert_eq!(h["counters"]["mqtt_acked"], 1, "{h}");
    assert_eq!(count(&s.db(), "rejected"), 1);
}
