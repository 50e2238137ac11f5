//! The HTTP API under `/api/v1` (JSON), described by `openapi.json`.

use crate::auth::{Principal, Scope};
use crate::logsafe::log_safe;
use crate::service::{IngestError, Service};
use crate::store::{OpsQuery, Origin, StoreError};
use crate::time::{format_rfc3339_ms, now_ms, parse_time_ms};
use axum::body::{Body, Bytes};
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde::Serialize;
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// The OpenAPI 3 description of the API, served at `/api/v1/openapi.json`.
pub const OPENAPI_JSON: &str = include_str!("openapi.json");

/// An error answer: `{"status": 400, "code": "bad_json", "message": "..."}`.
#[derive(Debug, Clone, Serialize)]
pub struct ApiError {
    /// HTTP status.
    pub status: u16,
    /// Machine-readable code.
    pub code: &'static str,
    /// What is wrong, for people.
    pub message: String,
}

impl ApiError {
    /// Builds an error.
    pub fn new(status: StatusCode, code: &'static str, message: impl Into<String>) -> Self {
        ApiError {
            status: status.as_u16(),
            code,
            message: message.into(),
        }
    }
    pub(crate) fn not_found(message: impl Into<String>) -> Self {
        Self::new(StatusCode::NOT_FOUND, "not_found", message)
    }
    pub(crate) fn bad_query(message: impl Into<String>) -> Self {
        Self::new(StatusCode::BAD_REQUEST, "bad_query", message)
    }
    /// 422: the body is JSON but its content is not acceptable.
    pub(crate) fn invalid(message: impl Into<String>) -> Self {
        Self::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid", message)
    }
    pub(crate) fn internal(message: impl Into<String>) -> Self {
        Self::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", message)
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let status = StatusCode::from_u16(self.status).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
        let mut r = (status, Json(self)).into_response();
        if status == StatusCode::SERVICE_UNAVAILABLE {
            // Every 503 is temporary (busy, timeout, store failure, stopping).
            r.headers_mut()
                .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        }
        r
    }
}

impl From<StoreError> for ApiError {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::Conflict { .. } => {
                ApiError::new(StatusCode::CONFLICT, "conflict", e.to_string())
            }
            StoreError::NotFound { .. } => ApiError::not_found(e.to_string()),
            StoreError::Transition { .. } => {
                ApiError::new(StatusCode::CONFLICT, "illegal_transition", e.to_string())
            }
            StoreError::Busy { .. } => {
                ApiError::new(StatusCode::SERVICE_UNAVAILABLE, "busy", e.to_string())
            }
            StoreError::WriterGone => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "unavailable",
                e.to_string(),
            ),
            // The details (which name the database file) go to the log only.
            other => {
                tracing::error!(error = %log_safe(&other.to_string()), "store error");
                ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "store_error",
                    "the database failed; nothing was stored (see the service log); retry later",
                )
            }
        }
    }
}

impl From<IngestError> for ApiError {
    fn from(e: IngestError) -> Self {
        use crate::payload::PayloadError as P;
        match e {
            IngestError::Payload(p) => {
                let status = match p {
                    P::TooLarge { .. } => StatusCode::PAYLOAD_TOO_LARGE,
                    P::Invalid { .. } => StatusCode::UNPROCESSABLE_ENTITY,
                    P::Empty | P::Json { .. } | P::Cbor { .. } => StatusCode::BAD_REQUEST,
                };
                ApiError::new(status, p.code(), p.to_string())
            }
            IngestError::Store(s) => s.into(),
            IngestError::Internal(m) => {
                ApiError::new(StatusCode::INTERNAL_SERVER_ERROR, "internal", m)
            }
            e @ IngestError::Forbidden { .. } => {
                ApiError::new(StatusCode::FORBIDDEN, "forbidden", e.to_string())
            }
            e @ IngestError::DoorMismatch { .. } => {
                ApiError::new(StatusCode::FORBIDDEN, "door_mismatch", e.to_string())
            }
        }
    }
}

pub(crate) type ApiResult<T> = Result<T, ApiError>;
pub(crate) type AppState = State<Arc<Service>>;

/// 413: a body over `limit` bytes (`size`: its size, or a bound); `hint` names the flag.
fn too_large(size: &str, limit: usize, hint: &str) -> ApiError {
    ApiError::new(
        StatusCode::PAYLOAD_TOO_LARGE,
        "too_large",
        format!("the body has {size} bytes, more than the limit of {limit} bytes{hint}"),
    )
}

/// Reads a body of at most `limit` bytes: 413 beyond it, 408 past the body timeout,
/// 400 when the connection fails mid-body. The one body reader of the API's routes.
pub(crate) async fn read_body(body: Body, limit: usize, hint: &str) -> ApiResult<Bytes> {
    axum::body::to_bytes(body, limit).await.map_err(|e| {
        if let Some(timeout) = crate::transport::limits::body_timeout(&e) {
            return timeout;
        }
        let inner = e.into_inner();
        if inner.is::<http_body_util::LengthLimitError>() {
            too_large(&format!("more than {limit}"), limit, hint)
        } else {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                "bad_body",
                format!("could not read the body: {inner}"),
            )
        }
    })
}

/// Reads a small JSON body: `Content-Type: application/json` (415 otherwise), at most
/// `limit` bytes (413), JSON of the expected shape (400 otherwise).
pub(crate) async fn read_json<T: serde::de::DeserializeOwned>(
    headers: &HeaderMap,
    body: Body,
    limit: usize,
) -> ApiResult<T> {
    require_json(headers)?;
    let bytes = read_body(body, limit, "").await?;
    let bytes: &[u8] = if bytes.iter().all(u8::is_ascii_whitespace) {
        b"{}"
    } else {
        &bytes
    };
    serde_json::from_slice(bytes).map_err(|e| {
        ApiError::new(
            StatusCode::BAD_REQUEST,
            "bad_json",
            format!("the body is not the expected JSON: {e}"),
        )
    })
}

/// Runs a blocking store read off the async workers.
pub(crate) async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> Result<T, StoreError> + Send + 'static,
) -> ApiResult<T> {
    match tokio::task::spawn_blocking(f).await {
        Ok(r) => r.map_err(ApiError::from),
        Err(e) => Err(ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            e.to_string(),
        )),
    }
}

/// The query parameters given, checked against the ones a route knows.
pub(crate) struct Params(Vec<(String, String)>);

impl Params {
    pub(crate) fn new(q: Vec<(String, String)>, known: &[&str]) -> ApiResult<Params> {
        for (k, _) in &q {
            if !known.contains(&k.as_str()) {
                return Err(ApiError::bad_query(format!(
                    "unknown query parameter `{k}`; this route takes {}",
                    if known.is_empty() {
                        "none".to_string()
                    } else {
                        known.join(", ")
                    }
                )));
            }
        }
        for k in known {
            if q.iter().filter(|(n, _)| n == k).count() > 1 {
                return Err(ApiError::bad_query(format!(
                    "query parameter `{k}` given twice"
                )));
            }
        }
        Ok(Params(q))
    }
    pub(crate) fn get(&self, k: &str) -> Option<&str> {
        self.0.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str())
    }
    pub(crate) fn time(&self, k: &str) -> ApiResult<Option<i64>> {
        self.get(k)
            .map(|v| parse_time_ms(v).map_err(|m| ApiError::bad_query(format!("`{k}`: {m}"))))
            .transpose()
    }
    pub(crate) fn int(&self, k: &str, min: i64, max: i64) -> ApiResult<Option<i64>> {
        self.get(k)
            .map(|v| match v.parse::<i64>() {
                Ok(n) if (min..=max).contains(&n) => Ok(n),
                _ => Err(ApiError::bad_query(format!(
                    "`{k}={v}`: expected an integer from {min} to {max}"
                ))),
            })
            .transpose()
    }
    fn flag(&self, k: &str) -> ApiResult<bool> {
        match self.get(k) {
            None | Some("false") | Some("0") => Ok(false),
            Some("" | "true" | "1") => Ok(true),
            Some(v) => Err(ApiError::bad_query(format!(
                "`{k}={v}`: expected true or false"
            ))),
        }
    }
}

/// Largest `limit` of the list routes.
pub const MAX_LIMIT: i64 = 100_000;

/// `GET /api/v1/health`: without a token that may read, only `{"status": "ok"}` (no
/// paths, no broker addresses).
pub async fn health(
    State(s): AppState,
    caller: Option<Extension<Principal>>,
) -> ApiResult<Json<serde_json::Value>> {
    if !caller.is_some_and(|Extension(p)| p.scopes.has(Scope::Read)) {
        return Ok(Json(serde_json::json!({"status": "ok"})));
    }
    let st = s.clone();
    let totals = blocking(move || st.store.totals()).await?;
    let c = &s.counters;
    Ok(Json(serde_json::json!({
        "status": "ok",
        "version": env!("CARGO_PKG_VERSION"),
        "model": s.config.model,
        "db": s.store.path().display().to_string(),
        "schema_version": crate::store::MIGRATIONS.len(),
        "keep_samples": s.config.keep_samples,
        "max_body_bytes": s.config.max_body_bytes,
        "started_at": format_rfc3339_ms(s.started_ms),
        "uptime_s": (now_ms() - s.started_ms) as f64 / 1000.0,
        "last_seq": s.store.last_seq(),
        "totals": totals,
        "counters": {
            "stored": c.stored.load(Ordering::Relaxed),
            "duplicates": c.duplicates.load(Ordering::Relaxed),
            "rejected_http": c.rejected_http.load(Ordering::Relaxed),
            "rejected_mqtt": c.rejected_mqtt.load(Ordering::Relaxed),
            "mqtt_acked": c.mqtt_acked.load(Ordering::Relaxed),
            "rejected_nats": c.rejected_nats.load(Ordering::Relaxed),
            "nats_acked": c.nats_acked.load(Ordering::Relaxed),
            "store_errors": c.store_errors.load(Ordering::Relaxed),
            "commits": s.store.commits(),
        },
        "transport": s.limits.counters(),
        "mqtt": s.config.mqtt.as_ref().map(|m| serde_json::json!({
            "url": m.url,
            "subscription": m.subscription(),
            "connected": s.mqtt_connected.load(Ordering::Relaxed),
        })),
        "nats": s.config.nats.as_ref().map(|n| s.nats_status.json(n)),
    })))
}

/// `POST /api/v1/operations`.
pub async fn post_operation(
    State(s): AppState,
    Extension(caller): Extension<Principal>,
    headers: HeaderMap,
    body: Body,
) -> Response {
    match post_inner(&s, caller, &headers, body).await {
        Ok(r) => r,
        Err(e) => {
            s.counters.rejected_http.fetch_add(1, Ordering::Relaxed);
            tracing::info!(
                code = e.code,
                message = %log_safe(&e.message),
                "operation refused"
            );
            e.into_response()
        }
    }
}

/// Refuses a POST whose `Content-Type` is not `application/json` (parameters such as
/// `charset` allowed): 415. A web page can send `text/plain` across origins without a
/// preflight; it cannot send `application/json`.
pub(crate) fn require_json(headers: &HeaderMap) -> ApiResult<()> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    let media = ct.split(';').next().unwrap_or("").trim();
    if media.eq_ignore_ascii_case("application/json") {
        return Ok(());
    }
    Err(ApiError::new(
        StatusCode::UNSUPPORTED_MEDIA_TYPE,
        "unsupported_media_type",
        format!(
            "`Content-Type: {}`: expected `application/json`",
            if ct.is_empty() { "(none)" } else { ct }
        ),
    ))
}

/// The encoding of an operation's body: `Content-Type: application/json` or
/// `application/cbor` (parameters allowed); 415 otherwise.
fn operation_encoding(headers: &HeaderMap) -> ApiResult<crate::payload::Encoding> {
    let ct = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    crate::payload::Encoding::from_content_type(ct).ok_or_else(|| {
        ApiError::new(
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            "unsupported_media_type",
            format!(
                "`Content-Type: {}`: expected `application/json` or `application/cbor`",
                if ct.is_empty() { "(none)" } else { ct }
            ),
        )
    })
}

async fn post_inner(
    s: &Arc<Service>,
    caller: Principal,
    headers: &HeaderMap,
    body: Body,
) -> ApiResult<Response> {
    let encoding = operation_encoding(headers)?;
    let limit = s.config.max_body_bytes;
    let hint = " (see --max-body)";
    if let Some(len) = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok())
        && len > limit as u64
    {
        return Err(too_large(&len.to_string(), limit, hint));
    }
    let bytes = read_body(body, limit, hint).await?;
    let ing = s
        .ingest_encoded(bytes, encoding, Origin::Http, Some(caller), None)
        .await?;
    let status = if ing.duplicate {
        StatusCode::OK
    } else {
        StatusCode::CREATED
    };
    let location = format!(
        "/api/v1/operations/{}/{}",
        crate::dashboard::enc(&ing.diagnosis.door_id),
        crate::dashboard::enc(&ing.diagnosis.operation_id)
    );
    let mut resp = (status, Json(ing)).into_response();
    if let Ok(v) = HeaderValue::from_str(&location) {
        resp.headers_mut().insert(header::LOCATION, v);
    }
    Ok(resp)
}

/// `GET /api/v1/doors?after=&limit=`: doors by id, a page at a time.
pub async fn doors(
    State(s): AppState,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    let p = Params::new(q, &["after", "limit"])?;
    let limit = p.int("limit", 1, MAX_LIMIT)?.unwrap_or(DEFAULT_LIMIT) as usize;
    let after = p.get("after").map(str::to_string);
    let rows = blocking(move || s.store.doors_page(after.as_deref(), limit)).await?;
    Ok(Json(rows).into_response())
}

/// Default `limit` of the list routes.
pub const DEFAULT_LIMIT: i64 = 1000;

/// `GET /api/v1/doors/{door_id}/operations?since=&after_seq=&limit=&latest=`.
pub async fn door_operations(
    State(s): AppState,
    Path(door_id): Path<String>,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    let p = Params::new(q, &["since", "after_seq", "limit", "latest"])?;
    let query = OpsQuery {
        since_ms: p.time("since")?,
        after_seq: p.int("after_seq", 0, i64::MAX)?,
        limit: p.int("limit", 1, MAX_LIMIT)?.unwrap_or(DEFAULT_LIMIT) as usize,
        latest: p.flag("latest")?,
    };
    let id = door_id.clone();
    let st = s.clone();
    if !blocking(move || st.store.has_door(&id)).await? {
        return Err(ApiError::not_found(format!(
            "door `{door_id}` has no stored operations"
        )));
    }
    let rows = blocking(move || s.store.door_operations(&door_id, query)).await?;
    Ok(Json(rows).into_response())
}

/// `GET /api/v1/operations/{door_id}/{operation_id}?samples=`.
pub async fn operation(
    State(s): AppState,
    Path((door_id, operation_id)): Path<(String, String)>,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    let p = Params::new(q, &["samples"])?;
    let with_samples = p.get("samples").is_none() || p.flag("samples")?;
    let (d, o) = (door_id.clone(), operation_id.clone());
    match blocking(move || s.store.operation(&d, &o)).await? {
        Some(mut detail) => {
            if !with_samples {
                detail.samples = None;
            }
            Ok(Json(detail).into_response())
        }
        None => Err(ApiError::not_found(format!(
            "no operation `{operation_id}` stored for door `{door_id}`"
        ))),
    }
}

/// `GET /api/v1/tokens`: every token (no secrets), for admins.
pub async fn tokens(
    State(s): AppState,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    Params::new(q, &[])?;
    let rows = blocking(move || s.store.tokens()).await?;
    Ok(Json(rows).into_response())
}

/// Default `limit` of `GET /api/v1/rejected`.
pub const REJECTED_DEFAULT_LIMIT: i64 = 100;

/// Largest `limit` of `GET /api/v1/rejected`.
pub const REJECTED_MAX_LIMIT: i64 = 1000;

/// `GET /api/v1/rejected?limit=&after=`: dead letters, newest first.
pub async fn rejected(
    State(s): AppState,
    Query(q): Query<Vec<(String, String)>>,
) -> ApiResult<Response> {
    let p = Params::new(q, &["limit", "after"])?;
    let limit = p
        .int("limit", 1, REJECTED_MAX_LIMIT)?
        .unwrap_or(REJECTED_DEFAULT_LIMIT) as usize;
    let after = p.int("after", 1, i64::MAX)?;
    let rows = blocking(move || s.store.rejected(limit, after)).await?;
    Ok(Json(rows).into_response())
}

/// `GET /api/v1/openapi.json`.
pub async fn openapi() -> Response {
    ([(header::CONTENT_TYPE, "application/json")], OPENAPI_JSON).into_response()
}

/// 404 for unknown API paths.
pub async fn api_not_found(uri: axum::http::Uri) -> ApiError {
    ApiError::not_found(format!(
        "no route `{}`; see /api/v1/openapi.json for the routes",
        uri.path()
    ))
}

/// 405 for a known path with the wrong method.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> ApiError {
    ApiError::new(
        StatusCode::METHOD_NOT_ALLOWED,
        "method_not_allowed",
        format!(
            "`{method}` is not allowed on `{}`; see /api/v1/openapi.json",
            uri.path()
        ),
    )
}
