//! Request-level limits, applied to the whole router by [`with_limits`]:
//! - at most `max_in_flight` POST requests read or processed at once; one more is
//!   answered at once with 503, `Retry-After: 1`, code `busy`, and its body is read and
//!   dropped (GETs, `/health` among them, are not limited here);
//! - every request body must arrive within `body_timeout_ms` of the end of its headers
//!   ([`DeadlineBody`]; the handlers answer 408, code `body_timeout`);
//! - every answer must be ready within `request_timeout_ms` of the end of the headers;
//!   else 503, `Retry-After: 1`, code `timeout` (an operation whose commit was still
//!   under way may have been stored: a retry is answered as a duplicate).

use crate::api::ApiError;
use crate::service::Service;
use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::{Request, State};
use axum::http::{HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::task::{Context, Poll};
use std::time::Duration;
use tokio::sync::Semaphore;

/// The limits' state and counters (shown by `/health`).
#[derive(Debug)]
pub struct Limits {
    /// Permits for POST requests in flight.
    pub in_flight: Arc<Semaphore>,
    /// Requests answered 503 `busy` (concurrency limit or full writer queue).
    pub busy: AtomicU64,
    /// Requests answered 503 `timeout`.
    pub timeouts: AtomicU64,
    /// Bodies answered 408.
    pub body_timeouts: AtomicU64,
    /// Connections closed at once because `max_connections` were open.
    pub connections_refused: AtomicU64,
    /// Connections closed for idleness.
    pub idle_closed: AtomicU64,
    /// TLS handshakes that failed or timed out.
    pub tls_failed: AtomicU64,
}

impl Limits {
    /// Limits for `max_in_flight` concurrent POSTs.
    pub fn new(max_in_flight: usize) -> Limits {
        Limits {
            in_flight: Arc::new(Semaphore::new(max_in_flight)),
            busy: AtomicU64::new(0),
            timeouts: AtomicU64::new(0),
            body_timeouts: AtomicU64::new(0),
            connections_refused: AtomicU64::new(0),
            idle_closed: AtomicU64::new(0),
            tls_failed: AtomicU64::new(0),
        }
    }

    /// The counters as JSON.
    pub fn counters(&self) -> serde_json::Value {
        let l = |c: &AtomicU64| c.load(Ordering::Relaxed);
        serde_json::json!({
            "busy": l(&self.busy),
            "timeouts": l(&self.timeouts),
            "body_timeouts": l(&self.body_timeouts),
            "connections_refused": l(&self.connections_refused),
            "idle_closed": l(&self.idle_closed),
            "tls_failed": l(&self.tls_failed),
        })
    }
}

/// Applies the concurrency limit, the body deadline and the request timeout to every
/// route of `router`.
pub fn with_limits(router: Router, service: &Arc<Service>) -> Router {
    router.layer(axum::middleware::from_fn_with_state(service.clone(), limit))
}

/// A 503 answer with `Retry-After: 1` and `Connection: close`.
pub fn unavailable(code: &'static str, message: impl Into<String>) -> Response {
    let mut r = ApiError::new(StatusCode::SERVICE_UNAVAILABLE, code, message).into_response();
    r.headers_mut()
        .insert(header::CONNECTION, HeaderValue::from_static("close"));
    r
}

async fn limit(State(s): State<Arc<Service>>, req: Request, next: Next) -> Response {
    let t = &s.config.transport;
    let body_timeout = Duration::from_millis(t.body_timeout_ms);
    let request_timeout = Duration::from_millis(t.request_timeout_ms);
    let req = req.map(|b| Body::new(DeadlineBody::new(b, body_timeout)));
    let permit = if req.method() == Method::POST {
        match s.limits.in_flight.clone().try_acquire_owned() {
            Ok(p) => Some(p),
            Err(_) => {
                s.limits.busy.fetch_add(1, Ordering::Relaxed);
                // The answer goes out at once; the body is read and dropped frame by
                // frame (no memory kept, at most until the body deadline) so that a
                // client that sends its whole body before reading sees the 503 instead
                // of a broken pipe.
                let mut body = req.into_body();
                tokio::spawn(async move {
                    use http_body_util::BodyExt;
                    while let Some(Ok(_)) = body.frame().await {}
                });
                return ApiError::new(
                    StatusCode::SERVICE_UNAVAILABLE,
                    "busy",
                    format!(
                        "{} requests are already being processed (--max-in-flight); retry later",
                        t.max_in_flight
                    ),
                )
                .into_response();
            }
        }
    } else {
        None
    };
    let out = match tokio::time::timeout(request_timeout, next.run(req)).await {
        Ok(r) => r,
        Err(_) => {
            s.limits.timeouts.fetch_add(1, Ordering::Relaxed);
            unavailable(
                "timeout",
                format!(
                    "no answer within {} ms (--request-timeout); an operation may have been \
                     stored: retrying it is safe",
                    t.request_timeout_ms
                ),
            )
        }
    };
    if out.status() == StatusCode::REQUEST_TIMEOUT {
        s.limits.body_timeouts.fetch_add(1, Ordering::Relaxed);
    }
    drop(permit);
    out
}

/// The error a [`DeadlineBody`] ends with when its deadline passed.
#[derive(Debug, thiserror::Error)]
#[error("the body did not arrive within {0:?}")]
pub struct BodyTimeout(pub Duration);

/// A request body that fails with [`BodyTimeout`] if it is not complete by a deadline.
pub struct DeadlineBody {
    inner: Body,
    sleep: Pin<Box<tokio::time::Sleep>>,
    limit: Duration,
}

impl DeadlineBody {
    /// `inner`, due within `limit` from now.
    pub fn new(inner: Body, limit: Duration) -> DeadlineBody {
        DeadlineBody {
            inner,
            sleep: Box::pin(tokio::time::sleep(limit)),
            limit,
        }
    }
}

impl http_body::Body for DeadlineBody {
    type Data = Bytes;
    type Error = axum::BoxError;

    fn poll_frame(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
    ) -> Poll<Option<Result<http_body::Frame<Bytes>, Self::Error>>> {
        let this = &mut *self;
        match Pin::new(&mut this.inner).poll_frame(cx) {
            Poll::Ready(r) => Poll::Ready(r.map(|f| f.map_err(Into::into))),
            Poll::Pending => match this.sleep.as_mut().poll(cx) {
                Poll::Ready(()) => Poll::Ready(Some(Err(Box::new(BodyTimeout(this.limit))))),
                Poll::Pending => Poll::Pending,
            },
        }
    }

    fn is_end_stream(&self) -> bool {
        self.inner.is_end_stream()
    }

    fn size_hint(&self) -> http_body::SizeHint {
        self.inner.size_hint()
    }
}

/// The 408 answer if `e` (or an error it wraps) is a [`BodyTimeout`].
pub fn body_timeout(e: &(dyn std::error::Error + 'static)) -> Option<ApiError> {
    let mut cur = Some(e);
    while let Some(e) = cur {
        if let Some(BodyTimeout(limit)) = e.downcast_ref::<BodyTimeout>() {
            return Some(ApiError::new(
                StatusCode::REQUEST_TIMEOUT,
                "body_timeout",
                format!(
                    "the body did not arrive within {} ms (--body-timeout); send it faster",
                    limit.as_millis()
                ),
            ));
        }
        cur = e.source();
    }
    None
}
