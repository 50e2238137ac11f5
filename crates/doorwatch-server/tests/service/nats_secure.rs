//! NATS JetStream ingestion with a login and TLS, through a real nats-server (Debian's
//! 2.9, `-js`, the partition mapping) that requires TLS (a certificate for 127.0.0.1
//! from a test CA made with rcgen) and a user and password, or a token: the right login
//! over tls:// owns every partition and stores everything `replay --nats` publishes; a
//! wrong or missing login, a plain nats:// URL, an untrusted certificate and tls:// to
//! a server without TLS are clear errors within milliseconds, for `serve` and for
//! `replay`, and no secret appears in them.

use crate::mqtt_secure::make_pki;
use crate::nats::{NatsServer, PARTITIONS};
use crate::support::*;
use doorwatch_server::nats::NatsConfig;
use doorwatch_server::replay::{Prepared, ReplayConfig, ReplayReport, Target, replay};
use doorwatch_server::{Server, ServiceConfig};
use std::collections::BTreeSet;
use std::path::Path;
use std::time::{Duration, Instant};

const USER: &str = "doorwatch";
const PASSWORD: &str = "nats-right-horse-battery";
const WRONG: &str = "nats-wrong-staple";
const TOKEN: &str = "nats-token-7f3a9c51";
const WRONG_TOKEN: &str = "nats-token-00000000";
/// A refusal must come well before async-nats's 5 s connection timeout (no retry loop,
/// no hang): measured, they take milliseconds.
const PROMPT: Duration = Duration::from_secs(3);

/// A nats-server that requires TLS (the certificate `make_pki` wrote in `pki_dir`) and
/// the login `authorization { … }` (the text inside the braces).
fn secure_server(pki_dir: &Path, authorization: &str) -> NatsServer {
    NatsServer::start_with(&format!(
        "tls {{\n  cert_file: \"{}\"\n  key_file: \"{}\"\n  timeout: 2\n}}\n\
         authorization {{\n  {authorization}\n}}\n",
        pki_dir.join("server.pem").display(),
        pki_dir.join("server.key").display(),
    ))
}

fn tls_url(nats: &NatsServer) -> String {
    format!("tls://127.0.0.1:{}", nats.port)
}

/// Settings for `url` with the user [`USER`] and `password` (none: no login) and `ca`.
fn login(url: &str, password: Option<&str>, ca: Option<&Path>) -> NatsConfig {
    NatsConfig {
        url: url.to_string(),
        user: password.map(|_| USER.to_string()),
        password: password.map(str::to_string),
        ca_file: ca.map(Path::to_path_buf),
        partitions: PARTITIONS,
        ..NatsConfig::default()
    }
}

/// Settings for `url` with a login `token` and `ca`.
fn token_login(url: &str, token: Option<&str>, ca: &Path) -> NatsConfig {
    NatsConfig {
        token: token.map(str::to_string),
        ..login(url, None, Some(ca))
    }
}

fn health(s: &TestServer) -> serde_json::Value {
    get(&format!("{}/api/v1/health", s.url)).json
}

fn owned(s: &TestServer) -> usize {
    health(s)["nats"]["owned"]
        .as_array()
        .map(Vec::len)
        .unwrap_or(0)
}

/// `serve` with `nats`, once it owns every partition.
fn serve(name: &str, nats: NatsConfig) -> TestServer {
    let s = TestServer::start_with(name, |c| c.nats = Some(nats));
    wait_until(10.0, "all partitions owned", || {
        owned(&s) == PARTITIONS as usize
    });
    s
}

/// Stops `s` gracefully (every partition given back) and checks that it takes one
/// fetch, not one per partition: the workers are told to stop together.
fn stop_gracefully_in_one_fetch(mut s: TestServer) {
    let server = s.server.take().expect("the server runs");
    let t0 = Instant::now();
    server.shutdown().expect("stops");
    let took = t0.elapsed();
    assert!(
        took < Duration::from_secs(5),
        "a graceful stop with {PARTITIONS} partitions took {took:?}"
    );
}

/// `doors` doors × `per_door` operations, with their `(door, operation)` ids.
fn dataset(doors: usize, per_door: usize) -> (Vec<Prepared>, BTreeSet<(String, String)>) {
    let ops: Vec<doorwatch::Operation> = (0..per_door)
        .flat_map(|k| {
            (0..doors).map(move |d| {
                operation(
                    &format!("T{:02}-D{}", 20 + d / 4, d % 4 + 1),
                    &format!("s{k:03}"),
                    60,
                    0.8,
                )
            })
        })
        .collect();
    let ids = ops
        .iter()
        .map(|o| (o.door_id.clone(), o.operation_id.clone()))
        .collect();
    let prepared = ops
        .iter()
        .map(|o| Prepared::new(o).expect("prepare"))
        .collect();
    (prepared, ids)
}

/// The `(door, operation)` ids stored from NATS.
fn stored_from_nats(db: &Path) -> BTreeSet<(String, String)> {
    let c = rusqlite::Connection::open(db).expect("open db");
    c.prepare("SELECT door_id, operation_id FROM operations WHERE source = 'nats'")
        .expect("prepare")
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .expect("query")
        .map(|r| r.expect("row"))
        .collect()
}

/// `replay --nats` with `nats`: the report or the error's text (Display and Debug), and
/// how long it took.
fn publish(ops: &[Prepared], nats: NatsConfig) -> (Result<ReplayReport, String>, Duration) {
    let cfg = ReplayConfig {
        target: Target::Nats(nats),
        rate: 0.0,
        concurrency: 16,
        repeat: 1,
        timeout_s: 10.0,
        token: None,
        ca: None,
    };
    let t = Instant::now();
    let r = replay(ops, &cfg, None, &|_| {}).map_err(|e| format!("{e} | {e:?}"));
    (r, t.elapsed())
}

/// `serve` with `nats`, which must refuse to start: the error's text (Display and
/// Debug) and how long the refusal took.
fn start_error(nats: NatsConfig) -> (String, Duration) {
    let dir = TempDir::new("nats-refused");
    let cfg = ServiceConfig {
        db: dir.join("refused.sqlite"),
        listen: "127.0.0.1:0".into(),
        auth: false,
        nats: Some(nats),
        ..ServiceConfig::default()
    };
    let t = Instant::now();
    let r = Server::start(
        cfg,
        std::sync::Arc::new(doorwatch_server::fake::FakeDiagnoser::default()),
    );
    let took = t.elapsed();
    let e = r.err().expect("the start must fail");
    (format!("{e} | {e:?}"), took)
}

/// `replay` and `serve` with `nats` both fail within [`PROMPT`] with an error that
/// names the server and contains every one of `needles` and none of the secrets.
fn both_refuse(what: &str, ops: &[Prepared], nats: NatsConfig, needles: &[&str]) {
    let (r, took) = publish(ops, nats.clone());
    let replayed = r
        .err()
        .unwrap_or_else(|| panic!("{what}: replay must fail"));
    let (served, took_serve) = start_error(nats.clone());
    for (who, msg, t) in [("replay", replayed, took), ("serve", served, took_serve)] {
        eprintln!(
            "{what}, {who}: refused in {:.0} ms: {msg}",
            t.as_secs_f64() * 1e3
        );
        assert!(t < PROMPT, "{what}, {who}: took {t:?}: {msg}");
        assert!(msg.contains(&nats.url), "{what}, {who}: {msg}");
        for n in needles {
            assert!(msg.contains(n), "{what}, {who}: no `{n}` in: {msg}");
        }
        for secret in [PASSWORD, WRONG, TOKEN, WRONG_TOKEN] {
            assert!(!msg.contains(secret), "{what}, {who}: a secret in: {msg}");
        }
    }
}

#[test]
fn user_and_password_over_tls_own_every_partition_and_store_every_operation() {
    let pki_dir = TempDir::new("nats-pki-ok");
    let pki = make_pki(pki_dir.path());
    let nats = secure_server(
        pki_dir.path(),
        &format!("user: {USER}\n  password: \"{PASSWORD}\""),
    );
    let url = tls_url(&nats);
    let good = login(&url, Some(PASSWORD), Some(&pki.ca));
    let s = serve(
        "nats-tls-ok",
        NatsConfig {
            instance: Some("secure".into()),
            ..good.clone()
        },
    );
    let h = health(&s);
    assert_eq!(h["nats"]["connected"], true, "{h}");
    assert_eq!(h["nats"]["url"], url.as_str(), "{h}");
    assert_eq!(h["nats"]["instance"], "secure", "{h}");
    // `replay --nats tls://…` with the same login and CA: every one acknowledged by the
    // stream, then stored once by the service.
    let (ops, ids) = dataset(8, 3);
    let (r, _) = publish(&ops, good.clone());
    let r = r.expect("replay over TLS with the login");
    assert_eq!((r.accepted, r.duplicates, r.failed), (24, 0, 0), "{r:?}");
    wait_until(10.0, "24 operations stored", || {
        count(&s.db(), "operations") == 24
    });
    assert_eq!(stored_from_nats(&s.db()), ids);
    let h = health(&s);
    assert_eq!(h["counters"]["stored"], 24, "{h}");
    assert_eq!(h["counters"]["nats_acked"], 24, "{h}");
    assert!(!h.to_string().contains(PASSWORD), "{h}");
    stop_gracefully_in_one_fetch(s);
}

#[test]
fn a_wrong_or_missing_login_is_refused_at_once_and_says_so() {
    let pki_dir = TempDir::new("nats-pki-login");
    let pki = make_pki(pki_dir.path());
    // The `users = [...]` form this time.
    let nats = secure_server(
        pki_dir.path(),
        &format!("users = [ {{ user: {USER}, password: \"{PASSWORD}\" }} ]"),
    );
    let url = tls_url(&nats);
    let (ops, _) = dataset(2, 1);
    // The right login is let in (no stream yet: the messages themselves fail).
    let (r, _) = publish(&ops, login(&url, Some(PASSWORD), Some(&pki.ca)));
    let r = r.expect("the right login connects");
    assert_eq!((r.accepted, r.failed), (0, 2), "{r:?}");
    assert!(r.problems[0].contains("no stream"), "{r:?}");
    let refused = [
        "the server refused the login",
        "authorization violation",
        "check the NATS user and password or token",
    ];
    both_refuse(
        "a wrong password",
        &ops,
        login(&url, Some(WRONG), Some(&pki.ca)),
        &refused,
    );
    both_refuse("no login", &ops, login(&url, None, Some(&pki.ca)), &refused);
    both_refuse(
        "a token where a user is expected",
        &ops,
        token_login(&url, Some(TOKEN), &pki.ca),
        &refused,
    );
    assert!(
        nats.log().contains("authentication error"),
        "{}",
        nats.log()
    );
}

#[test]
fn plain_nats_an_untrusted_certificate_or_tls_to_a_plain_server_fail_clearly() {
    let pki_dir = TempDir::new("nats-pki-tls");
    let pki = make_pki(pki_dir.path());
    let other_dir = TempDir::new("nats-pki-other");
    let other = make_pki(other_dir.path());
    let nats = secure_server(
        pki_dir.path(),
        &format!("user: {USER}\n  password: \"{PASSWORD}\""),
    );
    let url = tls_url(&nats);
    let (ops, _) = dataset(2, 1);
    // The control: the right CA is trusted.
    let (r, _) = publish(&ops, login(&url, Some(PASSWORD), Some(&pki.ca)));
    assert!(r.is_ok(), "{r:?}");
    // nats:// to a server that requires TLS: async-nats follows the server's INFO into
    // TLS (with the system's roots, since a CA file needs tls://), which the test
    // certificate fails.
    both_refuse(
        "nats:// to a TLS-only server",
        &ops,
        login(&nats.url, Some(PASSWORD), None),
        &[
            "invalid peer certificate",
            "UnknownIssuer",
            "not trusted",
            "--nats-ca",
        ],
    );
    let (r, _) = publish(
        &ops,
        NatsConfig {
            ca_file: Some(pki.ca.clone()),
            ..login(&nats.url, Some(PASSWORD), None)
        },
    );
    let e = r.expect_err("a CA file with nats:// is refused");
    assert!(e.contains("needs a tls:// URL"), "{e}");
    // tls:// with the system's roots, or with another CA.
    both_refuse(
        "no CA file",
        &ops,
        login(&url, Some(PASSWORD), None),
        &[
            "invalid peer certificate",
            "UnknownIssuer",
            "not trusted",
            "--nats-ca",
        ],
    );
    both_refuse(
        "another CA",
        &ops,
        login(&url, Some(PASSWORD), Some(&other.ca)),
        &["invalid peer certificate", "not trusted", "--nats-ca"],
    );
    // tls:// to a server without TLS is refused, not silently plain.
    let plain = NatsServer::start();
    both_refuse(
        "tls:// to a plain server",
        &ops,
        login(&tls_url(&plain), None, Some(&pki.ca)),
        &["TLS", "does not offer it"],
    );
}

#[test]
fn a_token_login_over_tls_stores_and_a_wrong_token_is_refused() {
    let pki_dir = TempDir::new("nats-pki-token");
    let pki = make_pki(pki_dir.path());
    let nats = secure_server(pki_dir.path(), &format!("token: \"{TOKEN}\""));
    let url = tls_url(&nats);
    let good = token_login(&url, Some(TOKEN), &pki.ca);
    let s = serve("nats-token", good.clone());
    let (ops, ids) = dataset(4, 2);
    let (r, _) = publish(&ops, good);
    let r = r.expect("replay with the token");
    assert_eq!((r.accepted, r.failed), (8, 0), "{r:?}");
    wait_until(10.0, "8 operations stored", || {
        count(&s.db(), "operations") == 8
    });
    assert_eq!(health(&s)["counters"]["stored"], 8);
    assert!(!health(&s).to_string().contains(TOKEN));
    assert_eq!(stored_from_nats(&s.db()), ids);
    let refused = ["the server refused the login", "authorization violation"];
    both_refuse(
        "a wrong token",
        &ops,
        token_login(&url, Some(WRONG_TOKEN), &pki.ca),
        &refused,
    );
    both_refuse("no token", &ops, token_login(&url, None, &pki.ca), &refused);
    stop_gracefully_in_one_fetch(s);
}
