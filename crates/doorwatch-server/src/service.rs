//! The service: configuration, shared state, the ingestion path shared by HTTP,
//! MQTT and NATS, and the [`Server`](crate::Server) handle that runs it all on its own tokio runtime.

use crate::auth::Principal;
use crate::payload::{Encoding, MAX_SAMPLES_PER_STROKE, PayloadLimits, parse_operation_as};
use crate::store::{Judgement, Origin, PerDoor, Reply, Store, StoreError, StoredSamples, Written};
use crate::time::{format_rfc3339_ms, now_ms};
use crate::transport::{Limits, TransportConfig};
use doorwatch::Operation;
use doorwatch::diagnose::{Diagnoser, Diagnosis, Scratch};
use doorwatch::door::{DoorReport, Estimated};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Errors of starting and running the service.
#[derive(Debug, thiserror::Error)]
pub enum ServerError {
    /// A configuration value is out of range.
    #[error("invalid service setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: &'static str,
        /// Why it is invalid.
        message: String,
    },
    /// The history database could not be opened.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The listen address could not be bound.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The MQTT broker could not be reached or refused the subscription.
    #[error("MQTT broker {url}: {message}")]
    Mqtt {
        /// The broker URL.
        url: String,
        /// What went wrong.
        message: String,
    },
    /// NATS JetStream ingestion could not start.
    #[error(transparent)]
    Nats(#[from] crate::nats::NatsError),
    /// Another I/O error (runtime, threads).
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// MQTT ingestion settings. The password is never serialised and never shown by `Debug`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MqttConfig {
    /// Broker, `mqtt://HOST[:PORT]` (port 1883 by default) or `mqtts://HOST[:PORT]`
    /// (TLS with rustls, port 8883 by default).
    pub url: String,
    /// Topic filter subscribed to, default `doorwatch/+/operations` (one topic per door).
    /// It has exactly one `+` level: the topic level it matches is the door id, and a
    /// payload whose `door_id` differs is rejected (dead letter).
    pub topic: String,
    /// MQTT v5 shared-subscription group: subscribe to `$share/GROUP/TOPIC` so that the
    /// broker splits the stream between every instance of the group. Default none.
    pub share_group: Option<String>,
    /// Client id; default `doorwatch-serve-PID-MILLIS`. With a fixed id the session is
    /// persistent (clean start off, 1 day expiry): messages published while the service
    /// is down are delivered when it comes back.
    pub client_id: Option<String>,
    /// The login and TLS settings (the password is never serialised nor shown).
    pub auth: crate::mqtt_connect::MqttAuth,
    /// The most messages in flight (received, not yet acknowledged): the MQTT v5
    /// receive-maximum sent to the broker and the number of messages parsed and
    /// diagnosed at once. Default [`MqttConfig::DEFAULT_INFLIGHT`].
    pub max_inflight: u16,
}

impl Default for MqttConfig {
    fn default() -> Self {
        MqttConfig {
            url: "mqtt://127.0.0.1:1883".into(),
            topic: "doorwatch/+/operations".into(),
            share_group: None,
            client_id: None,
            auth: crate::mqtt_connect::MqttAuth::default(),
            max_inflight: MqttConfig::DEFAULT_INFLIGHT,
        }
    }
}

impl MqttConfig {
    /// Default [`MqttConfig::max_inflight`].
    pub const DEFAULT_INFLIGHT: u16 = 16;

    /// The index of the topic level that holds the door id (the filter's `+`).
    pub fn door_level(&self) -> Option<usize> {
        self.topic.split('/').position(|l| l == "+")
    }

    /// The door id a received topic names (the level the filter's `+` matched).
    pub fn door_of<'t>(&self, topic: &'t str) -> Option<&'t str> {
        topic.split('/').nth(self.door_level()?)
    }

    /// Host and port of [`MqttConfig::url`].
    pub fn host_port(&self) -> Result<(String, u16), ServerError> {
        parse_mqtt_url(&self.url)
    }

    /// The filter actually subscribed to (with the `$share/GROUP/` prefix if shared).
    pub fn subscription(&self) -> String {
        match &self.share_group {
            Some(g) => format!("$share/{g}/{}", self.topic),
            None => self.topic.clone(),
        }
    }

    /// Validates the settings.
    pub fn check(&self) -> Result<(), ServerError> {
        self.host_port()?;
        let bad = |field, message: String| Err(ServerError::Config { field, message });
        if self.topic.is_empty() || self.topic.starts_with('$') {
            return bad(
                "mqtt.topic",
                format!("`{}` is not a topic filter", self.topic),
            );
        }
        for (k, level) in self.topic.split('/').enumerate() {
            let last = k == self.topic.split('/').count() - 1;
            if (level.contains('+') && level != "+")
                || (level.contains('#') && (level != "#" || !last))
            {
                return bad(
                    "mqtt.topic",
                    format!(
                        "`{}`: `+` and `#` must fill a whole level (`#` only the last)",
                        self.topic
                    ),
                );
            }
        }
        if self.topic.split('/').filter(|l| *l == "+").count() != 1 {
            return bad(
                "mqtt.topic",
                format!(
                    "`{}` must have exactly one `+` level: the door id (e.g. doorwatch/+/operations)",
                    self.topic
                ),
            );
        }
        if !(1..=1024).contains(&self.max_inflight) {
            return bad(
                "mqtt.max_inflight",
                format!("{} is outside 1–1024", self.max_inflight),
            );
        }
        let addr =
            crate::mqtt_connect::parse_broker_url(&self.url).map_err(|e| ServerError::Config {
                field: "mqtt.url",
                message: e.to_string(),
            })?;
        self.auth.check(&addr).map_err(|e| ServerError::Config {
            field: "mqtt",
            message: e.to_string(),
        })?;
        if let Some(g) = &self.share_group
            && (g.is_empty() || g.contains(['/', '+', '#']))
        {
            return bad(
                "mqtt.share_group",
                format!("`{g}` must be non-empty without `/`, `+`, `#`"),
            );
        }
        if let Some(c) = &self.client_id
            && (c.is_empty() || c.len() > 128)
        {
            return bad("mqtt.client_id", "must have 1 to 128 characters".into());
        }
        Ok(())
    }
}

/// Parses `mqtt://HOST[:PORT]` (also `tcp://`) or `mqtts://HOST[:PORT]` into host and
/// port (see [`crate::mqtt_connect::parse_broker_url`]).
pub fn parse_mqtt_url(url: &str) -> Result<(String, u16), ServerError> {
    crate::mqtt_connect::parse_broker_url(url)
        .map(|a| (a.host, a.port))
        .map_err(|e| ServerError::Config {
            field: "mqtt.url",
            message: e.to_string(),
        })
}

/// Settings of the service. Defaults: `doorwatch.sqlite`, `127.0.0.1:8080`, results
/// only (no raw samples), 16 MiB bodies, batches of up to 256 operations, no MQTT.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceConfig {
    /// The history: a SQLite file (created if missing), or a PostgreSQL database's
    /// `postgres://USER@HOST:PORT/DB[?sslmode=…]` URL (never with a password).
    pub db: PathBuf,
    /// The PostgreSQL password's file (its first line); else `PGPASSWORD`.
    #[serde(default)]
    pub db_password_file: Option<PathBuf>,
    /// HTTP listen address, `IP:PORT` (port 0: any free port).
    pub listen: String,
    /// Also store each operation's raw samples (about 190 kB for two 3 s strokes at
    /// 1 ms); needed for the current and speed traces of the dashboard.
    pub keep_samples: bool,
    /// Largest accepted body (HTTP) or payload (MQTT), bytes.
    pub max_body_bytes: usize,
    /// Most samples per stroke (default [`MAX_SAMPLES_PER_STROKE`]).
    pub max_samples_per_stroke: usize,
    /// The most operations one group commit takes.
    pub max_batch: usize,
    /// MQTT ingestion, if any.
    pub mqtt: Option<MqttConfig>,
    /// NATS JetStream ingestion, if any.
    pub nats: Option<crate::nats::NatsConfig>,
    /// What diagnoses (shown by `/health` and the dashboard), e.g. the model's path.
    pub model: String,
    /// Require an API token (or a dashboard session) on every route but `/health`
    /// (which then says only `ok`), the OpenAPI description and the sign-in page.
    /// Off (`serve --no-auth`) only on a loopback listen address.
    pub auth: bool,
    /// Host names the service answers for (the `Host` header without its port; empty:
    /// any). A defence against DNS rebinding.
    pub allowed_hosts: Vec<String>,
    /// Delete operations (and their samples) received more than this many days ago;
    /// `None`: keep everything. Operations of alarms not yet closed are kept.
    pub retain_days: Option<f64>,
    /// Delete raw samples received more than this many days ago (the diagnoses stay).
    pub retain_samples_days: Option<f64>,
    /// TLS, timeouts, connection and concurrency limits.
    #[serde(default)]
    pub transport: TransportConfig,
}

impl Default for ServiceConfig {
    fn default() -> Self {
        ServiceConfig {
            db: PathBuf::from("doorwatch.sqlite"),
            db_password_file: None,
            listen: "127.0.0.1:8080".into(),
            keep_samples: false,
            max_body_bytes: 16 << 20,
            max_samples_per_stroke: MAX_SAMPLES_PER_STROKE,
            max_batch: 256,
            mqtt: None,
            nats: None,
            model: String::new(),
            auth: true,
            allowed_hosts: Vec::new(),
            retain_days: None,
            retain_samples_days: None,
            transport: TransportConfig::default(),
        }
    }
}

impl ServiceConfig {
    /// The listen address.
    pub fn listen_addr(&self) -> Result<SocketAddr, ServerError> {
        self.listen.parse().map_err(|_| ServerError::Config {
            field: "listen",
            message: format!("`{}` is not IP:PORT (e.g. 127.0.0.1:8080)", self.listen),
        })
    }

    /// The payload limits of [`crate::payload::parse_operation`].
    pub fn payload_limits(&self) -> PayloadLimits {
        PayloadLimits {
            max_body_bytes: self.max_body_bytes,
            max_samples: self.max_samples_per_stroke,
        }
    }

    /// Validates every setting.
    pub fn check(&self) -> Result<(), ServerError> {
        self.transport.check(self.listen_addr()?)?;
        if !(1024..=1 << 30).contains(&self.max_body_bytes) {
            return Err(ServerError::Config {
                field: "max_body_bytes",
                message: format!("{} is outside 1 KiB – 1 GiB", self.max_body_bytes),
            });
        }
        if !(doorwatch::Operation::MIN_SAMPLES..=100_000_000).contains(&self.max_samples_per_stroke)
        {
            return Err(ServerError::Config {
                field: "max_samples_per_stroke",
                message: format!(
                    "{} is outside {}–100000000",
                    self.max_samples_per_stroke,
                    doorwatch::Operation::MIN_SAMPLES
                ),
            });
        }
        if !(1..=10_000).contains(&self.max_batch) {
            return Err(ServerError::Config {
                field: "max_batch",
                message: format!("{} is outside 1–10000", self.max_batch),
            });
        }
        if self.db.as_os_str().is_empty() {
            return Err(ServerError::Config {
                field: "db",
                message: "empty path".into(),
            });
        }
        if let Some(m) = &self.mqtt {
            m.check()?;
        }
        if let Some(n) = &self.nats {
            n.check()?;
        }
        if !self.auth && !self.listen_addr()?.ip().is_loopback() {
            return Err(ServerError::Config {
                field: "auth",
                message: format!(
                    "authentication can be turned off (--no-auth) only on a loopback address, not on {}; make tokens with `doorwatch token create`",
                    self.listen
                ),
            });
        }
        for (field, d) in [
            ("retain_days", self.retain_days),
            ("retain_samples_days", self.retain_samples_days),
        ] {
            if let Some(d) = d
                && !(d.is_finite() && (0.001..=36_500.0).contains(&d))
            {
                return Err(ServerError::Config {
                    field,
                    message: format!("{d} is outside 0.001–36500 days"),
                });
            }
        }
        for h in &self.allowed_hosts {
            let ok = !h.is_empty()
                && h.len() <= 253
                && h.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b"-.[]:".contains(&b));
            if !ok {
                return Err(ServerError::Config {
                    field: "allowed_hosts",
                    message: format!("`{h}` is not a host name or address"),
                });
            }
        }
        Ok(())
    }
}

/// Which operations are judged with their door's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HistoryMode {
    /// Operations that carry `started_at`; the others are judged by the fleet model
    /// alone, as `doorwatch diagnose` judges a dataset without start times.
    #[default]
    Auto,
    /// Every operation (the receive time stands in for a missing `started_at`).
    On,
    /// None: every operation is judged by the fleet model alone.
    Off,
}

impl HistoryMode {
    /// Whether `op` is judged with its door's state.
    pub fn per_door(self, op: &Operation) -> bool {
        match self {
            HistoryMode::Auto => op.started_at.is_some(),
            HistoryMode::On => true,
            HistoryMode::Off => false,
        }
    }
}

/// What diagnoses the operations.
#[derive(Clone)]
pub enum Engine {
    /// A stateless diagnoser (the test fake, or a model with `--history off`): no door
    /// state, no trend.
    Stateless(Arc<dyn Diagnoser>),
    /// The trained model with per-door state for the operations `mode` selects.
    PerDoor {
        /// The model and the per-door settings.
        judge: PerDoor,
        /// Which operations use door state.
        mode: HistoryMode,
    },
}

impl From<Arc<dyn Diagnoser>> for Engine {
    fn from(d: Arc<dyn Diagnoser>) -> Self {
        Engine::Stateless(d)
    }
}

impl<D: Diagnoser + 'static> From<Arc<D>> for Engine {
    fn from(d: Arc<D>) -> Self {
        Engine::Stateless(d)
    }
}

impl Engine {
    /// The per-door judge, if any.
    pub fn per_door(&self) -> Option<&PerDoor> {
        match self {
            Engine::PerDoor { judge, .. } => Some(judge),
            Engine::Stateless(_) => None,
        }
    }

    /// Stage 1 (and, statelessly, the rest) of `op`'s diagnosis.
    fn judge(&self, op: &Operation) -> Judgement {
        thread_local! {
            static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::default());
        }
        match self {
            Engine::Stateless(d) => Judgement::Done(d.diagnose(op)),
            Engine::PerDoor { judge, mode } if mode.per_door(op) => Judgement::Estimated(
                SCRATCH.with_borrow_mut(|s| Estimated::of(&judge.model, op, s)),
            ),
            Engine::PerDoor { judge, .. } => {
                Judgement::Done(SCRATCH.with_borrow_mut(|s| judge.model.diagnose_with(op, s)))
            }
        }
    }
}

/// Why an operation was not accepted.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The payload is malformed (nothing was stored).
    #[error(transparent)]
    Payload(#[from] crate::payload::PayloadError),
    /// The store refused or failed (nothing was stored).
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The diagnoser panicked (a bug; nothing was stored).
    #[error("internal error: {0}")]
    Internal(String),
    /// The caller's token may not write this door (nothing was stored).
    #[error("token `{token}` may not write door `{door_id}` (see its --doors pattern)")]
    Forbidden {
        /// The token's name.
        token: String,
        /// The door of the operation.
        door_id: String,
    },
    /// The payload's `door_id` is not the door its MQTT topic names (nothing was stored).
    #[error("the payload's door_id `{door_id}` is not the door of its topic, `{topic_door}`")]
    DoorMismatch {
        /// The door the topic names (escaped).
        topic_door: String,
        /// The payload's door id.
        door_id: String,
    },
}

impl IngestError {
    /// Machine-readable code (as in the API's errors and the dead letters).
    pub fn code(&self) -> &'static str {
        match self {
            IngestError::Payload(p) => p.code(),
            IngestError::Store(StoreError::Conflict { .. }) => "conflict",
            IngestError::Store(_) => "store_error",
            IngestError::Internal(_) => "internal",
            IngestError::DoorMismatch { .. } => "door_mismatch",
            IngestError::Forbidden { .. } => "forbidden",
        }
    }
}

/// The answer to an accepted operation: its diagnosis and where it is stored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Ingested {
    /// The diagnosis (for a duplicate: the stored one).
    #[serde(flatten)]
    pub diagnosis: Diagnosis,
    /// Insertion number.
    pub seq: i64,
    /// When the service (first) accepted it, RFC 3339 UTC.
    pub received_at: String,
    /// True when this operation was already stored (idempotent retry): nothing new was
    /// written.
    pub duplicate: bool,
    /// What the door's state said (per-door diagnosis only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub door: Option<DoorReport>,
    /// The alarm a fault verdict opened or was counted on.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub alarm_id: Option<i64>,
    /// Judged as a late arrival (started before the door's latest operation; the door's
    /// state was not changed).
    #[serde(skip_serializing_if = "std::ops::Not::not", default)]
    pub late: bool,
}

/// Counters since start (shown by `/health`).
#[derive(Debug, Default)]
pub struct Counters {
    /// Operations newly stored.
    pub stored: AtomicU64,
    /// Idempotent duplicates answered.
    pub duplicates: AtomicU64,
    /// Bodies refused over HTTP.
    pub rejected_http: AtomicU64,
    /// Payloads refused over MQTT (logged, acknowledged, stored nowhere).
    pub rejected_mqtt: AtomicU64,
    /// MQTT messages acknowledged after their commit.
    pub mqtt_acked: AtomicU64,
    /// NATS messages refused (dead letters, terminated).
    pub rejected_nats: AtomicU64,
    /// NATS messages acknowledged (or terminated) after their commit.
    pub nats_acked: AtomicU64,
    /// Store failures (nothing acknowledged).
    pub store_errors: AtomicU64,
}

/// The shared state of a running service.
pub struct Service {
    /// The settings.
    pub config: ServiceConfig,
    /// The history.
    pub store: Store,
    /// What diagnoses.
    pub engine: Engine,
    /// Counters since start.
    pub counters: Counters,
    /// Whether the MQTT client is connected (and subscribed).
    pub mqtt_connected: AtomicBool,
    /// The NATS ingestion's connection and the partitions this instance owns.
    pub nats_status: crate::nats::NatsStatus,
    /// Start time, ms since the epoch.
    pub started_ms: i64,
    /// Tokens and dashboard sessions.
    pub access: crate::access::Access,
    /// The transport's limits and their counters.
    pub limits: Limits,
}

impl Service {
    /// Opens the store and builds the state.
    pub fn new(config: ServiceConfig, engine: Engine) -> Result<Service, ServerError> {
        config.check()?;
        if let Some(j) = engine.per_door() {
            j.fleet().map_err(|e| ServerError::Config {
                field: "model",
                message: format!("cannot keep per-door state with this model: {e}"),
            })?;
        }
        if !config.auth {
            tracing::warn!(
                "authentication is OFF (--no-auth): anyone who reaches {} can read and write every door",
                config.listen
            );
        }
        let target = crate::store::DbTarget::parse(&config.db, config.db_password_file.as_deref())?;
        let store = Store::open_target(
            &target,
            config.keep_samples,
            config.max_batch,
            engine.per_door().cloned(),
            config.transport.writer_queue,
        )?;
        let config_auth = config.auth;
        // Cookies get `Secure`, answers HSTS, when served over TLS.
        let tls = config.transport.tls.is_some();
        let limits = Limits::new(config.transport.max_in_flight);
        Ok(Service {
            config,
            store,
            engine,
            counters: Counters::default(),
            mqtt_connected: AtomicBool::new(false),
            nats_status: crate::nats::NatsStatus::default(),
            started_ms: now_ms(),
            access: crate::access::Access::new(config_auth, tls),
            limits,
        })
    }

    /// Parses, diagnoses and stores one operation; resolves only after the commit.
    /// Parsing and diagnosis run on the blocking pool.
    pub async fn ingest(
        self: &Arc<Self>,
        body: axum::body::Bytes,
        origin: Origin,
    ) -> Result<Ingested, IngestError> {
        self.ingest_encoded(body, Encoding::Json, origin, None, None)
            .await
    }

    /// [`Service::ingest`] of a body in `encoding` (JSON or CBOR,
    /// [`crate::payload::parse_operation_as`]) for a caller that may write only some
    /// doors (`writer`: another door is [`IngestError::Forbidden`]) or for an MQTT
    /// topic's `door` (another `door_id` is [`IngestError::DoorMismatch`]); both are
    /// checked after parsing, before diagnosis.
    pub async fn ingest_encoded(
        self: &Arc<Self>,
        body: axum::body::Bytes,
        encoding: Encoding,
        origin: Origin,
        writer: Option<Principal>,
        door: Option<String>,
    ) -> Result<Ingested, IngestError> {
        let limits = self.config.payload_limits();
        let engine = self.engine.clone();
        let svc = Arc::clone(self);
        type Parsed = (Operation, Judgement, Option<StoredSamples>);
        let parsed = tokio::task::spawn_blocking(move || -> Result<Parsed, IngestError> {
            let op = parse_operation_as(&body, encoding, &limits)?;
            if let Some(d) = door
                && d != op.door_id
            {
                return Err(IngestError::DoorMismatch {
                    topic_door: crate::logsafe::log_safe(&d).into_owned(),
                    door_id: op.door_id,
                });
            }
            if let Some(p) = &writer
                && !p.may_write(&op.door_id)
            {
                return Err(IngestError::Forbidden {
                    token: p.name.clone(),
                    door_id: op.door_id,
                });
            }
            let j = engine.judge(&op);
            // Compressed here, on the blocking pool, not in the single writer.
            let samples = svc.store.samples_of(&op);
            Ok((op, j, samples))
        })
        .await;
        let (op, judgement, samples) = match parsed {
            Ok(Ok(x)) => x,
            Ok(Err(e)) => return Err(e),
            Err(join) => {
                // The panic text (which may name source files) goes to the log only.
                tracing::error!(
                    error = %crate::logsafe::log_safe(&join.to_string()),
                    "the diagnoser failed"
                );
                return Err(IngestError::Internal(
                    "the diagnoser failed on this operation (see the service log)".into(),
                ));
            }
        };
        let rx = self
            .store
            .submit_encoded(Arc::new(op), judgement, origin, samples);
        let written: Written = match rx.await {
            Ok(Ok(Reply::Operation(w))) => *w,
            Ok(Ok(other)) => {
                return Err(IngestError::Internal(format!(
                    "the writer answered an operation with {other:?}"
                )));
            }
            Ok(Err(e)) => {
                if matches!(e, StoreError::Busy { .. }) {
                    self.limits.busy.fetch_add(1, Ordering::Relaxed);
                } else if !matches!(e, StoreError::Conflict { .. }) {
                    self.counters.store_errors.fetch_add(1, Ordering::Relaxed);
                }
                return Err(e.into());
            }
            Err(_) => return Err(StoreError::WriterGone.into()),
        };
        if written.duplicate {
            self.counters.duplicates.fetch_add(1, Ordering::Relaxed);
        } else {
            self.counters.stored.fetch_add(1, Ordering::Relaxed);
        }
        Ok(Ingested {
            diagnosis: written.diagnosis,
            seq: written.seq,
            received_at: format_rfc3339_ms(written.received_ms),
            duplicate: written.duplicate,
            door: written.door,
            alarm_id: written.alarm_id,
            late: written.late,
        })
    }
}
