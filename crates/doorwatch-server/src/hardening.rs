//! What every answer carries and every request must pass, whatever its route: security
//! headers (a Content-Security-Policy that allows no inline script and no framing,
//! `nosniff`, no referrer to other sites) and, with `--allowed-host`, a check of the `Host` header
//! against DNS rebinding (a page of another site that resolves its own name to this
//! service's address cannot talk to it: its requests carry its own host name).

use crate::api::ApiError;
use crate::service::Service;
use axum::extract::{Request, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;

/// The Content-Security-Policy of every answer: scripts, styles and everything else
/// from this service only; no inline script, no plugins, no framing.
pub const CSP: &str = "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data:; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'";

/// The host part of a `Host` header value (`[::1]:8080` → `[::1]`, `a.b:80` → `a.b`),
/// lower-cased.
pub fn host_name(value: &str) -> String {
    let v = value.trim();
    let host = if v.starts_with('[') {
        v.split_once(']').map(|(h, _)| &v[..=h.len()]).unwrap_or(v)
    } else {
        v.rsplit_once(':').map(|(h, _)| h).unwrap_or(v)
    };
    host.to_ascii_lowercase()
}

/// Whether `host` (a `Host` header value) is allowed by `allowed` (empty: every host).
pub fn host_allowed(allowed: &[String], host: Option<&str>) -> bool {
    if allowed.is_empty() {
        return true;
    }
    let Some(h) = host.map(host_name) else {
        return false;
    };
    allowed.iter().any(|a| a.eq_ignore_ascii_case(&h))
}

/// The middleware of the whole router.
pub async fn harden(State(service): State<Arc<Service>>, req: Request, next: Next) -> Response {
    let host = req
        .headers()
        .get(header::HOST)
        .and_then(|v| v.to_str().ok());
    let mut resp = if host_allowed(&service.config.allowed_hosts, host) {
        next.run(req).await
    } else {
        ApiError::new(
            StatusCode::MISDIRECTED_REQUEST,
            "bad_host",
            "this service does not answer for that `Host` (see --allowed-host)",
        )
        .into_response()
    };
    let h = resp.headers_mut();
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(CSP),
    );
    h.insert(
        header::X_CONTENT_TYPE_OPTIONS,
        HeaderValue::from_static("nosniff"),
    );
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(
        header::REFERRER_POLICY,
        HeaderValue::from_static("same-origin"),
    );
    if service.access.secure {
        h.insert(
            header::STRICT_TRANSPORT_SECURITY,
            HeaderValue::from_static("max-age=31536000"),
        );
    }
    resp
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_names_lose_their_port_and_case() {
        assert_eq!(host_name("Door.Example:8080"), "door.example");
        assert_eq!(host_name("127.0.0.1"), "127.0.0.1");
        assert_eq!(host_name("[::1]:8080"), "[::1]");
        let allowed = vec!["door.example".to_string(), "127.0.0.1".to_string()];
        assert!(host_allowed(&allowed, Some("DOOR.example:443")));
        assert!(host_allowed(&allowed, Some("127.0.0.1:8080")));
        assert!(!host_allowed(&allowed, Some("evil.example")));
        assert!(!host_allowed(&allowed, None));
        assert!(host_allowed(&[], Some("anything")));
    }
}
