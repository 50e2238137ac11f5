//! CLI tests of the transport: `serve --tls-cert/--tls-key` with `replay --ca`, and the
//! plain-HTTP rule of `serve`.

use crate::cli::serve::{Serve, dataset};
use crate::util::{TempDir, doorwatch};

/// Writes a CA (`ca.pem`) and a certificate for 127.0.0.1 signed by it (`cert.pem`,
/// `key.pem`) into `dir`.
fn pki(dir: &TempDir) {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).expect("ca params");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    let ca =
        CertifiedIssuer::self_signed(ca_params, KeyPair::generate().expect("ca key")).expect("ca");
    let key = KeyPair::generate().expect("key");
    let cert = CertificateParams::new(vec!["127.0.0.1".to_string()])
        .expect("params")
        .signed_by(&key, &ca)
        .expect("sign");
    std::fs::write(dir.join("ca.pem"), ca.pem()).expect("write");
    std::fs::write(dir.join("cert.pem"), cert.pem()).expect("write");
    std::fs::write(dir.join("key.pem"), key.serialize_pem()).expect("write");
}

#[test]
fn replay_with_ca_reaches_serve_over_https() {
    let dir = TempDir::new("cli-tls");
    pki(&dir);
    let ds = dir.join("ops.jsonl");
    dataset(&ds, 12, 100);
    let (cert, key, ca) = (
        dir.join("cert.pem"),
        dir.join("key.pem"),
        dir.join("ca.pem"),
    );
    let serve = Serve::start(
        &dir.join("h.sqlite"),
        &dir.join("serve.log"),
        &[
            "--tls-cert",
            cert.to_str().expect("utf8"),
            "--tls-key",
            key.to_str().expect("utf8"),
        ],
    );
    assert!(
        serve.url.starts_with("https://127.0.0.1:"),
        "{}; {}",
        serve.url,
        serve.stderr()
    );
    doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve.url,
        "--ca",
        ca.to_str().expect("utf8"),
    ])
    .success()
    .stdout_has("acknowledged 12 (12 new, 0 already stored), refused 0, failed 0");
    // Without --ca an https:// target is refused before anything is sent.
    doorwatch(["replay", ds.to_str().expect("utf8"), "--to", &serve.url])
        .failure()
        .stderr_has("--ca FILE");
    // Another CA does not verify the service: nothing acknowledged.
    let other = TempDir::new("cli-tls-other");
    pki(&other);
    let other_ca = other.join("ca.pem");
    doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve.url,
        "--ca",
        other_ca.to_str().expect("utf8"),
        "--timeout",
        "5",
    ])
    .failure()
    .stderr_has("12 of 12 operations were not acknowledged");
}

#[test]
fn serve_refuses_plain_http_off_loopback_and_teaches_the_fix() {
    let dir = TempDir::new("cli-plain");
    let db = dir.join("d.sqlite");
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--listen",
        "0.0.0.0:0",
        "--db",
        db.to_str().expect("utf8"),
    ])
    .failure()
    .stderr_has("--insecure-http")
    .stderr_has("--tls-cert");
    let help = doorwatch(["serve", "--help"]).success();
    for flag in [
        "--tls-cert",
        "--tls-key",
        "--insecure-http",
        "--header-timeout",
        "--body-timeout",
        "--request-timeout",
        "--idle-timeout",
        "--max-connections",
        "--max-in-flight",
        "--writer-queue",
        "Retry-After",
    ] {
        assert!(help.stdout().contains(flag), "serve --help lacks {flag}");
    }
    doorwatch(["serve", "--fake-diagnoser", "--body-timeout", "soon"])
        .failure()
        .stderr_has("expected a duration");
}
