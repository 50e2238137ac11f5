//! The dashboard's sign-in: `GET /login` (a form), `POST /login` (a token with the
//! `read` scope for a session cookie, see [`crate::access`]) and `POST /logout`.

use crate::access;
use crate::api::AppState;
use crate::dashboard::page;
use axum::body::Body;
use axum::extract::Query;
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use doorwatch_chart::esc;

/// Largest sign-in form body, bytes.
pub const MAX_LOGIN_BODY: usize = 4 << 10;

/// Where to go after signing in: a local path (`/…`, not `//…`), else `/`.
fn local_target(next: Option<&str>) -> String {
    match next {
        Some(n)
            if n.starts_with('/')
                && !n.starts_with("//")
                && !n.starts_with("/\\")
                && !n.chars().any(char::is_control) =>
        {
            n.to_string()
        }
        _ => "/".into(),
    }
}

fn form(next: &str, error: Option<&str>) -> String {
    let err = error
        .map(|e| format!(r#"<p class="error">{}</p>"#, esc(e)))
        .unwrap_or_default();
    format!(
        r#"<h1>Sign in</h1>{err}
<form method="post" action="/login" class="login">
<input type="hidden" name="next" value="{next}">
<label>API token (scope <code>read</code>) <input name="token" type="password" autocomplete="off" required size="60"></label>
<button type="submit">Sign in</button></form>
<p>Make a token with <code>doorwatch token create --db HISTORY.sqlite --scope read --name NAME</code>.</p>"#,
        next = esc(next)
    )
}

/// `GET /login?next=`.
pub async fn login_page(Query(q): Query<Vec<(String, String)>>) -> Response {
    let next = q.iter().find(|(k, _)| k == "next").map(|(_, v)| v.as_str());
    page("Sign in", &form(&local_target(next), None)).into_response()
}

/// Decodes `application/x-www-form-urlencoded`.
fn form_fields(body: &[u8]) -> Option<Vec<(String, String)>> {
    fn decode(s: &str) -> Option<String> {
        let b = s.as_bytes();
        let mut out = Vec::with_capacity(b.len());
        let mut k = 0;
        while k < b.len() {
            match b[k] {
                b'+' => out.push(b' '),
                b'%' => {
                    let h = s.get(k + 1..k + 3)?;
                    out.push(u8::from_str_radix(h, 16).ok()?);
                    k += 2;
                }
                c => out.push(c),
            }
            k += 1;
        }
        String::from_utf8(out).ok()
    }
    let text = std::str::from_utf8(body).ok()?;
    text.split('&')
        .filter(|kv| !kv.is_empty())
        .map(|kv| {
            let (k, v) = kv.split_once('=').unwrap_or((kv, ""));
            Some((decode(k)?, decode(v)?))
        })
        .collect()
}

/// Whether the request's `Origin` (when sent) is this service: a sign-in form posted
/// from another site is refused.
fn same_origin(headers: &HeaderMap) -> bool {
    let Some(origin) = headers.get(header::ORIGIN).and_then(|v| v.to_str().ok()) else {
        return true;
    };
    let host = headers
        .get(header::HOST)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let bare = origin
        .strip_prefix("https://")
        .or_else(|| origin.strip_prefix("http://"));
    bare == Some(host)
}

fn answer(status: StatusCode, body: String) -> Response {
    (status, page("Sign in", &body)).into_response()
}

/// `POST /login` (form: `token`, `next`).
pub async fn login(axum::extract::State(s): AppState, headers: HeaderMap, body: Body) -> Response {
    if !same_origin(&headers) {
        return answer(
            StatusCode::FORBIDDEN,
            form("/", Some("sign-in from another site refused")),
        );
    }
    let Ok(bytes) = axum::body::to_bytes(body, MAX_LOGIN_BODY).await else {
        return answer(
            StatusCode::PAYLOAD_TOO_LARGE,
            form("/", Some("the form is too large")),
        );
    };
    let Some(fields) = form_fields(&bytes) else {
        return answer(StatusCode::BAD_REQUEST, form("/", Some("unreadable form")));
    };
    let field = |n: &str| fields.iter().find(|(k, _)| k == n).map(|(_, v)| v.as_str());
    let next = local_target(field("next"));
    if !s.access.enabled {
        return see_other(&next, Vec::new());
    }
    let token = field("token").unwrap_or("").to_string();
    let svc = s.clone();
    let out = tokio::task::spawn_blocking(move || access::login(&svc, &token))
        .await
        .unwrap_or_else(|e| Err(e.to_string()));
    match out {
        Ok(cookies) => see_other(&next, cookies),
        Err(why) => answer(StatusCode::UNAUTHORIZED, form(&next, Some(&why))),
    }
}

/// `POST /logout`.
pub async fn logout(axum::extract::State(s): AppState, headers: HeaderMap) -> Response {
    if !same_origin(&headers) {
        return StatusCode::FORBIDDEN.into_response();
    }
    see_other("/login", access::logout(&s, &headers))
}

fn see_other(to: &str, cookies: Vec<HeaderValue>) -> Response {
    let mut r = StatusCode::SEE_OTHER.into_response();
    if let Ok(v) = HeaderValue::from_str(to) {
        r.headers_mut().insert(header::LOCATION, v);
    }
    for c in cookies {
        r.headers_mut().append(header::SET_COOKIE, c);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_local_targets_are_followed() {
        assert_eq!(local_target(Some("/doors/T01-D1")), "/doors/T01-D1");
        for bad in [
            "//evil.example",
            "https://evil.example",
            "/\\evil",
            "/a\nb",
            "",
        ] {
            assert_eq!(local_target(Some(bad)), "/", "{bad:?}");
        }
        assert_eq!(local_target(None), "/");
    }

    #[test]
    fn form_bodies_decode_plus_and_percent() {
        let f = form_fields(b"token=dw_ab%5F1&next=%2Fdoors%2FT+1").expect("form");
        assert_eq!(f[0], ("token".into(), "dw_ab_1".into()));
        assert_eq!(f[1], ("next".into(), "/doors/T 1".into()));
        assert!(form_fields(b"a=%zz").is_none());
        assert!(form_fields(b"a=%e9").is_none(), "not UTF-8");
    }
}
