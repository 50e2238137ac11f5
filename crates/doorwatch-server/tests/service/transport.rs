//! The transport: HTTPS (certificates made here with rcgen), the plain-HTTP rule, the
//! header, idle and body timeouts, the connection cap, the concurrency limit under a
//! storm of large bodies (RSS bound, `/health` answering throughout) and the bounded
//! writer queue.

use crate::support::{TempDir, TestServer, body, get, operation, post};
use doorwatch_server::{Server, ServerError, ServiceConfig, TlsFiles};
use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// A CA and a certificate for `localhost` / 127.0.0.1 signed by it, as PEM files.
pub struct Pki {
    pub ca: PathBuf,
    pub cert: PathBuf,
    pub key: PathBuf,
}

pub fn pki(dir: &TempDir, name: &str) -> Pki {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
    let mut ca_params = CertificateParams::new(Vec::<String>::new()).expect("ca params");
    ca_params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca_params.distinguished_name.push(
        rcgen::DnType::CommonName,
        format!("doorwatch test CA {name}"),
    );
    let ca =
        CertifiedIssuer::self_signed(ca_params, KeyPair::generate().expect("ca key")).expect("ca");
    let key = KeyPair::generate().expect("key");
    let cert = CertificateParams::new(vec!["localhost".to_string(), "127.0.0.1".to_string()])
        .expect("params")
        .signed_by(&key, &ca)
        .expect("sign");
    let p = Pki {
        ca: dir.join(&format!("{name}-ca.pem")),
        cert: dir.join(&format!("{name}-cert.pem")),
        key: dir.join(&format!("{name}-key.pem")),
    };
    std::fs::write(&p.ca, ca.pem()).expect("write ca");
    std::fs::write(&p.cert, cert.pem()).expect("write cert");
    std::fs::write(&p.key, key.serialize_pem()).expect("write key");
    p
}

/// An HTTPS client trusting exactly the certificates of `ca`.
fn https_agent(ca: &std::path::Path) -> ureq::Agent {
    let pem = std::fs::read(ca).expect("read ca");
    let roots: Vec<ureq::tls::Certificate<'static>> = ureq::tls::parse_pem(&pem)
        .filter_map(|i| match i.expect("pem") {
            ureq::tls::PemItem::Certificate(c) => Some(c),
            _ => None,
        })
        .collect();
    let tls = ureq::tls::TlsConfig::builder()
        .provider(ureq::tls::TlsProvider::Rustls)
        .root_certs(ureq::tls::RootCerts::new_with_certs(&roots))
        .unversioned_rustls_crypto_provider(doorwatch_server::transport::tls::ring_provider())
        .build();
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(20)))
        .tls_config(tls)
        .build()
        .into()
}

#[test]
fn https_end_to_end_and_plain_http_on_the_tls_port_fails() {
    let dir = TempDir::new("tls-pki");
    let p = pki(&dir, "svc");
    let files = TlsFiles {
        cert: p.cert.clone(),
        key: p.key.clone(),
    };
    let ts = TestServer::start_with("tls", |c| c.transport.tls = Some(files));
    assert!(ts.url.starts_with("https://127.0.0.1:"), "{}", ts.url);
    let agent = https_agent(&p.ca);
    let op = operation("T01-D1", "tls-1", 400, 0.8);
    let mut r = agent
        .post(&format!("{}/api/v1/operations", ts.url))
        .header("content-type", "application/json")
        .send(&body(&op)[..])
        .expect("POST over https");
    assert_eq!(r.status().as_u16(), 201);
    let _ = r.body_mut().read_to_string();
    let mut g = agent
        .get(&format!("{}/api/v1/operations/T01-D1/tls-1", ts.url))
        .call()
        .expect("GET over https");
    assert_eq!(g.status().as_u16(), 200);
    let got: serde_json::Value =
        serde_json::from_str(&g.body_mut().read_to_string().expect("body")).expect("json");
    assert_eq!(got["operation_id"], "tls-1");
    assert_eq!(got["door_id"], "T01-D1");
    // Under TLS every answer says HSTS.
    assert!(
        g.headers()
            .get("strict-transport-security")
            .is_some_and(|v| v.to_str().unwrap_or("").starts_with("max-age=")),
        "{:?}",
        g.headers()
    );

    // A client that trusts another CA refuses the service's certificate.
    let other = pki(&dir, "other");
    let wrong = https_agent(&other.ca)
        .get(&format!("{}/api/v1/health", ts.url))
        .call();
    assert!(wrong.is_err(), "a foreign CA must not verify: {wrong:?}");

    // Plain HTTP to the TLS port gets no HTTP answer.
    let addr = ts.url.trim_start_matches("https://");
    let mut s = TcpStream::connect(addr).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    s.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n\r\n")
        .expect("write");
    let mut buf = Vec::new();
    let _ = s.read_to_end(&mut buf);
    assert!(
        !buf.starts_with(b"HTTP/"),
        "plain HTTP on the TLS port was answered: {:?}",
        String::from_utf8_lossy(&buf)
    );
    // Both failed handshakes are counted (the server counts after the client saw them
    // end: poll).
    let mut failed = 0;
    crate::support::wait_until(5.0, "two failed handshakes counted", || {
        let text = agent
            .get(&format!("{}/api/v1/health", ts.url))
            .call()
            .expect("health")
            .body_mut()
            .read_to_string()
            .expect("read");
        let h: serde_json::Value = serde_json::from_str(&text).expect("json");
        failed = h["transport"]["tls_failed"].as_u64().expect("tls_failed");
        failed >= 2
    });
    assert_eq!(failed, 2);
}

#[test]
fn bad_certificate_files_are_refused_at_start() {
    let dir = TempDir::new("tls-bad");
    let p = pki(&dir, "svc");
    let junk = dir.join("junk.pem");
    std::fs::write(&junk, "not a certificate\n").expect("write");
    for (cert, key, field) in [
        (junk.clone(), p.key.clone(), "transport.tls.cert"),
        (p.cert.clone(), junk.clone(), "transport.tls.key"),
        (p.key.clone(), p.key.clone(), "transport.tls.cert"),
        (dir.join("missing.pem"), p.key.clone(), "transport.tls.cert"),
    ] {
        let cfg = ServiceConfig {
            db: dir.join("db.sqlite"),
            listen: "127.0.0.1:0".into(),
            transport: doorwatch_server::TransportConfig {
                tls: Some(TlsFiles { cert, key }),
                ..Default::default()
            },
            ..ServiceConfig::default()
        };
        let fake: Arc<doorwatch_server::fake::FakeDiagnoser> = Arc::default();
        match Server::start(cfg, fake) {
            Err(ServerError::Config { field: f, .. }) => assert_eq!(f, field),
            Err(e) => panic!("expected a config error on {field}, got {e}"),
            Ok(_) => panic!("started with a bad {field}"),
        }
    }
}

#[test]
fn plain_http_on_a_non_loopback_address_is_refused_unless_allowed() {
    let base = ServiceConfig {
        listen: "0.0.0.0:8080".into(),
        ..ServiceConfig::default()
    };
    match base.check() {
        Err(ServerError::Config { field, message }) => {
            assert_eq!(field, "listen");
            for hint in ["--tls-cert", "--insecure-http", "127.0.0.1"] {
                assert!(message.contains(hint), "{message}");
            }
        }
        other => panic!("expected a refusal, got {other:?}"),
    }
    let mut allowed = base.clone();
    allowed.transport.insecure_http = true;
    allowed.check().expect("--insecure-http allows it");
    let mut tls = base.clone();
    tls.transport.tls = Some(TlsFiles {
        cert: "cert.pem".into(),
        key: "key.pem".into(),
    });
    tls.check().expect("TLS allows it");
    for loopback in ["127.0.0.1:8080", "[::1]:8080"] {
        let c = ServiceConfig {
            listen: loopback.into(),
            ..ServiceConfig::default()
        };
        c.check().expect("loopback plain HTTP is allowed");
    }
    let mut slow = ServiceConfig::default();
    slow.transport.body_timeout_ms = slow.transport.request_timeout_ms + 1;
    assert!(matches!(
        slow.check(),
        Err(ServerError::Config {
            field: "transport.body_timeout_ms",
            ..
        })
    ));
}

/// The status and head of an HTTP answer read from `s` (None: closed or timed out
/// before a whole head arrived).
fn read_head(s: &mut TcpStream) -> Option<(u16, String)> {
    let mut buf = Vec::new();
    let mut byte = [0u8; 1024];
    loop {
        match s.read(&mut byte) {
            Ok(0) | Err(_) => return None,
            Ok(n) => buf.extend_from_slice(&byte[..n]),
        }
        if let Some(end) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..end]).to_string();
            let status = head.split(' ').nth(1)?.parse().ok()?;
            return Some((status, head.to_ascii_lowercase()));
        }
    }
}

/// Reads until the peer closes (Ok(0) or a reset), or `limit` passes; the time taken.
fn time_to_close(s: &mut TcpStream, limit: Duration) -> Option<Duration> {
    let t0 = Instant::now();
    s.set_read_timeout(Some(limit)).expect("timeout");
    let mut buf = [0u8; 256];
    loop {
        match s.read(&mut buf) {
            Ok(0) => return Some(t0.elapsed()),
            Ok(_) => continue,
            Err(e)
                if e.kind() == std::io::ErrorKind::WouldBlock
                    || e.kind() == std::io::ErrorKind::TimedOut =>
            {
                return None;
            }
            Err(_) => return Some(t0.elapsed()),
        }
    }
}

fn addr(ts: &TestServer) -> String {
    ts.url.trim_start_matches("http://").to_string()
}

#[test]
fn a_half_sent_request_is_closed_within_the_header_timeout() {
    let ts = TestServer::start_with("half-sent", |c| c.transport.header_timeout_ms = 500);
    let mut s = TcpStream::connect(addr(&ts)).expect("connect");
    s.write_all(b"POST /api/v1/operations HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Ty")
        .expect("write");
    let took = time_to_close(&mut s, Duration::from_secs(2))
        .expect("the half-sent request must be closed within 2 s");
    assert!(
        took >= Duration::from_millis(400),
        "closed after {took:?}, before the 500 ms header timeout"
    );
    // A kept-alive connection waiting for its next request is closed the same way.
    let mut k = TcpStream::connect(addr(&ts)).expect("connect");
    k.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
        .expect("write");
    k.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    assert_eq!(read_head(&mut k).map(|h| h.0), Some(200));
    assert!(
        time_to_close(&mut k, Duration::from_secs(2)).is_some(),
        "an idle kept-alive connection must be closed within 2 s"
    );
}

#[test]
fn a_silent_connection_is_closed_after_the_idle_timeout() {
    let ts = TestServer::start_with("idle", |c| {
        c.transport.header_timeout_ms = 10_000;
        c.transport.idle_timeout_ms = 300;
    });
    let mut s = TcpStream::connect(addr(&ts)).expect("connect");
    let took = time_to_close(&mut s, Duration::from_secs(3))
        .expect("a silent connection must be closed by the idle timeout");
    assert!(took >= Duration::from_millis(250), "closed after {took:?}");
    let h = get(&format!("{}/api/v1/health", ts.url));
    assert!(
        h.json["transport"]["idle_closed"]
            .as_u64()
            .expect("idle_closed")
            >= 1
    );
}

#[test]
fn a_slow_body_gets_408_within_the_body_timeout() {
    let ts = TestServer::start_with("slow-body", |c| c.transport.body_timeout_ms = 700);
    let mut s = TcpStream::connect(addr(&ts)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let t0 = Instant::now();
    s.write_all(
        b"POST /api/v1/operations HTTP/1.1\r\nHost: 127.0.0.1\r\n\
          Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n{\"door_id\"",
    )
    .expect("write");
    let (status, head) = read_head(&mut s).expect("an answer");
    let took = t0.elapsed();
    assert_eq!(status, 408, "{head}");
    assert!(
        took >= Duration::from_millis(600) && took < Duration::from_secs(2),
        "408 after {took:?}"
    );
    let h = get(&format!("{}/api/v1/health", ts.url));
    assert_eq!(h.json["transport"]["body_timeouts"], 1, "{}", h.text);
}

#[test]
fn connections_over_the_cap_are_closed_at_once_and_counted() {
    let ts = TestServer::start_with("conn-cap", |c| {
        c.transport.max_connections = 2;
        c.transport.header_timeout_ms = 10_000;
    });
    let held: Vec<TcpStream> = (0..2)
        .map(|_| TcpStream::connect(addr(&ts)).expect("connect"))
        .collect();
    std::thread::sleep(Duration::from_millis(200));
    let mut third = TcpStream::connect(addr(&ts)).expect("the kernel accepts");
    let took = time_to_close(&mut third, Duration::from_secs(2))
        .expect("a connection over the cap must be closed at once");
    assert!(took < Duration::from_secs(1), "{took:?}");
    drop(held);
    let mut refused = 0;
    crate::support::wait_until(5.0, "the held connections to close", || {
        let mut s = match TcpStream::connect(addr(&ts)) {
            Ok(s) => s,
            Err(_) => return false,
        };
        let _ = s.set_read_timeout(Some(Duration::from_secs(2)));
        if s.write_all(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
            .is_err()
        {
            return false;
        }
        let mut text = String::new();
        let _ = s.read_to_string(&mut text);
        let Some(json) = text.split("\r\n\r\n").nth(1) else {
            return false;
        };
        let v: serde_json::Value = serde_json::from_str(json).unwrap_or_default();
        refused = v["transport"]["connections_refused"].as_u64().unwrap_or(0);
        v["status"] == "ok"
    });
    assert!(refused >= 1, "connections_refused = {refused}");
}

fn rss_bytes() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let line = status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .expect("VmRSS");
    let kb: u64 = line
        .split_whitespace()
        .nth(1)
        .and_then(|v| v.parse().ok())
        .expect("VmRSS kB");
    kb * 1024
}

#[derive(Debug, Default)]
struct Storm {
    busy: AtomicUsize,
    busy_without_retry_after: AtomicUsize,
    in_flight: AtomicUsize,
    timed_out_408: AtomicUsize,
    other: AtomicUsize,
}

#[test]
fn a_storm_of_large_bodies_gets_503s_keeps_rss_bounded_and_health_answers() {
    const CLIENTS: usize = 200;
    const MAX_BODY: usize = 16 << 20;
    let max_in_flight = 16;
    let ts = TestServer::start_with("storm", |c| {
        c.max_body_bytes = MAX_BODY;
        c.transport.max_in_flight = max_in_flight;
        c.transport.body_timeout_ms = 4_000;
        c.transport.request_timeout_ms = 10_000;
    });
    let warm = post(
        &format!("{}/api/v1/operations", ts.url),
        &body(&operation("T01-D1", "warm", 400, 0.8)),
    );
    assert_eq!(warm.status, 201);
    let base = rss_bytes();
    let peak = Arc::new(AtomicU64::new(base));
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let health = {
        let (url, peak, stop) = (ts.url.clone(), peak.clone(), stop.clone());
        std::thread::spawn(move || {
            let mut answers = Vec::new();
            while !stop.load(Ordering::Relaxed) {
                let t0 = Instant::now();
                let h = get(&format!("{url}/api/v1/health"));
                answers.push((h.status, t0.elapsed()));
                peak.fetch_max(rss_bytes(), Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(100));
            }
            answers
        })
    };
    let storm = Arc::new(Storm::default());
    let chunk: Arc<Vec<u8>> = Arc::new(vec![b' '; 1 << 20]);
    let t0 = Instant::now();
    let clients: Vec<_> = (0..CLIENTS)
        .map(|_| {
            let (a, storm, chunk, peak) = (addr(&ts), storm.clone(), chunk.clone(), peak.clone());
            std::thread::spawn(move || {
                let mut s = TcpStream::connect(&a).expect("connect");
                s.write_all(
                    format!(
                        "POST /api/v1/operations HTTP/1.1\r\nHost: 127.0.0.1\r\n\
                         Content-Type: application/json\r\nContent-Length: {MAX_BODY}\r\n\r\n"
                    )
                    .as_bytes(),
                )
                .expect("write head");
                s.set_read_timeout(Some(Duration::from_millis(1500)))
                    .expect("timeout");
                if let Some((status, head)) = read_head(&mut s) {
                    if status == 503 {
                        storm.busy.fetch_add(1, Ordering::Relaxed);
                        if !head.contains("retry-after: 1") {
                            storm
                                .busy_without_retry_after
                                .fetch_add(1, Ordering::Relaxed);
                        }
                    } else {
                        storm.other.fetch_add(1, Ordering::Relaxed);
                    }
                    return;
                }
                // No answer: this request holds one of the in-flight permits. Send all
                // of the body but its last byte, then wait for the 408.
                storm.in_flight.fetch_add(1, Ordering::Relaxed);
                let mut left = MAX_BODY - 1;
                while left > 0 {
                    let n = left.min(chunk.len());
                    if s.write_all(&chunk[..n]).is_err() {
                        break;
                    }
                    left -= n;
                }
                peak.fetch_max(rss_bytes(), Ordering::Relaxed);
                s.set_read_timeout(Some(Duration::from_secs(10)))
                    .expect("timeout");
                match read_head(&mut s) {
                    Some((408, _)) => storm.timed_out_408.fetch_add(1, Ordering::Relaxed),
                    _ => storm.other.fetch_add(1, Ordering::Relaxed),
                };
            })
        })
        .collect();
    for c in clients {
        c.join().expect("client");
    }
    let took = t0.elapsed();
    stop.store(true, Ordering::Relaxed);
    let answers = health.join().expect("health poller");
    let growth = peak.load(Ordering::Relaxed).saturating_sub(base);
    let bound = (max_in_flight * MAX_BODY + (64 << 20)) as u64;
    println!(
        "storm: {CLIENTS} clients in {took:?}: {:?}; RSS growth {:.1} MiB (bound {:.0} MiB); \
         {} /health answers, slowest {:?}",
        storm,
        growth as f64 / (1 << 20) as f64,
        bound as f64 / (1 << 20) as f64,
        answers.len(),
        answers.iter().map(|a| a.1).max()
    );
    let busy = storm.busy.load(Ordering::Relaxed);
    let in_flight = storm.in_flight.load(Ordering::Relaxed);
    assert!(busy >= CLIENTS * 3 / 4, "most must get 503: {storm:?}");
    assert_eq!(storm.busy_without_retry_after.load(Ordering::Relaxed), 0);
    assert!(in_flight <= max_in_flight, "{storm:?}");
    assert_eq!(busy + in_flight, CLIENTS, "{storm:?}");
    assert_eq!(
        storm.timed_out_408.load(Ordering::Relaxed),
        in_flight,
        "every body held in flight ends with 408: {storm:?}"
    );
    assert!(growth < bound, "RSS grew by {growth} bytes, over {bound}");
    assert!(answers.len() >= 5, "{answers:?}");
    assert!(
        answers
            .iter()
            .all(|(st, t)| *st == 200 && *t < Duration::from_secs(2)),
        "/health must answer 200 throughout: {answers:?}"
    );
    assert!(took < Duration::from_secs(20), "{took:?}");
    // The service still takes operations afterwards.
    let after = post(
        &format!("{}/api/v1/operations", ts.url),
        &body(&operation("T01-D1", "after-storm", 400, 0.8)),
    );
    assert_eq!(after.status, 201, "{}", after.text);
    let h = get(&format!("{}/api/v1/health", ts.url));
    assert_eq!(h.json["transport"]["busy"], busy as u64, "{}", h.text);
}

#[test]
fn a_full_writer_queue_answers_503_busy_and_stores_the_rest() {
    let ts = TestServer::start_with("writer-queue", |c| {
        c.transport.writer_queue = 1;
        c.transport.max_in_flight = 64;
    });
    let url = format!("{}/api/v1/operations", ts.url);
    let bodies: Vec<Vec<u8>> = (0..48)
        .map(|k| body(&operation("T02-D1", &format!("q{k}"), 300, 0.8)))
        .collect();
    let (mut created, mut busy) = (0, 0);
    for _round in 0..5 {
        let answers: Vec<_> = std::thread::scope(|s| {
            let hs: Vec<_> = bodies.iter().map(|b| s.spawn(|| post(&url, b))).collect();
            hs.into_iter().map(|h| h.join().expect("post")).collect()
        });
        for a in &answers {
            match a.status {
                201 => created += 1,
                200 => {}
                503 => {
                    assert_eq!(a.json["code"], "busy", "{}", a.text);
                    assert_eq!(a.retry_after.as_deref(), Some("1"));
                    busy += 1;
                }
                other => panic!("unexpected {other}: {}", a.text),
            }
        }
        if busy > 0 {
            break;
        }
    }
    assert!(busy > 0, "a writer queue of 1 never filled");
    assert_eq!(
        crate::support::count(&ts.db(), "operations"),
        created as i64,
        "every 201 is stored, no 503 is"
    );
}

#[test]
fn a_request_over_the_request_timeout_gets_503_timeout_with_retry_after() {
    // A diagnoser slow enough (many least-squares passes) to outlast 300 ms.
    let slow = doorwatch_server::fake::FakeDiagnoser {
        passes: 20_000,
        ..Default::default()
    };
    let ts = TestServer::start_engine(
        "request-timeout",
        |c| {
            c.transport.body_timeout_ms = 300;
            c.transport.request_timeout_ms = 300;
        },
        Arc::new(slow).into(),
    );
    let url = format!("{}/api/v1/operations", ts.url);
    let b = body(&operation("T03-D1", "slow-1", 2000, 0.8));
    let t0 = Instant::now();
    let a = post(&url, &b);
    let took = t0.elapsed();
    assert_eq!(a.status, 503, "{}", a.text);
    assert_eq!(a.json["code"], "timeout", "{}", a.text);
    assert_eq!(a.retry_after.as_deref(), Some("1"));
    assert!(took < Duration::from_secs(2), "answered after {took:?}");
    let h = get(&format!("{}/api/v1/health", ts.url));
    assert_eq!(h.json["transport"]["timeouts"], 1, "{}", h.text);
    // /health is answered while the diagnoser still works (the blocking pool).
    assert_eq!(h.status, 200);
}

#[test]
fn a_request_head_over_64_kib_gets_431() {
    let ts = TestServer::start("big-headers", false);
    let mut s = TcpStream::connect(addr(&ts)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    let filler = "a".repeat(doorwatch_server::transport::MAX_HEAD_BYTES + 1024);
    let req = format!("GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Filler: {filler}\r\n\r\n");
    // The service may close before it has read everything: a failed write is fine.
    let _ = s.write_all(req.as_bytes());
    assert_eq!(read_head(&mut s).map(|h| h.0), Some(431));
    // Headers just under it are served.
    let ok = "a".repeat(doorwatch_server::transport::MAX_HEAD_BYTES / 2);
    let mut s = TcpStream::connect(addr(&ts)).expect("connect");
    s.set_read_timeout(Some(Duration::from_secs(5)))
        .expect("timeout");
    s.write_all(
        format!("GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Filler: {ok}\r\n\r\n").as_bytes(),
    )
    .expect("write");
    assert_eq!(read_head(&mut s).map(|h| h.0), Some(200));
}
