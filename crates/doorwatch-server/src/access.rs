//! Who may call what: every route names what it needs ([`Need`]); the [`guard`]
//! middleware finds the caller's token — `Authorization: Bearer dw_…`, or the session
//! cookie of the dashboard's login — and answers 401 (no or bad credentials) or 403
//! (wrong scope; a cookie-authenticated write without its CSRF header) before the
//! handler runs. The caller reaches the handler as a [`Principal`] request extension;
//! every use of a token is logged with its name.
//!
//! Sessions (the dashboard): `POST /login` trades a token that has the `read` scope for
//! a random session id in an `HttpOnly`, `SameSite=Strict` cookie (`Secure` under TLS),
//! valid for [`SESSION_MS`] and only while its token is not revoked. A second cookie,
//! readable by the pages' scripts, holds the session's CSRF token; a write made with the
//! session cookie must echo it in `X-CSRF-Token` (double submit: another site can make
//! the browser send the cookie — not with `SameSite=Strict` — but cannot read it).

use crate::api::ApiError;
use crate::auth::{Principal, Scope, Secret, constant_time_eq, hex};
use crate::logsafe::log_safe;
use crate::service::Service;
use crate::store::TokenRecord;
use axum::extract::{Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Redirect, Response};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How long the service trusts a token it has looked up before it reads it again (a
/// revoked token stops working within this time), ms.
pub const TOKEN_CACHE_MS: i64 = 2_000;
/// How long a dashboard session lasts, ms (12 h).
pub const SESSION_MS: i64 = 12 * 3_600_000;
/// Most sessions kept (the oldest are dropped beyond this).
pub const MAX_SESSIONS: usize = 10_000;
/// Most tokens kept in the lookup cache.
const MAX_CACHED: usize = 10_000;
/// The session cookie.
pub const SESSION_COOKIE: &str = "dw_session";
/// The CSRF cookie (readable by the pages' scripts).
pub const CSRF_COOKIE: &str = "dw_csrf";
/// The header a cookie-authenticated write carries the CSRF token in.
pub const CSRF_HEADER: &str = "x-csrf-token";

/// Who a route answers: the API (JSON errors, 401) or a person at the dashboard
/// (without a session: sent to the sign-in page).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Audience {
    /// `/api/v1/…`.
    Api,
    /// The dashboard's pages.
    Page,
}

/// What a route needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Need {
    /// Nothing (`/health` says only `ok` then, the OpenAPI description, the login page).
    Public,
    /// A token (or session) with this scope.
    Scope(Scope),
}

impl Need {
    /// The name used in `openapi.json` (`x-scope`): `public` or the scope.
    pub fn as_str(self) -> &'static str {
        match self {
            Need::Public => "public",
            Need::Scope(s) => s.as_str(),
        }
    }
}

/// A looked-up token: when, its record, its secret's hash.
type Cached = (Instant, TokenRecord, Vec<u8>);

struct Session {
    token_id: String,
    csrf: String,
    expires: Instant,
}

/// The service's view of tokens and sessions.
pub struct Access {
    /// Whether authentication is on (`serve --no-auth` turns it off on loopback).
    pub enabled: bool,
    /// Whether the service is served over TLS (the cookies get `Secure`).
    pub secure: bool,
    cache: Mutex<HashMap<String, Cached>>,
    sessions: Mutex<HashMap<String, Session>>,
}

/// Why a request is refused.
enum Refusal {
    /// No credentials.
    Missing,
    /// Credentials that are not a valid token or session.
    Bad(&'static str),
    /// Valid, but not allowed.
    Forbidden(String),
    /// The store could not be read.
    Store(crate::store::StoreError),
}

impl Access {
    /// Authentication on or off.
    pub fn new(enabled: bool, secure: bool) -> Access {
        Access {
            enabled,
            secure,
            cache: Mutex::new(HashMap::new()),
            sessions: Mutex::new(HashMap::new()),
        }
    }

    /// The token record of `text` if it is a valid token in force.
    fn check_token(&self, store: &crate::store::Store, text: &str) -> Result<TokenRecord, Refusal> {
        let secret = Secret::parse(text).ok_or(Refusal::Bad("not a doorwatch token"))?;
        let rec = self.lookup(store, &secret.id)?;
        let (rec, hash) = rec.ok_or(Refusal::Bad("unknown token"))?;
        if !secret.verify(&hash) {
            return Err(Refusal::Bad("unknown token"));
        }
        if rec.revoked_at.is_some() {
            return Err(Refusal::Bad("revoked token"));
        }
        Ok(rec)
    }

    /// The token with this id, from the cache if fresh.
    fn lookup(
        &self,
        store: &crate::store::Store,
        id: &str,
    ) -> Result<Option<(TokenRecord, Vec<u8>)>, Refusal> {
        let fresh = Duration::from_millis(TOKEN_CACHE_MS as u64);
        {
            let cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
            if let Some((at, rec, hash)) = cache.get(id)
                && at.elapsed() < fresh
            {
                return Ok(Some((rec.clone(), hash.clone())));
            }
        }
        let found = store.token(id).map_err(Refusal::Store)?;
        if let Some((rec, hash)) = &found {
            let mut cache = self.cache.lock().unwrap_or_else(|p| p.into_inner());
            if cache.len() >= MAX_CACHED {
                cache.clear();
            }
            cache.insert(id.to_string(), (Instant::now(), rec.clone(), hash.clone()));
        }
        Ok(found)
    }

    /// Starts a session for a token that may read; returns the session id and its CSRF token.
    fn open_session(&self, rec: &TokenRecord) -> Result<(String, String), ApiError> {
        let id = random_hex()?;
        let csrf = random_hex()?;
        let mut sessions = self.sessions.lock().unwrap_or_else(|p| p.into_inner());
        let now = Instant::now();
        sessions.retain(|_, s| s.expires > now);
        if sessions.len() >= MAX_SESSIONS
            && let Some(oldest) = sessions
                .iter()
                .min_by_key(|(_, s)| s.expires)
                .map(|(k, _)| k.clone())
        {
            sessions.remove(&oldest);
        }
        sessions.insert(
            id.clone(),
            Session {
                token_id: rec.token_id.clone(),
                csrf: csrf.clone(),
                expires: now + Duration::from_millis(SESSION_MS as u64),
            },
        );
        Ok((id, csrf))
    }

    fn close_session(&self, id: &str) {
        let mut sessions = self.sessions.lock().unwrap_or_else(|p| p.into_inner());
        sessions.remove(id);
    }

    /// The session's token id and CSRF token, if the session is live.
    fn session(&self, id: &str) -> Option<(String, String)> {
        let sessions = self.sessions.lock().unwrap_or_else(|p| p.into_inner());
        sessions
            .get(id)
            .filter(|s| s.expires > Instant::now())
            .map(|s| (s.token_id.clone(), s.csrf.clone()))
    }

    /// Who is calling, from the request's headers (`Ok(None)`: no credentials).
    fn caller(
        &self,
        store: &crate::store::Store,
        method: &Method,
        headers: &HeaderMap,
    ) -> Result<Option<Principal>, Refusal> {
        if let Some(v) = headers.get(header::AUTHORIZATION) {
            let v = v
                .to_str()
                .map_err(|_| Refusal::Bad("unreadable Authorization"))?;
            let (kind, token) = v.split_once(' ').unwrap_or((v, ""));
            if !kind.eq_ignore_ascii_case("bearer") {
                return Err(Refusal::Bad("expected `Authorization: Bearer dw_…`"));
            }
            return self
                .check_token(store, token.trim())
                .map(|r| Some(r.principal()));
        }
        let Some(sid) = cookie(headers, SESSION_COOKIE) else {
            return Ok(None);
        };
        let (token_id, csrf) = self.session(sid).ok_or(Refusal::Bad("session expired"))?;
        let (rec, _) = self
            .lookup(store, &token_id)?
            .ok_or(Refusal::Bad("session's token is gone"))?;
        if rec.revoked_at.is_some() {
            self.close_session(sid);
            return Err(Refusal::Bad("session's token is revoked"));
        }
        let safe = matches!(*method, Method::GET | Method::HEAD | Method::OPTIONS);
        if !safe {
            let sent = headers
                .get(CSRF_HEADER)
                .and_then(|v| v.to_str().ok())
                .unwrap_or("");
            if !constant_time_eq(sent.as_bytes(), csrf.as_bytes()) {
                return Err(Refusal::Forbidden(format!(
                    "a write with the session cookie needs the `{CSRF_HEADER}` header (the `{CSRF_COOKIE}` cookie's value)"
                )));
            }
        }
        Ok(Some(rec.principal()))
    }
}

fn random_hex() -> Result<String, ApiError> {
    let mut b = [0u8; 32];
    getrandom::fill(&mut b).map_err(|e| ApiError::internal(format!("no random bytes: {e}")))?;
    Ok(hex(&b))
}

/// The value of cookie `name`, if sent.
pub fn cookie<'a>(headers: &'a HeaderMap, name: &str) -> Option<&'a str> {
    headers
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|v| v.to_str().ok())
        .flat_map(|v| v.split(';'))
        .filter_map(|kv| kv.trim().split_once('='))
        .find(|(k, _)| *k == name)
        .map(|(_, v)| v)
}

/// The middleware of one route: refuses what `need` does not allow, else passes the
/// caller on as a [`Principal`] extension (none on a public route without credentials;
/// bad credentials on a public route are ignored there).
pub async fn guard(
    State((service, need, audience)): State<(Arc<Service>, Need, Audience)>,
    mut req: Request,
    next: Next,
) -> Response {
    let access = &service.access;
    if !access.enabled {
        req.extensions_mut().insert(Principal::anyone());
        return next.run(req).await;
    }
    let svc = service.clone();
    let method = req.method().clone();
    let headers = req.headers().clone();
    let caller =
        tokio::task::spawn_blocking(move || svc.access.caller(&svc.store, &method, &headers))
            .await
            .unwrap_or_else(|e| {
                Err(Refusal::Bad(if e.is_panic() {
                    "panic"
                } else {
                    "cancelled"
                }))
            });
    let path = log_safe(req.uri().path()).into_owned();
    let refusal = match (caller, need) {
        (Ok(Some(p)), Need::Scope(s)) if !p.scopes.has(s) => Refusal::Forbidden(format!(
            "token `{}` has the scopes [{}]; this route needs `{s}`",
            p.name, p.scopes
        )),
        (Ok(Some(p)), _) => {
            tracing::info!(token = %p.name, method = %req.method(), %path, "authorized");
            req.extensions_mut().insert(p);
            return next.run(req).await;
        }
        (Ok(None) | Err(_), Need::Public) => return next.run(req).await,
        (Ok(None), Need::Scope(_)) => Refusal::Missing,
        (Err(r), _) => r,
    };
    match refusal {
        Refusal::Missing | Refusal::Bad(_) if audience == Audience::Page => {
            let target = req
                .uri()
                .path_and_query()
                .map(|p| p.as_str())
                .unwrap_or("/");
            Redirect::to(&format!("/login?next={}", crate::dashboard::enc(target))).into_response()
        }
        Refusal::Missing => unauthorized(
            "this route needs a token: `Authorization: Bearer dw_…` (see `doorwatch token create`)",
        ),
        Refusal::Bad(why) => {
            tracing::warn!(method = %req.method(), %path, why, "refused credentials");
            unauthorized(&format!("{why}: the credentials are not accepted"))
        }
        Refusal::Forbidden(why) => {
            tracing::warn!(method = %req.method(), %path, why = %log_safe(&why), "forbidden");
            ApiError::new(StatusCode::FORBIDDEN, "forbidden", why).into_response()
        }
        Refusal::Store(e) => ApiError::from(e).into_response(),
    }
}

fn unauthorized(message: &str) -> Response {
    let mut r = ApiError::new(StatusCode::UNAUTHORIZED, "unauthorized", message).into_response();
    r.headers_mut().insert(
        header::WWW_AUTHENTICATE,
        HeaderValue::from_static("Bearer realm=\"doorwatch\""),
    );
    r
}

/// Signs a token in: checks it (it must have the `read` scope) and returns the cookies
/// of a new session. `Err` carries the message for the login page.
pub fn login(service: &Service, token: &str) -> Result<Vec<HeaderValue>, String> {
    let rec = match service.access.check_token(&service.store, token.trim()) {
        Ok(r) => r,
        Err(Refusal::Store(e)) => {
            return Err(format!(
                "the database failed: {}",
                ApiError::from(e).message
            ));
        }
        Err(_) => return Err("this token is not accepted".into()),
    };
    if !rec.scopes.has(Scope::Read) {
        return Err(format!(
            "token `{}` cannot read (scopes [{}]); the dashboard needs `read`",
            rec.name, rec.scopes
        ));
    }
    let (sid, csrf) = service.access.open_session(&rec).map_err(|e| e.message)?;
    tracing::info!(token = %rec.name, "dashboard login");
    let secure = if service.access.secure {
        "; Secure"
    } else {
        ""
    };
    let max_age = SESSION_MS / 1000;
    let cookies = [
        format!(
            "{SESSION_COOKIE}={sid}; Path=/; HttpOnly; SameSite=Strict; Max-Age={max_age}{secure}"
        ),
        format!("{CSRF_COOKIE}={csrf}; Path=/; SameSite=Strict; Max-Age={max_age}{secure}"),
    ];
    cookies
        .iter()
        .map(|c| HeaderValue::from_str(c).map_err(|e| e.to_string()))
        .collect()
}

/// Ends the session the request carries; returns the cookies that clear it.
pub fn logout(service: &Service, headers: &HeaderMap) -> Vec<HeaderValue> {
    if let Some(sid) = cookie(headers, SESSION_COOKIE) {
        service.access.close_session(sid);
    }
    [SESSION_COOKIE, CSRF_COOKIE]
        .iter()
        .filter_map(|n| {
            HeaderValue::from_str(&format!("{n}=; Path=/; SameSite=Strict; Max-Age=0")).ok()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cookies_are_found_among_several_headers_and_pairs() {
        let mut h = HeaderMap::new();
        h.append(
            header::COOKIE,
            HeaderValue::from_static("a=1; dw_session=abc"),
        );
        h.append(header::COOKIE, HeaderValue::from_static("dw_csrf=xyz"));
        assert_eq!(cookie(&h, SESSION_COOKIE), Some("abc"));
        assert_eq!(cookie(&h, CSRF_COOKIE), Some("xyz"));
        assert_eq!(cookie(&h, "b"), None);
    }
}
