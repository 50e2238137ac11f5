//! Authentication and authorization: every route of the description called with no
//! token and with a token of every scope (401 / 403 / through), ingest tokens bound to
//! doors, revocation, `/health` without a token, the dashboard's sign-in with its
//! session cookie and CSRF header, security headers, `--allowed-host` and `--no-auth`.

use crate::openapi::{check, doc};
use crate::support::*;
use doorwatch_server::ServiceConfig;
use doorwatch_server::auth::{DoorPattern, Scope, Scopes};
use doorwatch_server::store::Tokens;
use serde_json::Value;
use std::io::{Read, Write};

/// A server with authentication on and one token per scope (the ingest one bound to
/// `T01-*`); returns the server and the tokens by scope name.
fn secured(name: &str) -> (TestServer, Vec<(&'static str, String)>) {
    let s = TestServer::start_with(name, |c| c.auth = true);
    let t = Tokens::open(&s.db()).expect("tokens");
    let mut out = Vec::new();
    for scope in Scope::ALL {
        let doors = (scope == Scope::Ingest).then(|| DoorPattern::parse("T01-*").expect("p"));
        let (_, text) = t
            .create(&format!("t-{scope}"), Scopes::of(&[scope]), doors)
            .expect("create");
        out.push((scope.as_str(), text));
    }
    (s, out)
}

/// One raw HTTP/1.1 request (`Connection: close`): status, headers (lower-case
/// names), body.
fn raw(url: &str, request: &str) -> (u16, Vec<(String, String)>, String) {
    let addr = url.trim_start_matches("http://");
    let mut c = std::net::TcpStream::connect(addr).expect("connect");
    c.set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .expect("timeout");
    c.write_all(request.as_bytes()).expect("send");
    let mut buf = Vec::new();
    c.read_to_end(&mut buf).expect("read");
    let text = String::from_utf8_lossy(&buf).into_owned();
    let (head, body) = text.split_once("\r\n\r\n").unwrap_or((&text, ""));
    let mut lines = head.lines();
    let status = lines
        .next()
        .and_then(|l| l.split(' ').nth(1))
        .and_then(|s| s.parse().ok())
        .expect("status line");
    let headers = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_ascii_lowercase(), v.trim().to_string()))
        .collect();
    (status, headers, body.to_string())
}

fn header<'a>(h: &'a [(String, String)], name: &str) -> Vec<&'a str> {
    h.iter()
        .filter(|(k, _)| k == name)
        .map(|(_, v)| v.as_str())
        .collect()
}

fn call(method: &str, url: &str, token: Option<&str>, body: &[u8]) -> Answer {
    let mut b = ureq::http::Request::builder()
        .method(method)
        .uri(url)
        .header("content-type", "application/json");
    if let Some(t) = token {
        b = b.header("authorization", format!("Bearer {t}"));
    }
    send_request(b.body(body.to_vec()).expect("request"))
}

#[test]
fn every_route_refuses_without_a_token_and_with_the_wrong_scope() {
    let d = doc();
    let (s, tokens) = secured("auth-table");
    // A stored operation, so that the read routes have something.
    let ingest = &tokens[0].1;
    let a = call(
        "POST",
        &format!("{}/api/v1/operations", s.url),
        Some(ingest),
        &body(&operation("T01-D1", "1", 60, 0.8)),
    );
    assert_eq!(a.status, 201, "{}", a.text);
    let mut checked = 0;
    for (path, ops) in d["paths"].as_object().expect("paths") {
        let concrete = path
            .replace("{door_id}", "T01-D1")
            .replace("{operation_id}", "1")
            .replace("{alarm_id}", "1");
        let url = format!("{}/api/v1{concrete}", s.url);
        for (method, op) in ops.as_object().expect("ops") {
            let m = method.to_uppercase();
            let need = op["x-scope"].as_str().expect("x-scope");
            let body: &[u8] = if path == "/operations" { &[] } else { b"{}" };
            let none = call(&m, &url, None, body);
            let bad = call(
                &m,
                &url,
                Some(&format!("dw_{}_{}", "0".repeat(16), "1".repeat(64))),
                body,
            );
            if need == "public" {
                assert!(
                    none.status < 400 && bad.status < 400,
                    "{m} {path}: public, got {} / {}",
                    none.status,
                    bad.status
                );
            } else {
                assert_eq!(
                    none.status, 401,
                    "{m} {path} without a token: {}",
                    none.text
                );
                assert_eq!(bad.status, 401, "{m} {path} with an unknown token");
                check(&d, &m, path, &none);
            }
            for (scope, token) in &tokens {
                let a = call(&m, &url, Some(token), body);
                if need == "public" || need == *scope {
                    assert!(
                        a.status != 401 && a.status != 403,
                        "{m} {path} with `{scope}`: {} {}",
                        a.status,
                        a.text
                    );
                } else {
                    assert_eq!(a.status, 403, "{m} {path} with `{scope}`: {}", a.text);
                    check(&d, &m, path, &a);
                }
                checked += 1;
            }
        }
    }
    assert!(checked >= 4 * 14, "{checked} calls");
}

#[test]
fn an_ingest_token_writes_only_its_doors_and_a_revoked_token_nothing() {
    let (s, tokens) = secured("auth-doors");
    let ingest = &tokens[0].1;
    let ops = format!("{}/api/v1/operations", s.url);
    let a = call(
        "POST",
        &ops,
        Some(ingest),
        &body(&operation("T02-D1", "1", 60, 0.8)),
    );
    assert_eq!(
        (a.status, a.json["code"].as_str()),
        (403, Some("forbidden")),
        "{}",
        a.text
    );
    assert_eq!(count(&s.db(), "operations"), 0, "nothing stored");
    let ev = br#"{"kind":"inspection","at":"2026-12-01T00:00:00Z"}"#;
    let a = call(
        "POST",
        &format!("{}/api/v1/doors/T02-D1/events", s.url),
        Some(ingest),
        ev,
    );
    assert_eq!(a.status, 403, "{}", a.text);
    let a = call(
        "POST",
        &format!("{}/api/v1/doors/T01-D1/events", s.url),
        Some(ingest),
        ev,
    );
    assert_eq!(a.status, 201, "{}", a.text);
    let a = call(
        "POST",
        &ops,
        Some(ingest),
        &body(&operation("T01-D9", "1", 60, 0.8)),
    );
    assert_eq!(a.status, 201, "{}", a.text);
    // Malformed credentials are 401 too.
    for h in ["Basic dXNlcjpwYXNz", "Bearer", "Bearer dw_zz", "dw_abc"] {
        let r = send_request(
            ureq::http::Request::builder()
                .uri(format!("{}/api/v1/doors", s.url))
                .header("authorization", h)
                .body(Vec::new())
                .expect("request"),
        );
        assert_eq!(r.status, 401, "{h}");
    }
    // Revoked: refused within the cache time.
    Tokens::open(&s.db())
        .expect("tokens")
        .revoke("t-ingest")
        .expect("revoke");
    // Within the token cache time (2 s) it may still write; then it is refused.
    let t0 = std::time::Instant::now();
    let mut k = 1;
    wait_until(5.0, "the revoked token to be refused", || {
        k += 1;
        let op = operation("T01-D9", &k.to_string(), 60, 0.8);
        call("POST", &ops, Some(ingest), &body(&op)).status == 401
    });
    assert!(t0.elapsed().as_secs_f64() < 3.0, "{:?}", t0.elapsed());
    let stored = count(&s.db(), "operations");
    let late = operation("T01-D9", "late", 60, 0.8);
    assert_eq!(call("POST", &ops, Some(ingest), &body(&late)).status, 401);
    assert_eq!(count(&s.db(), "operations"), stored);
}

#[test]
fn health_without_a_token_says_only_ok() {
    let (s, tokens) = secured("auth-health");
    let url = format!("{}/api/v1/health", s.url);
    let a = get(&url);
    assert_eq!(a.status, 200);
    assert_eq!(a.json, serde_json::json!({"status": "ok"}));
    assert!(!a.text.contains("sqlite"));
    let ingest_only = call("GET", &url, Some(&tokens[0].1), b"");
    assert_eq!(ingest_only.json, serde_json::json!({"status": "ok"}));
    let full = call("GET", &url, Some(&tokens[1].1), b"");
    assert!(
        full.json["db"]
            .as_str()
            .is_some_and(|d| d.ends_with(".sqlite")),
        "{}",
        full.text
    );
    // The admin route lists the tokens, never their secrets.
    let list = call(
        "GET",
        &format!("{}/api/v1/tokens", s.url),
        Some(&tokens[3].1),
        b"",
    );
    assert_eq!(list.status, 200);
    assert_eq!(list.json.as_array().map(Vec::len), Some(4));
    for (_, t) in &tokens {
        assert!(!list.text.contains(&t[20..]), "a secret is listed");
    }
}

/// The request line and headers of a browser-like request.
fn request(method: &str, path: &str, host: &str, extra: &[impl AsRef<str>], body: &str) -> String {
    let mut r = format!("{method} {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n");
    for h in extra {
        r.push_str(h.as_ref());
        r.push_str("\r\n");
    }
    r.push_str(&format!("Content-Length: {}\r\n\r\n{body}", body.len()));
    r
}

#[test]
fn the_dashboard_signs_in_with_a_token_and_writes_need_the_csrf_header() {
    let (s, tokens) = secured("auth-login");
    let host = s.url.trim_start_matches("http://").to_string();
    // Not signed in: the page sends to the sign-in form.
    let (st, h, _) = raw(
        &s.url,
        &request("GET", "/doors/T01-D1", &host, &[""; 0], ""),
    );
    assert_eq!(st, 303);
    assert_eq!(header(&h, "location"), ["/login?next=%2Fdoors%2FT01-D1"]);
    let (st, h, page) = raw(
        &s.url,
        &request("GET", "/login?next=/alarms", &host, &[""; 0], ""),
    );
    assert_eq!(st, 200);
    assert!(page.contains("name=\"token\"") && page.contains("value=\"/alarms\""));
    assert!(!page.contains("<script>"), "no inline script");
    assert!(header(&h, "content-security-policy")[0].contains("frame-ancestors 'none'"));
    let form = |t: &str| format!("token={t}&next=%2Falarms");
    let ct = "Content-Type: application/x-www-form-urlencoded".to_string();
    // A token that cannot read does not sign in; nor does a form from another site.
    let (st, _, page) = raw(
        &s.url,
        &request("POST", "/login", &host, &[&ct], &form(&tokens[0].1)),
    );
    assert_eq!(st, 401);
    assert!(page.contains("cannot read"), "{page}");
    let evil = "Origin: http://evil.example".to_string();
    let (st, _, _) = raw(
        &s.url,
        &request(
            "POST",
            "/login",
            &host,
            &[ct.clone(), evil],
            &form(&tokens[1].1),
        ),
    );
    assert_eq!(st, 403);
    // The read token signs in: an HttpOnly SameSite=Strict session and a CSRF cookie.
    let (st, h, _) = raw(
        &s.url,
        &request("POST", "/login", &host, &[&ct], &form(&tokens[1].1)),
    );
    assert_eq!(st, 303);
    assert_eq!(header(&h, "location"), ["/alarms"]);
    let cookies = header(&h, "set-cookie");
    let session = cookies
        .iter()
        .find(|c| c.starts_with("dw_session="))
        .expect("session cookie");
    assert!(
        session.contains("HttpOnly") && session.contains("SameSite=Strict"),
        "{session}"
    );
    let pair = |c: &str| c.split(';').next().unwrap_or("").to_string();
    let csrf_cookie = cookies
        .iter()
        .find(|c| c.starts_with("dw_csrf="))
        .expect("csrf cookie");
    let csrf = pair(csrf_cookie).trim_start_matches("dw_csrf=").to_string();
    let cookie = format!("Cookie: {}; {}", pair(session), pair(csrf_cookie));
    let (st, _, page) = raw(&s.url, &request("GET", "/alarms", &host, &[&cookie], ""));
    assert_eq!(st, 200, "{page}");
    // The read session cannot act on alarms (scope), and no write goes without the header.
    let json = "Content-Type: application/json".to_string();
    let (st, _, b) = raw(
        &s.url,
        &request(
            "POST",
            "/api/v1/alarms/1/acknowledge",
            &host,
            &[cookie.clone(), json.clone()],
            "{}",
        ),
    );
    assert_eq!(st, 403, "{b}");
    assert!(b.contains("x-csrf-token"), "{b}");
    let with = format!("X-CSRF-Token: {csrf}");
    let (st, _, b) = raw(
        &s.url,
        &request(
            "POST",
            "/api/v1/alarms/1/acknowledge",
            &host,
            &[cookie.clone(), json.clone(), with.clone()],
            "{}",
        ),
    );
    assert_eq!(st, 403, "{b}");
    assert!(b.contains("needs `maintain`"), "{b}");
    // A maintainer's session with the header reaches the handler (no such alarm: 404).
    let (_, h, _) = raw(
        &s.url,
        &request("POST", "/login", &host, &[&ct], &form(&tokens[2].1)),
    );
    assert!(
        header(&h, "set-cookie").is_empty(),
        "maintain alone cannot read the dashboard"
    );
    let t = Tokens::open(&s.db()).expect("tokens");
    let (_, both) = t
        .create("desk", Scopes::of(&[Scope::Read, Scope::Maintain]), None)
        .expect("create");
    let (_, h, _) = raw(
        &s.url,
        &request("POST", "/login", &host, &[ct], &form(&both)),
    );
    let cookies = header(&h, "set-cookie");
    let m_session = pair(
        cookies
            .iter()
            .find(|c| c.starts_with("dw_session="))
            .expect("session"),
    );
    let m_csrf = pair(
        cookies
            .iter()
            .find(|c| c.starts_with("dw_csrf="))
            .expect("csrf"),
    );
    let m_cookie = format!("Cookie: {m_session}; {m_csrf}");
    let m_with = format!("X-CSRF-Token: {}", m_csrf.trim_start_matches("dw_csrf="));
    let (st, _, b) = raw(
        &s.url,
        &request(
            "POST",
            "/api/v1/alarms/1/acknowledge",
            &host,
            &[m_cookie.clone(), json.clone(), m_with],
            "{}",
        ),
    );
    assert_eq!(st, 404, "{b}");
    let (st, _, _) = raw(
        &s.url,
        &request(
            "POST",
            "/api/v1/alarms/1/acknowledge",
            &host,
            &[m_cookie.clone(), json, with],
            "{}",
        ),
    );
    assert_eq!(st, 403, "another session's CSRF token does not do");
    // Signing out ends the session.
    let (st, _, _) = raw(&s.url, &request("POST", "/logout", &host, &[&m_cookie], ""));
    assert_eq!(st, 303);
    let (st, _, _) = raw(&s.url, &request("GET", "/alarms", &host, &[m_cookie], ""));
    assert_eq!(st, 303, "signed out");
}

#[test]
fn answers_carry_security_headers_and_foreign_hosts_are_refused() {
    let s = TestServer::start_with("auth-host", |c| {
        c.allowed_hosts = vec!["door.example".into()];
    });
    let host = s.url.trim_start_matches("http://").to_string();
    let (st, h, b) = raw(
        &s.url,
        &request("GET", "/api/v1/health", &host, &[""; 0], ""),
    );
    assert_eq!(st, 421, "{b}");
    assert!(b.contains("bad_host"));
    assert_eq!(header(&h, "x-content-type-options"), ["nosniff"]);
    let (st, h, _) = raw(
        &s.url,
        &request("GET", "/", "door.example:8080", &[""; 0], ""),
    );
    assert_eq!(st, 200);
    let csp = header(&h, "content-security-policy");
    assert!(csp[0].contains("script-src 'self'") && !csp[0].contains("unsafe-inline"));
    assert_eq!(header(&h, "x-frame-options"), ["DENY"]);
    assert_eq!(header(&h, "referrer-policy"), ["same-origin"]);
}

#[test]
fn no_auth_is_refused_off_loopback() {
    let dir = TempDir::new("auth-noauth");
    let cfg = ServiceConfig {
        db: dir.join("a.sqlite"),
        listen: "0.0.0.0:0".into(),
        auth: false,
        ..ServiceConfig::default()
    };
    let e = cfg.check().expect_err("refused");
    assert!(e.to_string().contains("loopback"), "{e}");
    let mut on = ServiceConfig { auth: true, ..cfg };
    on.transport.insecure_http = true; // plain HTTP off loopback: behind a TLS proxy
    assert!(on.check().is_ok(), "{:?}", on.check());
    let v: Value = serde_json::to_value(&on).expect("config");
    assert_eq!(v["auth"], true, "on by default in files too");
}
