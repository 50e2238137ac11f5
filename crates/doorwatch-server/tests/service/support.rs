//! Test support: temporary folders, synthetic operations, a server, an HTTP client.
#![allow(dead_code)]

use doorwatch::{Operation, Stroke, Strokes};
use doorwatch_server::fake::FakeDiagnoser;
use doorwatch_server::{Server, ServiceConfig};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh folder under the target directory, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> TempDir {
        static N: AtomicUsize = AtomicUsize::new(0);
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!(
            "server-{name}-{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        TempDir(dir)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// One 3 s stroke of `n` samples: a smooth S-shaped motion of 8 rad, the current
/// following `i = J θ'' + α θ' + β` (oriented), plus a deterministic ripple. Mean |i| is
/// about `0.8 + β` A.
pub fn stroke(n: usize, sign: f64, beta: f64, seed: u64) -> Stroke {
    let total = 3.0;
    let dt = total / (n as f64 - 1.0);
    let (j, alpha) = (0.02, 0.3);
    let mut s = Stroke::default();
    for k in 0..n {
        let t = k as f64 * dt;
        let x = t / total;
        // θ = 8 (x − sin(2πx)/(2π)), smooth start and stop.
        let w = 2.0 * std::f64::consts::PI;
        let theta = 8.0 * (x - (w * x).sin() / w);
        let vel = 8.0 * (1.0 - (w * x).cos()) / total;
        let acc = 8.0 * w * (w * x).sin() / (total * total);
        let ripple = 0.01
            * (((k as u64).wrapping_mul(2654435761).wrapping_add(seed) % 1000) as f64 / 1000.0
                - 0.5);
        let i = j * acc + alpha * vel + beta + ripple;
        s.time_s.push(t);
        s.angle_rad.push(sign * theta);
        s.current_a.push(sign * i);
        s.voltage_v.push(24.0 * sign);
    }
    s
}

/// A valid operation with `n` samples per stroke; `beta` sets the friction level (the
/// fake diagnoser calls mean |i| > 2 A a fault: `beta ≳ 1.3` is a fault).
pub fn operation(door: &str, id: &str, n: usize, beta: f64) -> Operation {
    Operation {
        operation_id: id.into(),
        door_id: door.into(),
        profile_s: 3.0,
        label: Some(if beta > 1.3 { "roller" } else { "normal" }.into()),
        started_at: None,
        ambient_c: None,
        strokes: Strokes {
            open: stroke(n, 1.0, beta, 1),
            close: stroke(n, -1.0, 0.8, 2),
        },
    }
}

pub fn body(op: &Operation) -> Vec<u8> {
    serde_json::to_vec(op).expect("serialise")
}

/// A server on a free port with a temporary database.
pub struct TestServer {
    pub server: Option<Server>,
    pub dir: TempDir,
    pub url: String,
}

impl TestServer {
    pub fn start(name: &str, keep_samples: bool) -> TestServer {
        Self::start_with(name, |c| c.keep_samples = keep_samples)
    }

    pub fn start_with(name: &str, tweak: impl FnOnce(&mut ServiceConfig)) -> TestServer {
        Self::start_engine(name, tweak, Arc::new(FakeDiagnoser::default()).into())
    }

    /// A server with `engine` diagnosing.
    pub fn start_engine(
        name: &str,
        tweak: impl FnOnce(&mut ServiceConfig),
        engine: doorwatch_server::Engine,
    ) -> TestServer {
        let dir = TempDir::new(name);
        let mut cfg = ServiceConfig {
            db: dir.join("doorwatch.sqlite"),
            listen: "127.0.0.1:0".into(),
            model: "fake".into(),
            // The API tests run without tokens; auth.rs tests authentication.
            auth: false,
            ..ServiceConfig::default()
        };
        tweak(&mut cfg);
        let server = Server::start(cfg, engine).expect("start server");
        let url = server.url();
        TestServer {
            server: Some(server),
            dir,
            url,
        }
    }

    /// Starts the server again on the same database and directory.
    pub fn restart(&mut self, engine: doorwatch_server::Engine) {
        self.restart_with(engine, |_| {});
    }

    /// [`TestServer::restart`] with settings changed by `tweak`.
    pub fn restart_with(
        &mut self,
        engine: doorwatch_server::Engine,
        tweak: impl FnOnce(&mut ServiceConfig),
    ) {
        self.stop();
        let mut cfg = ServiceConfig {
            db: self.db(),
            listen: "127.0.0.1:0".into(),
            model: "restarted".into(),
            auth: false,
            ..ServiceConfig::default()
        };
        tweak(&mut cfg);
        let server = Server::start(cfg, engine).expect("restart server");
        self.url = server.url();
        self.server = Some(server);
    }

    pub fn db(&self) -> PathBuf {
        self.dir.join("doorwatch.sqlite")
    }

    pub fn stop(&mut self) {
        if let Some(s) = self.server.take() {
            s.shutdown().expect("clean shutdown");
        }
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// An HTTP answer: status, body text, and the body parsed as JSON (Null if not JSON).
#[derive(Debug)]
pub struct Answer {
    pub status: u16,
    pub text: String,
    pub json: serde_json::Value,
    pub content_type: String,
    pub location: Option<String>,
    pub retry_after: Option<String>,
}

fn agent() -> ureq::Agent {
    ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(std::time::Duration::from_secs(30)))
        .build()
        .into()
}

fn answer(r: Result<ureq::http::Response<ureq::Body>, ureq::Error>) -> Answer {
    let mut r = r.expect("HTTP request");
    let status = r.status().as_u16();
    let header = |n: &str| {
        r.headers()
            .get(n)
            .and_then(|v| v.to_str().ok())
            .map(str::to_string)
    };
    let content_type = header("content-type").unwrap_or_default();
    let location = header("location");
    let retry_after = header("retry-after");
    let text = r
        .body_mut()
        .with_config()
        .limit(1 << 30)
        .read_to_string()
        .expect("read body");
    let json = serde_json::from_str(&text).unwrap_or(serde_json::Value::Null);
    Answer {
        status,
        text,
        json,
        content_type,
        location,
        retry_after,
    }
}

pub fn get(url: &str) -> Answer {
    answer(agent().get(url).call())
}

pub fn post(url: &str, body: &[u8]) -> Answer {
    answer(
        agent()
            .post(url)
            .header("content-type", "application/json")
            .send(body),
    )
}

/// Sends a prepared request (any method, headers and body).
pub fn send_request(req: ureq::http::Request<Vec<u8>>) -> Answer {
    answer(agent().run(req))
}

pub fn send(method: &str, url: &str) -> Answer {
    let req = ureq::http::Request::builder()
        .method(method)
        .uri(url)
        .body(())
        .expect("request");
    answer(agent().run(req))
}

/// Counts rows of a table, reading the database file directly.
pub fn count(db: &Path, table: &str) -> i64 {
    let c = rusqlite::Connection::open(db).expect("open db");
    c.query_row(&format!("SELECT count(*) FROM {table}"), [], |r| r.get(0))
        .expect("count")
}

/// A free loopback TCP port (bound then released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("free port")
}

/// A Mosquitto broker on a free loopback port, stopped on drop.
pub struct Broker {
    pub url: String,
    child: std::process::Child,
    _dir: TempDir,
}

impl Broker {
    pub fn start() -> Broker {
        Self::start_custom("mqtt", |port, _| {
            format!(
                "listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\nmax_inflight_messages 20\n"
            )
        })
    }

    /// A broker whose configuration `conf(port, dir)` writes (files it names may be put
    /// in `dir`); `scheme` (`mqtt`, `mqtts`) makes [`Broker::url`].
    pub fn start_custom(scheme: &str, conf_text: impl FnOnce(u16, &Path) -> String) -> Broker {
        let exe = ["/usr/sbin/mosquitto", "/usr/bin/mosquitto"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .unwrap_or_else(|| {
                panic!("mosquitto is not installed (/usr/sbin/mosquitto): `apt-get install -y mosquitto` (.ci/run installs it)")
            });
        let dir = TempDir::new("mosquitto");
        let port = free_port();
        let conf_path = dir.join("mosquitto.conf");
        let text = conf_text(port, dir.path());
        std::fs::write(&conf_path, text).expect("write mosquitto.conf");
        let log = std::fs::File::create(dir.join("mosquitto.log")).expect("log");
        let child = std::process::Command::new(exe)
            .arg("-c")
            .arg(&conf_path)
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("spawn mosquitto");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
        while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                std::time::Instant::now() < deadline,
                "mosquitto did not listen on {port}: {}",
                std::fs::read_to_string(dir.join("mosquitto.log")).unwrap_or_default()
            );
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        Broker {
            url: format!("{scheme}://127.0.0.1:{port}"),
            child,
            _dir: dir,
        }
    }
}

impl Broker {
    /// The broker's port.
    pub fn port(&self) -> u16 {
        self.url
            .rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .expect("port")
    }

    /// What the broker logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self._dir.join("mosquitto.log")).unwrap_or_default()
    }
}

impl Drop for Broker {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Waits until `f` is true (polling every 20 ms), panicking with `what` after `secs`.
pub fn wait_until(secs: f64, what: &str, mut f: impl FnMut() -> bool) {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(secs);
    while !f() {
        assert!(
            std::time::Instant::now() < deadline,
            "timed out waiting for {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// POSTs `body` with the given `Content-Type`.
pub fn post_typed(url: &str, body: &[u8], content_type: &str) -> Answer {
    answer(
        agent()
            .post(url)
            .header("content-type", content_type)
            .send(body),
    )
}

/// The committed fixtures in `tests/fixtures/{dir}` are byte for byte what its `make.py`
/// writes (run with DOORWATCH_PYTHON, a Python with tools/requirements.txt), `files` of them.
pub fn assert_make_py_reproduces(dir: &str, files: usize) {
    let py = std::env::var("DOORWATCH_PYTHON").unwrap_or_else(|_| {
        panic!("DOORWATCH_PYTHON is not set: point it at a Python with tools/requirements.txt (e.g. .venv/bin/python)")
    });
    let here = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(dir);
    let out = TempDir::new(&format!("{dir}-fixtures"));
    let run = std::process::Command::new(&py)
        .arg(here.join("make.py"))
        .arg(out.path())
        .output()
        .expect("run make.py");
    assert!(
        run.status.success(),
        "{dir}/make.py: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let mut n = 0;
    for e in std::fs::read_dir(out.path()).expect("out") {
        let name = e.expect("entry").file_name();
        let fresh = std::fs::read(out.path().join(&name)).expect("fresh");
        let committed = std::fs::read(here.join(&name)).expect("committed");
        assert!(
            fresh == committed,
            "{dir}/{name:?} differs from make.py's output"
        );
        n += 1;
    }
    assert_eq!(n, files, "files written by {dir}/make.py");
}
