//! The router and the [`Server`] handle: runs the service on its own tokio runtime
//! (so that callers — the CLI, tests — need no async code).

use crate::access::{self, Audience, Need};
use crate::auth::Scope;
use crate::service::{Engine, ServerError, Service, ServiceConfig};
use crate::{alarm_page, api, dashboard, hardening, login_page, maintain};
use axum::Router;
use axum::middleware::from_fn_with_state;
use axum::routing::{MethodRouter, get, post};
use std::net::SocketAddr;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// Every API route, `(method, path under /api/v1, what it needs)`. The router is built
/// from this table; the OpenAPI test checks it against `openapi.json` both ways (the
/// need is each operation's `x-scope`), and the security test calls every route with
/// every kind of token.
pub const API_ROUTES: &[(&str, &str, Need)] = &[
    ("GET", "/health", Need::Public),
    ("POST", "/operations", Need::Scope(Scope::Ingest)),
    (
        "GET",
        "/operations/{door_id}/{operation_id}",
        Need::Scope(Scope::Read),
    ),
    ("GET", "/doors", Need::Scope(Scope::Read)),
    ("GET", "/doors/{door_id}", Need::Scope(Scope::Read)),
    (
        "GET",
        "/doors/{door_id}/operations",
        Need::Scope(Scope::Read),
    ),
    ("GET", "/doors/{door_id}/events", Need::Scope(Scope::Read)),
    (
        "POST",
        "/doors/{door_id}/events",
        Need::Scope(Scope::Ingest),
    ),
    ("GET", "/alarms", Need::Scope(Scope::Read)),
    (
        "POST",
        "/alarms/{alarm_id}/acknowledge",
        Need::Scope(Scope::Maintain),
    ),
    (
        "POST",
        "/alarms/{alarm_id}/close",
        Need::Scope(Scope::Maintain),
    ),
    ("GET", "/export/labelled", Need::Scope(Scope::Read)),
    ("GET", "/tokens", Need::Scope(Scope::Admin)),
    ("GET", "/openapi.json", Need::Public),
    ("GET", "/rejected", Need::Scope(Scope::Read)),
];

/// The handler of one entry of [`API_ROUTES`].
pub fn api_handler(method: &str, path: &str) -> Option<MethodRouter<Arc<Service>>> {
    Some(match (method, path) {
        ("GET", "/health") => get(api::health),
        ("POST", "/operations") => post(api::post_operation),
        ("GET", "/operations/{door_id}/{operation_id}") => get(api::operation),
        ("GET", "/doors") => get(api::doors),
        ("GET", "/doors/{door_id}") => get(maintain::door),
        ("GET", "/doors/{door_id}/operations") => get(api::door_operations),
        ("GET", "/doors/{door_id}/events") => get(maintain::door_events),
        ("POST", "/doors/{door_id}/events") => post(maintain::post_event),
        ("GET", "/alarms") => get(maintain::alarms),
        ("POST", "/alarms/{alarm_id}/acknowledge") => post(maintain::acknowledge),
        ("POST", "/alarms/{alarm_id}/close") => post(maintain::close),
        ("GET", "/export/labelled") => get(maintain::export_labelled),
        ("GET", "/tokens") => get(api::tokens),
        ("GET", "/openapi.json") => get(api::openapi),
        ("GET", "/rejected") => get(api::rejected),
        _ => return None,
    })
}

/// `handler` behind the [`access::guard`] for `need`.
fn guarded(
    service: &Arc<Service>,
    need: Need,
    audience: Audience,
    handler: MethodRouter<Arc<Service>>,
) -> MethodRouter<Arc<Service>> {
    handler.layer(from_fn_with_state(
        (service.clone(), need, audience),
        access::guard,
    ))
}

/// The whole HTTP surface: `/api/v1/…` (JSON) and the dashboard (`/`, HTML). Every
/// route passes the [`access::guard`] of what it needs; every answer gets the
/// [`hardening`] headers.
pub fn router(service: Arc<Service>) -> Router {
    let s = &service;
    let limited = service.clone();
    let mut api = Router::new();
    for (method, path, need) in API_ROUTES {
        if let Some(h) = api_handler(method, path) {
            api = api.route(path, guarded(s, *need, Audience::Api, h));
        }
    }
    let api = api
        .fallback(api::api_not_found)
        .method_not_allowed_fallback(api::method_not_allowed);
    let read = Need::Scope(Scope::Read);
    let page = Audience::Page;
    let app = Router::new()
        .nest("/api/v1", api)
        .route("/", guarded(s, read, page, get(dashboard::fleet_page)))
        .route(
            "/doors/{door_id}",
            guarded(s, read, page, get(dashboard::door_page)),
        )
        .route(
            "/operations/{door_id}/{operation_id}",
            guarded(s, read, page, get(dashboard::operation_page)),
        )
        .route(
            "/alarms",
            guarded(s, read, page, get(alarm_page::alarms_page)),
        )
        .route(
            "/login",
            get(login_page::login_page).post(login_page::login),
        )
        .route("/logout", post(login_page::logout))
        .route("/assets/alarms.js", get(alarm_page::script))
        .route("/assets/style.css", get(dashboard::style))
        .route("/assets/live.js", get(dashboard::script))
        .fallback(dashboard::not_found_page)
        .with_state(service);
    crate::transport::with_limits(app, &limited)
        .layer(from_fn_with_state(limited.clone(), hardening::harden))
}

/// A running service.
pub struct Server {
    addr: SocketAddr,
    tls: bool,
    service: Arc<Service>,
    stop: tokio::sync::watch::Sender<bool>,
    handle: tokio::runtime::Handle,
    thread: Option<JoinHandle<Result<(), ServerError>>>,
}

impl Server {
    /// Checks the settings, opens the database, binds the listen address, connects to
    /// the MQTT broker and the NATS server (if configured; waits up to 15 s for the
    /// subscription and the JetStream set-up), and
    /// serves in background threads. Returns once the service accepts requests.
    pub fn start(config: ServiceConfig, engine: impl Into<Engine>) -> Result<Server, ServerError> {
        let service = Arc::new(Service::new(config, engine.into())?);
        let addr = service.config.listen_addr()?;
        let tls = match &service.config.transport.tls {
            Some(files) => Some(crate::transport::tls::acceptor(files)?),
            None => None,
        };
        let https = tls.is_some();
        let bind_err = |source| ServerError::Bind {
            addr: addr.to_string(),
            source,
        };
        let listener = std::net::TcpListener::bind(addr).map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let local = listener.local_addr().map_err(bind_err)?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .enable_all()
            .thread_name("doorwatch-serve")
            .build()
            .map_err(|source| ServerError::Io {
                what: "starting the async runtime",
                source,
            })?;
        let handle = rt.handle().clone();
        let (stop, stop_rx) = tokio::sync::watch::channel(false);
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<(), ServerError>>();
        let svc = service.clone();
        let thread = std::thread::Builder::new()
            .name("doorwatch-serve-main".into())
            .spawn(move || -> Result<(), ServerError> {
                let out = rt.block_on(async move {
                    let listener =
                        tokio::net::TcpListener::from_std(listener).map_err(|source| {
                            ServerError::Io {
                                what: "registering the listener",
                                source,
                            }
                        })?;
                    // Each ingestion reports once on `ready_tx`; none: report for them.
                    let mqtt = svc.config.mqtt.clone().map(|m| {
                        tokio::spawn(crate::mqtt::run(
                            svc.clone(),
                            m,
                            stop_rx.clone(),
                            ready_tx.clone(),
                        ))
                    });
                    let nats = svc.config.nats.clone().map(|n| {
                        tokio::spawn(crate::nats::run(
                            svc.clone(),
                            n,
                            stop_rx.clone(),
                            ready_tx.clone(),
                        ))
                    });
                    if mqtt.is_none() && nats.is_none() {
                        let _ = ready_tx.send(Ok(()));
                    }
                    let retention =
                        tokio::spawn(crate::retention::run(svc.clone(), stop_rx.clone()));
                    crate::transport::serve(
                        listener,
                        router(svc.clone()),
                        svc.clone(),
                        tls,
                        stop_rx.clone(),
                    )
                    .await;
                    for task in [mqtt, nats].into_iter().flatten() {
                        let _ = task.await;
                    }
                    let _ = retention.await;
                    Ok(())
                });
                rt.shutdown_timeout(Duration::from_secs(5));
                out
            })
            .map_err(|source| ServerError::Io {
                what: "starting the server thread",
                source,
            })?;
        let mut server = Server {
            addr: local,
            tls: https,
            service,
            stop,
            handle,
            thread: Some(thread),
        };
        let config = &server.service.config;
        let reports = usize::from(config.mqtt.is_some()) + usize::from(config.nats.is_some());
        let late = match (&config.mqtt, &config.nats) {
            (Some(m), _) => ServerError::Mqtt {
                url: m.url.clone(),
                message: "no subscription acknowledgement within 15 s".into(),
            },
            (None, n) => ServerError::Config {
                field: "nats",
                message: format!(
                    "{}: JetStream not set up within 15 s",
                    n.as_ref().map(|n| n.url.as_str()).unwrap_or_default()
                ),
            },
        };
        let deadline = std::time::Instant::now() + Duration::from_secs(15);
        for _ in 0..reports.max(1) {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match ready_rx.recv_timeout(left) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    let _ = server.stop_and_join();
                    return Err(e);
                }
                Err(_) => {
                    let r = server.stop_and_join();
                    return Err(r.err().unwrap_or(late));
                }
            }
        }
        Ok(server)
    }

    /// The bound address (useful with port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// `http://IP:PORT`, or `https://IP:PORT` under TLS.
    pub fn url(&self) -> String {
        let scheme = if self.tls { "https" } else { "http" };
        format!("{scheme}://{}", self.addr)
    }

    /// The shared state.
    pub fn service(&self) -> &Arc<Service> {
        &self.service
    }

    fn stop_and_join(&mut self) -> Result<(), ServerError> {
        let _ = self.stop.send(true);
        let r = match self.thread.take() {
            Some(t) => t.join().unwrap_or(Ok(())),
            None => Ok(()),
        };
        self.service.store.close();
        r
    }

    /// Graceful stop: no new connections, in-flight requests finish (and commit), MQTT
    /// disconnects, the writer drains its queue.
    pub fn shutdown(mut self) -> Result<(), ServerError> {
        self.stop_and_join()
    }

    /// Serves until SIGINT (Ctrl-C) or SIGTERM, then stops gracefully.
    pub fn run_until_signal(self) -> Result<(), ServerError> {
        let (tx, rx) = std::sync::mpsc::channel::<&'static str>();
        let t = tx.clone();
        self.handle.spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                let _ = t.send("SIGINT");
            }
        });
        #[cfg(unix)]
        {
            let t = tx.clone();
            let _guard = self.handle.enter();
            if let Ok(mut term) =
                tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate())
            {
                self.handle.spawn(async move {
                    if term.recv().await.is_some() {
                        let _ = t.send("SIGTERM");
                    }
                });
            }
        }
        drop(tx);
        if let Ok(sig) = rx.recv() {
            tracing::warn!("{sig}: stopping (finishing in-flight operations)");
        }
        self.shutdown()
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.stop_and_join();
    }
}
