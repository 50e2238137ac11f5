//! The dashboard in a real headless Chromium, driven through chromedriver's WebDriver
//! HTTP API: load the fleet, see a door coloured by its verdict, click it, see its
//! trend charts, watch a new door appear without reloading (live update), screenshot.
//!
//! Needs Debian's `chromium` and `chromium-driver` (installed by `.ci/run`). Set
//! `DOORWATCH_SCREENSHOT=FILE.png` to keep the screenshot of the trend page.

use crate::support::*;
use serde_json::{Value, json};
use std::path::Path;
use std::time::{Duration, Instant};

const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

struct Driver {
    child: std::process::Child,
    base: String,
    session: Option<String>,
    _profile: TempDir,
}

fn wd(method: &str, url: &str, body: Option<Value>) -> Value {
    let agent: ureq::Agent = ureq::Agent::config_builder()
        .http_status_as_error(false)
        .timeout_global(Some(Duration::from_secs(60)))
        .build()
        .into();
    let r = match (method, body) {
        ("POST", b) => agent
            .post(url)
            .header("content-type", "application/json")
            .send(b.unwrap_or_else(|| json!({})).to_string().as_bytes()),
        ("DELETE", _) => agent.delete(url).call(),
        _ => agent.get(url).call(),
    };
    let mut r = r.unwrap_or_else(|e| panic!("WebDriver {method} {url}: {e}"));
    let text = r
        .body_mut()
        .with_config()
        .limit(1 << 28)
        .read_to_string()
        .expect("WebDriver body");
    let v: Value = serde_json::from_str(&text)
        .unwrap_or_else(|_| panic!("WebDriver answered non-JSON: {text}"));
    if v["value"].get("error").is_some() {
        panic!("WebDriver {method} {url} failed: {}", v["value"]);
    }
    v["value"].clone()
}

impl Driver {
    fn start() -> Driver {
        let exe = ["/usr/bin/chromedriver", "/usr/lib/chromium/chromedriver"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .unwrap_or_else(|| panic!("chromedriver is not installed: `apt-get install -y chromium chromium-driver` (.ci/run installs them)"));
        let chromium = ["/usr/bin/chromium", "/usr/lib/chromium/chromium"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .unwrap_or_else(|| {
                panic!("chromium is not installed: `apt-get install -y chromium chromium-driver`")
            });
        let port = free_port();
        let child = std::process::Command::new(exe)
            .arg(format!("--port={port}"))
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn chromedriver");
        let base = format!("http://127.0.0.1:{port}");
        let profile = TempDir::new("chromium-profile");
        let mut d = Driver {
            child,
            base,
            session: None,
            _profile: profile,
        };
        wait_until(30.0, "chromedriver to listen", || {
            std::net::TcpStream::connect(("127.0.0.1", port)).is_ok()
        });
        let caps = json!({"capabilities": {"alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": {
                "binary": chromium,
                "args": ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
                         "--disable-background-networking", "--disable-component-update",
                         "--disable-sync", "--disable-dev-shm-usage", "--window-size=1280,1000",
                         format!("--user-data-dir={}", d._profile.path().display())]
            }
        }}});
        let v = wd("POST", &format!("{}/session", d.base), Some(caps));
        d.session = Some(v["sessionId"].as_str().expect("sessionId").to_string());
        d
    }
    fn url(&self, p: &str) -> String {
        format!(
            "{}/session/{}{p}",
            self.base,
            self.session.as_deref().unwrap_or("")
        )
    }
    fn go(&self, to: &str) {
        wd("POST", &self.url("/url"), Some(json!({"url": to})));
    }
    fn find(&self, css: &str) -> Option<String> {
        let v = wd(
            "POST",
            &self.url("/elements"),
            Some(json!({"using": "css selector", "value": css})),
        );
        v.as_array()
            .and_then(|a| a.first())
            .and_then(|e| e[ELEMENT].as_str())
            .map(str::to_string)
    }
    fn wait_for(&self, css: &str, secs: f64) -> String {
        let deadline = Instant::now() + Duration::from_secs_f64(secs);
        loop {
            if let Some(e) = self.find(css) {
                return e;
            }
            assert!(
                Instant::now() < deadline,
                "no element {css} within {secs} s on {}",
                self.current()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    fn text(&self, e: &str) -> String {
        wd("GET", &self.url(&format!("/element/{e}/text")), None)
            .as_str()
            .unwrap_or("")
            .to_string()
    }
    fn attr(&self, e: &str, name: &str) -> String {
        wd(
            "GET",
            &self.url(&format!("/element/{e}/attribute/{name}")),
            None,
        )
        .as_str()
        .unwrap_or("")
        .to_string()
    }
    fn click(&self, e: &str) {
        wd(
            "POST",
            &self.url(&format!("/element/{e}/click")),
            Some(json!({})),
        );
    }
    fn current(&self) -> String {
        wd("GET", &self.url("/url"), None)
            .as_str()
            .unwrap_or("")
            .to_string()
    }
    fn screenshot(&self) -> Vec<u8> {
        let b64 = wd("GET", &self.url("/screenshot"), None);
        base64_decode(b64.as_str().expect("base64 screenshot"))
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        if self.session.is_some() {
            let _ = std::panic::catch_unwind(|| wd("DELETE", &self.url(""), None));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn base64_decode(s: &str) -> Vec<u8> {
    let val = |c: u8| -> Option<u32> {
        Some(match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' => 62,
            b'/' => 63,
            _ => return None,
        } as u32)
    };
    let mut out = Vec::with_capacity(s.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for c in s.bytes().filter_map(val) {
        acc = (acc << 6) | c;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    out
}

#[test]
fn the_dashboard_shows_the_fleet_opens_a_trend_and_updates_live() {
    let s = TestServer::start("browser", true);
    let url = format!("{}/api/v1/operations", s.url);
    // Three trains; door T01-D3 wears out over 40 operations (friction rising through
    // the fake's limit), the others stay healthy.
    for k in 0..40 {
        let beta = 0.6 + 1.2 * k as f64 / 39.0 + 0.05 * ((k * 7 % 5) as f64 - 2.0);
        assert_eq!(
            post(
                &url,
                &body(&operation("T01-D3", &format!("{k:03}"), 300, beta))
            )
            .status,
            201
        );
    }
    for (t, d) in [(1, 1), (1, 2), (1, 4), (2, 1), (2, 2), (3, 1)] {
        for k in 0..5 {
            assert_eq!(
                post(
                    &url,
                    &body(&operation(
                        &format!("T0{t}-D{d}"),
                        &format!("{k}"),
                        200,
                        0.7 + 0.02 * k as f64
                    ))
                )
                .status,
                201
            );
        }
    }
    let driver = Driver::start();
    driver.go(&format!("{}/", s.url));
    let door = driver.wait_for("a.door[data-door='T01-D3']", 20.0);
    assert!(
        driver.text(&door).contains("D3"),
        "tile text: {}",
        driver.text(&door)
    );
    let latest = get(&format!("{}/api/v1/doors/T01-D3", s.url)).json["latest"]["verdict"]
        .as_str()
        .unwrap_or("?")
        .to_string();
    assert_eq!(
        latest, "fault",
        "the worn door's latest operation is a fault"
    );
    assert!(
        driver.attr(&door, "class").contains("fault"),
        "tile class {}",
        driver.attr(&door, "class")
    );
    let healthy = driver.wait_for("a.door[data-door='T02-D1']", 5.0);
    assert!(driver.attr(&healthy, "class").contains("healthy"));
    assert!(driver.find("section.train h2").is_some());

    // Live update: a new door appears on the open page without navigation.
    assert_eq!(
        post(&url, &body(&operation("T04-D1", "1", 100, 0.8))).status,
        201
    );
    driver.wait_for("a.door[data-door='T04-D1']", 20.0);

    // A real click on the worn door opens its trend.
    let door = driver.wait_for("a.door[data-door='T01-D3']", 5.0);
    driver.click(&door);
    let title = driver.wait_for("#door-title", 20.0);
    assert!(
        driver.current().ends_with("/doors/T01-D3"),
        "at {}",
        driver.current()
    );
    assert!(driver.text(&title).contains("T01-D3"));
    driver.wait_for("#trend svg.chart", 5.0);
    let limit = driver.wait_for("#trend svg.chart line.limit", 5.0);
    assert!(!limit.is_empty());
    let png = driver.screenshot();
    assert!(
        png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 20_000,
        "screenshot of {} bytes",
        png.len()
    );
    std::fs::write(s.dir.join("trend.png"), &png).expect("write screenshot");
    if let Ok(keep) = std::env::var("DOORWATCH_SCREENSHOT") {
        std::fs::write(&keep, &png).expect("write DOORWATCH_SCREENSHOT");
    }

    // And one operation's detail, with its traces and contribution bars.
    let link = driver.wait_for("table.ops a[href*='/operations/T01-D3/']", 5.0);
    driver.click(&link);
    driver.wait_for("svg.bars", 20.0);
    driver.wait_for("svg[aria-label='Motor current (A)']", 5.0);

    // The alarm workflow: the worn door's alarm, acknowledged by a real click on the
    // alarms page (its served script posts the form as JSON to the API).
    driver.go(&format!("{}/alarms", s.url));
    let button = driver.wait_for("tr.alarm.open form.act button", 20.0);
    driver.click(&button);
    driver.wait_for("tr.alarm.acknowledged", 20.0);
    let a = get(&format!("{}/api/v1/alarms?door=T01-D3", s.url));
    assert_eq!(a.json[0]["state"], "acknowledged", "{}", a.text);
    driver.go(&format!("{}/alarms?state=closed", s.url));
    driver.wait_for("a.filter.on[href='/alarms?state=closed']", 20.0);
    assert!(driver.find("tr.alarm").is_none(), "no closed alarm yet");
}

/// With authentication on: a page sends to the sign-in form, a token with `read` and
/// `maintain` signs in, and the alarm form's script carries the session's CSRF token —
/// a real click acknowledges the alarm (without the header the API would answer 403).
#[test]
fn a_maintainer_signs_in_and_acknowledges_an_alarm() {
    use doorwatch_server::auth::{Scope, Scopes};
    let s = TestServer::start_with("browser-auth", |c| c.auth = true);
    let tokens = doorwatch_server::store::Tokens::open(&s.db()).expect("tokens");
    let (_, ingest) = tokens
        .create("train", Scopes::of(&[Scope::Ingest]), None)
        .expect("ingest token");
    let (_, desk) = tokens
        .create("desk", Scopes::of(&[Scope::Read, Scope::Maintain]), None)
        .expect("desk token");
    for k in 0..3 {
        let req = ureq::http::Request::builder()
            .method("POST")
            .uri(format!("{}/api/v1/operations", s.url))
            .header("content-type", "application/json")
            .header("authorization", format!("Bearer {ingest}"))
            .body(body(&operation("T01-D3", &format!("{k}"), 200, 2.5)))
            .expect("request");
        assert_eq!(send_request(req).status, 201);
    }
    let driver = Driver::start();
    driver.go(&format!("{}/alarms", s.url));
    let field = driver.wait_for("form.login input[name=token]", 20.0);
    assert!(
        driver.current().contains("/login?next=%2Falarms"),
        "{}",
        driver.current()
    );
    wd(
        "POST",
        &driver.url(&format!("/element/{field}/value")),
        Some(json!({"text": desk})),
    );
    let submit = driver.wait_for("form.login button", 5.0);
    driver.click(&submit);
    // A refused sign-in stays on the form with its reason (the alarms page, once it
    // loads, has an empty `p.error` of its own: only a non-empty one on /login counts).
    let deadline = Instant::now() + Duration::from_secs(20);
    while driver.current().contains("/login") {
        if let Some(e) = driver.find("p.error") {
            let why = driver.text(&e);
            if !why.is_empty() && driver.current().contains("/login") {
                panic!("sign-in refused: {why}");
            }
        }
        assert!(Instant::now() < deadline, "still on {}", driver.current());
        std::thread::sleep(Duration::from_millis(100));
    }
    let button = driver.wait_for("tr.alarm.open form.act button", 20.0);
    driver.click(&button);
    driver.wait_for("tr.alarm.acknowledged", 20.0);
    let a = send_request(
        ureq::http::Request::builder()
            .uri(format!("{}/api/v1/alarms?door=T01-D3", s.url))
            .header("authorization", format!("Bearer {desk}"))
            .body(Vec::new())
            .expect("request"),
    );
    assert_eq!(a.json[0]["state"], "acknowledged", "{}", a.text);
    assert_eq!(
        a.json[0]["acknowledged"]["by"], "desk",
        "the token name by default"
    );
}
