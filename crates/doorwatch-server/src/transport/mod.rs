//! The service's transport: our own accept loop over hyper's HTTP/1 server (instead of
//! `axum::serve`), with
//! - TLS (rustls, ring provider; PEM certificate chain and key files), the handshake
//!   under the header timeout;
//! - hyper's header read timeout (also the keep-alive wait for the next request);
//! - an idle timeout (no byte moved either way while no request is being handled);
//! - a connection cap (over it a new connection is closed at once, and counted);
//! - graceful shutdown: no new connections, in-flight requests finish.
//!
//! The request-level limits (concurrent POSTs, body and request timeouts) are in
//! [`limits`]; the TLS files are read by [`tls`].

pub mod limits;
pub mod tls;

pub use limits::{Limits, with_limits};

use crate::service::{ServerError, Service};
use axum::Router;
use hyper_util::rt::{TokioIo, TokioTimer};
use serde::{Deserialize, Serialize};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::sync::{Semaphore, watch};

/// Largest request head (request line and headers), bytes; a larger one is answered 431.
/// (hyper's read buffer of a connection, ≈400 KiB at most, is left at its default: a
/// 64 KiB buffer made the bodies in flight take 45 % more memory, 379 against 262 MiB
/// in the storm test.)
pub const MAX_HEAD_BYTES: usize = 64 << 10;

/// The PEM files of the service's certificate.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TlsFiles {
    /// The certificate chain, PEM (the service's certificate first, then intermediates).
    pub cert: PathBuf,
    /// The private key, PEM (PKCS#8, PKCS#1 or SEC1).
    pub key: PathBuf,
}

/// Transport settings: TLS, timeouts, connection and concurrency limits.
///
/// Memory held by request bodies is bounded by `max_in_flight × max_body_bytes` (only
/// that many POST bodies are read at once; the others are answered 503 at once).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TransportConfig {
    /// Serve HTTPS with this certificate. None: plain HTTP (loopback only, unless
    /// `insecure_http`).
    pub tls: Option<TlsFiles>,
    /// Allow plain HTTP on a non-loopback address (behind a TLS-terminating proxy).
    pub insecure_http: bool,
    /// Time to receive a request's headers (also the TLS handshake, and the wait for the
    /// next request on a kept-alive connection), ms; then the connection is closed.
    pub header_timeout_ms: u64,
    /// Time to receive a whole request body, from the end of its headers, ms; then 408.
    pub body_timeout_ms: u64,
    /// Time to answer a request, from the end of its headers, ms; then 503 with
    /// `Retry-After` (code `timeout`).
    pub request_timeout_ms: u64,
    /// A connection on which no byte moved for this long while no request was being
    /// handled (e.g. a client that does not read its answer) is closed, ms.
    pub idle_timeout_ms: u64,
    /// Most open connections; a new one over the cap is closed at once.
    pub max_connections: usize,
    /// Most POST requests being read or processed at once; more are answered 503 with
    /// `Retry-After` (code `busy`).
    pub max_in_flight: usize,
    /// Most writes waiting for the store's writer; more are answered 503 (`busy`).
    pub writer_queue: usize,
}

impl Default for TransportConfig {
    fn default() -> Self {
        TransportConfig {
            tls: None,
            insecure_http: false,
            header_timeout_ms: 5_000,
            body_timeout_ms: 30_000,
            request_timeout_ms: 60_000,
            idle_timeout_ms: 60_000,
            max_connections: 1024,
            max_in_flight: 16,
            writer_queue: 1024,
        }
    }
}

impl TransportConfig {
    /// Validates the settings for a service listening on `listen`.
    pub fn check(&self, listen: SocketAddr) -> Result<(), ServerError> {
        let bad = |field, message: String| Err(ServerError::Config { field, message });
        for (field, ms) in [
            ("transport.header_timeout_ms", self.header_timeout_ms),
            ("transport.body_timeout_ms", self.body_timeout_ms),
            ("transport.request_timeout_ms", self.request_timeout_ms),
            ("transport.idle_timeout_ms", self.idle_timeout_ms),
        ] {
            if !(10..=3_600_000).contains(&ms) {
                return bad(field, format!("{ms} ms is outside 10 ms – 1 h"));
            }
        }
        if self.body_timeout_ms > self.request_timeout_ms {
            return bad(
                "transport.body_timeout_ms",
                format!(
                    "{} ms is longer than the request timeout ({} ms), which would cut it",
                    self.body_timeout_ms, self.request_timeout_ms
                ),
            );
        }
        if !(1..=1_000_000).contains(&self.max_connections) {
            return bad(
                "transport.max_connections",
                format!("{} is outside 1–1000000", self.max_connections),
            );
        }
        if !(1..=Semaphore::MAX_PERMITS.min(100_000)).contains(&self.max_in_flight) {
            return bad(
                "transport.max_in_flight",
                format!("{} is outside 1–100000", self.max_in_flight),
            );
        }
        if !(1..=1_000_000).contains(&self.writer_queue) {
            return bad(
                "transport.writer_queue",
                format!("{} is outside 1–1000000", self.writer_queue),
            );
        }
        if let Some(t) = &self.tls {
            for (field, p) in [
                ("transport.tls.cert", &t.cert),
                ("transport.tls.key", &t.key),
            ] {
                if p.as_os_str().is_empty() {
                    return bad(field, "empty path".into());
                }
            }
        } else if !listen.ip().is_loopback() && !self.insecure_http {
            return bad(
                "listen",
                format!(
                    "plain HTTP on {listen}, a non-loopback address, would send operations and \
                     tokens unencrypted: give a certificate (--tls-cert FILE --tls-key FILE), \
                     listen on 127.0.0.1 behind a TLS proxy, or allow it with --insecure-http"
                ),
            );
        }
        Ok(())
    }

    fn ms(ms: u64) -> Duration {
        Duration::from_millis(ms)
    }
}

/// Serves `app` on `listener` until `stop` turns true, then stops accepting, lets every
/// connection finish its request in flight and returns once all are closed.
pub(crate) async fn serve(
    listener: tokio::net::TcpListener,
    app: Router,
    service: Arc<Service>,
    tls: Option<tokio_rustls::TlsAcceptor>,
    stop: watch::Receiver<bool>,
) {
    let cfg = &service.config.transport;
    let max = cfg.max_connections;
    let conns = Arc::new(Semaphore::new(max));
    let mut http = hyper::server::conn::http1::Builder::new();
    http.timer(TokioTimer::new())
        .header_read_timeout(Some(TransportConfig::ms(cfg.header_timeout_ms)))
        .max_header_size(MAX_HEAD_BYTES)
        .keep_alive(true);
    let handshake = TransportConfig::ms(cfg.header_timeout_ms);
    let idle = TransportConfig::ms(cfg.idle_timeout_ms);
    let mut stopped = stop.clone();
    loop {
        let (stream, _peer) = tokio::select! {
            r = listener.accept() => match r {
                Ok(x) => x,
                Err(e) => {
                    // Out of file descriptors and the like: wait, do not spin or exit.
                    tracing::warn!(error = %e, "accept failed");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
            _ = stopped.wait_for(|s| *s) => break,
        };
        let Ok(permit) = conns.clone().try_acquire_owned() else {
            service
                .limits
                .connections_refused
                .fetch_add(1, Ordering::Relaxed);
            drop(stream);
            continue;
        };
        let _ = stream.set_nodelay(true);
        let conn = Connection {
            http: http.clone(),
            app: app.clone(),
            service: service.clone(),
            idle,
            stop: stop.clone(),
        };
        let tls = tls.clone();
        tokio::spawn(async move {
            let activity = Arc::new(Activity::new());
            let stream = Watched {
                inner: stream,
                activity: activity.clone(),
            };
            match tls {
                Some(acceptor) => {
                    match tokio::time::timeout(handshake, acceptor.accept(stream)).await {
                        Ok(Ok(s)) => conn.drive(TokioIo::new(s), activity).await,
                        Ok(Err(e)) => {
                            conn.service
                                .limits
                                .tls_failed
                                .fetch_add(1, Ordering::Relaxed);
                            tracing::debug!(error = %e, "TLS handshake failed");
                        }
                        Err(_) => {
                            conn.service
                                .limits
                                .tls_failed
                                .fetch_add(1, Ordering::Relaxed);
                            tracing::debug!("TLS handshake timed out");
                        }
                    }
                }
                None => conn.drive(TokioIo::new(stream), activity).await,
            }
            drop(permit);
        });
    }
    drop(listener);
    // Every connection holds a permit until it is closed.
    let all = u32::try_from(max).unwrap_or(u32::MAX);
    let _ = conns.acquire_many(all).await;
}

/// One accepted connection's settings.
struct Connection {
    http: hyper::server::conn::http1::Builder,
    app: Router,
    service: Arc<Service>,
    idle: Duration,
    stop: watch::Receiver<bool>,
}

impl Connection {
    async fn drive<I>(mut self, io: I, activity: Arc<Activity>)
    where
        I: hyper::rt::Read + hyper::rt::Write + Unpin + Send + 'static,
    {
        let app = self.app.clone();
        let act = activity.clone();
        let svc = hyper::service::service_fn(move |req: hyper::Request<hyper::body::Incoming>| {
            let busy = Busy::new(act.clone());
            let mut app = app.clone();
            async move {
                let _busy = busy;
                tower_service::Service::call(&mut app, req).await
            }
        });
        let conn = self.http.serve_connection(io, svc);
        tokio::pin!(conn);
        let mut stopping = false;
        loop {
            tokio::select! {
                r = conn.as_mut() => {
                    if let Err(e) = r {
                        tracing::debug!(error = %e, "connection ended with an error");
                    }
                    return;
                }
                _ = self.stop.wait_for(|s| *s), if !stopping => {
                    conn.as_mut().graceful_shutdown();
                    stopping = true;
                }
                _ = activity.idle_for(self.idle) => {
                    self.service.limits.idle_closed.fetch_add(1, Ordering::Relaxed);
                    tracing::debug!("idle connection closed");
                    return;
                }
            }
        }
    }
}

/// When a connection last moved a byte, and how many requests it is handling.
struct Activity {
    base: Instant,
    last_ms: AtomicU64,
    busy: AtomicUsize,
}

impl Activity {
    fn new() -> Activity {
        Activity {
            base: Instant::now(),
            last_ms: AtomicU64::new(0),
            busy: AtomicUsize::new(0),
        }
    }

    fn now_ms(&self) -> u64 {
        u64::try_from(self.base.elapsed().as_millis()).unwrap_or(u64::MAX)
    }

    fn touch(&self) {
        self.last_ms.store(self.now_ms(), Ordering::Relaxed);
    }

    /// Resolves once no byte moved for `idle` while no request was being handled.
    async fn idle_for(&self, idle: Duration) {
        let idle_ms = u64::try_from(idle.as_millis()).unwrap_or(u64::MAX);
        loop {
            let since = self
                .now_ms()
                .saturating_sub(self.last_ms.load(Ordering::Relaxed));
            let wait = if self.busy.load(Ordering::Relaxed) > 0 {
                idle_ms
            } else if since >= idle_ms {
                return;
            } else {
                idle_ms - since
            };
            tokio::time::sleep(Duration::from_millis(wait.max(1))).await;
        }
    }
}

/// Marks a request as being handled while alive.
struct Busy(Arc<Activity>);

impl Busy {
    fn new(a: Arc<Activity>) -> Busy {
        a.busy.fetch_add(1, Ordering::Relaxed);
        Busy(a)
    }
}

impl Drop for Busy {
    fn drop(&mut self) {
        self.0.busy.fetch_sub(1, Ordering::Relaxed);
        self.0.touch();
    }
}

/// A stream that records when bytes move.
struct Watched<S> {
    inner: S,
    activity: Arc<Activity>,
}

impl<S: AsyncRead + Unpin> AsyncRead for Watched<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        let before = buf.filled().len();
        let r = Pin::new(&mut self.inner).poll_read(cx, buf);
        if buf.filled().len() > before {
            self.activity.touch();
        }
        r
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Watched<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write(cx, buf);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        r
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[std::io::IoSlice<'_>],
    ) -> Poll<std::io::Result<usize>> {
        let r = Pin::new(&mut self.inner).poll_write_vectored(cx, bufs);
        if matches!(r, Poll::Ready(Ok(n)) if n > 0) {
            self.activity.touch();
        }
        r
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}
