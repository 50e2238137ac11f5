//! The `replay` client: sends operations to a running service over HTTP (each answered
//! after its commit) or publishes them to an MQTT broker or a NATS JetStream stream
//! ([`crate::nats::publish`]), and measures throughput and latency. Backfill and load generator.
//!
//! Latency: with a rate limit it is measured from each operation's *scheduled* send
//! time (so a server that falls behind shows up as latency, not as a slower schedule —
//! no coordinated omission); without one (`rate = 0`, closed loop) from the actual send.

use doorwatch::signal::quantile::nearest_rank;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

mod prepared;
pub use prepared::Prepared;

/// Errors of `replay`.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A setting is out of range.
    #[error("invalid replay setting `{field}`: {message}")]
    Config {
        /// The setting.
        field: &'static str,
        /// Why.
        message: String,
    },
    /// The ack log could not be written.
    #[error("ack log {path}: {source}")]
    AckLog {
        /// The file.
        path: std::path::PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// An operation could not be serialised.
    #[error("operation {0}: cannot serialise: {1}")]
    Serialise(String, String),
    /// The MQTT connection failed.
    #[error("MQTT broker {url}: {message}")]
    Mqtt {
        /// Broker.
        url: String,
        /// What went wrong.
        message: String,
    },
    /// The NATS connection failed.
    #[error(transparent)]
    Nats(#[from] crate::nats::NatsError),
}

/// Where to send.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub enum Target {
    /// A doorwatch service, `http://HOST:PORT` or `https://HOST:PORT` (POST
    /// /api/v1/operations).
    Http(String),
    /// An MQTT broker `mqtt://HOST[:PORT]` or `mqtts://HOST[:PORT]` (TLS); `topic` may
    /// contain `{door}`.
    Mqtt {
        /// Broker URL.
        url: String,
        /// Topic template, default `doorwatch/{door}/operations`.
        topic: String,
        /// Login and TLS settings (the password is never serialised).
        #[serde(default)]
        auth: crate::mqtt_connect::MqttAuth,
    },
    /// A NATS server with JetStream (its URL, login and TLS; the stream and partitions
    /// are the server's business): subject `doorwatch.ops.{door}`, `Nats-Msg-Id`
    /// `{door}/{operation}`.
    Nats(crate::nats::NatsConfig),
}

/// Settings of a replay. Defaults: as fast as possible, 4 in flight, each operation
/// once, 60 s timeout per request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayConfig {
    /// Destination.
    pub target: Target,
    /// Operations per second; 0 means as fast as the target answers.
    pub rate: f64,
    /// Requests in flight at once (HTTP: worker connections; MQTT: QoS 1 window).
    pub concurrency: usize,
    /// Send the operations this many times; copies after the first get the id suffix
    /// `.rK` (K = 1, 2, …; `~` is outside the id alphabet) so that they are new operations (load generation).
    pub repeat: usize,
    /// Per-request timeout, s.
    pub timeout_s: f64,
    /// The API token sent as `Authorization: Bearer …` (HTTP; never serialised).
    #[serde(skip)]
    pub token: Option<crate::auth::SecretText>,
    /// For `https://`: the PEM certificate(s) to trust (the service's certificate or the
    /// CA that signed it); required with `https://`.
    #[serde(default)]
    pub ca: Option<std::path::PathBuf>,
}

impl ReplayConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), ReplayError> {
        let bad = |field, message: String| Err(ReplayError::Config { field, message });
        if !(self.rate.is_finite() && self.rate >= 0.0) {
            return bad("rate", format!("{} is not ≥ 0", self.rate));
        }
        if !(1..=1024).contains(&self.concurrency) {
            return bad(
                "concurrency",
                format!("{} is outside 1–1024", self.concurrency),
            );
        }
        if !(1..=1_000_000).contains(&self.repeat) {
            return bad("repeat", format!("{} is outside 1–1000000", self.repeat));
        }
        if !(self.timeout_s.is_finite() && self.timeout_s > 0.0) {
            return bad("timeout", format!("{} is not > 0", self.timeout_s));
        }
        match &self.target {
            Target::Http(u) => {
                if u.starts_with("https://") {
                    if self.ca.is_none() {
                        return bad(
                            "ca",
                            format!(
                                "`{u}`: give the certificate to trust with --ca FILE (PEM: the \
                                 service's certificate or its CA)"
                            ),
                        );
                    }
                } else if !u.starts_with("http://") {
                    return bad(
                        "to",
                        format!("`{u}`: expected http://HOST:PORT or https://HOST:PORT"),
                    );
                }
            }
            Target::Mqtt { url, auth, .. } => {
                let addr = crate::mqtt_connect::parse_broker_url(url).map_err(|e| {
                    ReplayError::Config {
                        field: "mqtt",
                        message: e.to_string(),
                    }
                })?;
                auth.check(&addr).map_err(|e| ReplayError::Config {
                    field: "mqtt",
                    message: e.to_string(),
                })?;
            }
            Target::Nats(n) => n.check()?,
        }
        Ok(())
    }
}

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReplayReport {
    /// Operations sent.
    pub sent: u64,
    /// Newly stored (HTTP 201; MQTT: acknowledged by the broker; NATS: by the stream).
    pub accepted: u64,
    /// Already stored (HTTP 200, idempotent duplicate; NATS: dropped by the stream's
    /// de-duplication window, the same `Nats-Msg-Id`).
    pub duplicates: u64,
    /// Refused by the service (HTTP 4xx).
    pub rejected: u64,
    /// Not acknowledged: transport error, timeout, HTTP 5xx.
    pub failed: u64,
    /// The first few refusals and failures, `door/id: message`.
    pub problems: Vec<String>,
    /// Wall time, s.
    pub elapsed_s: f64,
    /// Acknowledged operations per second.
    pub throughput_per_s: f64,
    /// Latency percentiles of acknowledged operations, ms.
    pub latency_ms: Percentiles,
    /// Bytes sent (bodies).
    pub bytes_sent: u64,
}

/// Latency percentiles, ms (nearest-rank).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 90th percentile.
    pub p90: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

/// Nearest-rank percentiles of `v` (sorted in place).
pub fn percentiles(v: &mut [f64]) -> Percentiles {
    if v.is_empty() {
        return Percentiles::default();
    }
    v.sort_by(f64::total_cmp);
    Percentiles {
        p50: nearest_rank(v, 0.5),
        p90: nearest_rank(v, 0.9),
        p99: nearest_rank(v, 0.99),
        max: v[v.len() - 1],
    }
}

/// Shared bookkeeping of the workers.
struct Tally {
    accepted: AtomicU64,
    duplicates: AtomicU64,
    rejected: AtomicU64,
    failed: AtomicU64,
    bytes: AtomicU64,
    problems: Mutex<Vec<String>>,
    latencies: Mutex<Vec<f64>>,
    ack_log: Option<Mutex<(std::path::PathBuf, std::io::LineWriter<std::fs::File>)>>,
    ack_err: Mutex<Option<ReplayError>>,
}

impl Tally {
    fn problem(&self, s: String) {
        let mut p = self.problems.lock().unwrap_or_else(|e| e.into_inner());
        if p.len() < 20 {
            p.push(s);
        }
    }
    fn acked(&self, door: &str, id: &str, latency_ms: f64) {
        self.latencies
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(latency_ms);
        if let Some(log) = &self.ack_log {
            let mut g = log.lock().unwrap_or_else(|e| e.into_inner());
            let (path, w) = &mut *g;
            if let Err(source) = writeln!(w, "{door}\t{id}") {
                *self.ack_err.lock().unwrap_or_else(|e| e.into_inner()) =
                    Some(ReplayError::AckLog {
                        path: path.clone(),
                        source,
                    });
            }
        }
    }
}

/// A replay in progress: feed it batches of operations with [`Replayer::send`] (so a
/// large dataset is streamed, never held whole), then [`Replayer::finish`].
pub struct Replayer {
    cfg: ReplayConfig,
    /// The roots of `https://` targets (from [`ReplayConfig::ca`]).
    tls: Option<ureq::tls::TlsConfig>,
    tally: Tally,
    /// Start of the rate schedule: the first send (not the opening of the dataset).
    start: Option<Instant>,
    sent: usize,
    /// The NATS connection, made at the first batch.
    nats: Option<crate::nats::publish::Publisher>,
}

impl Replayer {
    /// Checks the settings and opens the ack log. `ack_log`: a file that gets one line
    /// `DOOR_ID<TAB>OPERATION_ID` per acknowledged operation, written (line-buffered)
    /// as each acknowledgement arrives. The clock of the rate schedule (and of the
    /// throughput) starts at the first [`Replayer::send`].
    pub fn new(
        cfg: &ReplayConfig,
        ack_log: Option<&std::path::Path>,
    ) -> Result<Replayer, ReplayError> {
        cfg.check()?;
        let tls = match &cfg.ca {
            Some(path) => Some(tls_config(path)?),
            None => None,
        };
        let ack_log = match ack_log {
            Some(p) => Some(Mutex::new((
                p.to_path_buf(),
                std::io::LineWriter::new(std::fs::File::create(p).map_err(|source| {
                    ReplayError::AckLog {
                        path: p.to_path_buf(),
                        source,
                    }
                })?),
            ))),
            None => None,
        };
        Ok(Replayer {
            cfg: cfg.clone(),
            tls,
            tally: Tally {
                accepted: AtomicU64::new(0),
                duplicates: AtomicU64::new(0),
                rejected: AtomicU64::new(0),
                failed: AtomicU64::new(0),
                bytes: AtomicU64::new(0),
                problems: Mutex::new(Vec::new()),
                latencies: Mutex::new(Vec::new()),
                ack_log,
                ack_err: Mutex::new(None),
            },
            start: None,
            sent: 0,
            nats: None,
        })
    }

    /// Sends one batch; `copy` 0 sends the ids as they are, copy K ≥ 1 with suffix
    /// `.rK`. `progress` is called with the number of operations done in this batch.
    pub fn send(
        &mut self,
        ops: &[Prepared],
        copy: usize,
        progress: &(dyn Fn(u64) + Sync),
    ) -> Result<(), ReplayError> {
        if ops.is_empty() {
            return Ok(());
        }
        let k0 = self.sent;
        self.sent += ops.len();
        let start = *self.start.get_or_insert_with(Instant::now);
        match &self.cfg.target {
            Target::Http(url) => {
                let tls = self.tls.as_ref();
                http(
                    ops,
                    copy,
                    k0,
                    &self.cfg,
                    tls,
                    url,
                    start,
                    &self.tally,
                    progress,
                );
                Ok(())
            }
            Target::Nats(n) => {
                let publisher = match self.nats.take() {
                    Some(p) => p,
                    None => crate::nats::publish::Publisher::connect(n)?,
                };
                let at =
                    |k: usize| (self.cfg.rate > 0.0).then(|| scheduled(start, self.cfg.rate, k));
                nats(
                    &publisher,
                    ops,
                    copy,
                    (k0, at),
                    &self.cfg,
                    &self.tally,
                    progress,
                );
                self.nats = Some(publisher);
                Ok(())
            }
            Target::Mqtt { url, topic, auth } => mqtt(
                ops,
                copy,
                k0,
                &self.cfg,
                (url, auth),
                topic,
                start,
                &self.tally,
                progress,
            ),
        }
    }

    /// The report of everything sent.
    pub fn finish(self) -> Result<ReplayReport, ReplayError> {
        let tally = self.tally;
        let elapsed = self.start.map_or(0.0, |t| t.elapsed().as_secs_f64());
        if let Some(e) = tally
            .ack_err
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take()
        {
            return Err(e);
        }
        let mut lat =
            std::mem::take(&mut *tally.latencies.lock().unwrap_or_else(|e| e.into_inner()));
        let accepted = tally.accepted.load(Ordering::Relaxed);
        let duplicates = tally.duplicates.load(Ordering::Relaxed);
        Ok(ReplayReport {
            sent: self.sent as u64,
            accepted,
            duplicates,
            rejected: tally.rejected.load(Ordering::Relaxed),
            failed: tally.failed.load(Ordering::Relaxed),
            problems: std::mem::take(
                &mut *tally.problems.lock().unwrap_or_else(|e| e.into_inner()),
            ),
            elapsed_s: elapsed,
            throughput_per_s: (accepted + duplicates) as f64 / elapsed.max(1e-9),
            latency_ms: percentiles(&mut lat),
            bytes_sent: tally.bytes.load(Ordering::Relaxed),
        })
    }
}

/// Sends `ops`, `cfg.repeat` times, and reports (see [`Replayer`]).
pub fn replay(
    ops: &[Prepared],
    cfg: &ReplayConfig,
    ack_log: Option<&std::path::Path>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<ReplayReport, ReplayError> {
    let mut r = Replayer::new(cfg, ack_log)?;
    for copy in 0..cfg.repeat {
        let base = (copy * ops.len()) as u64;
        r.send(ops, copy, &|n| progress(base + n))?;
    }
    r.finish()
}

fn scheduled(start: Instant, rate: f64, k: usize) -> Instant {
    if rate > 0.0 {
        start + Duration::from_secs_f64(k as f64 / rate)
    } else {
        Instant::now()
    }
}

#[allow(clippy::too_many_arguments)]
fn http(
    ops: &[Prepared],
    copy: usize,
    k0: usize,
    cfg: &ReplayConfig,
    tls: Option<&ureq::tls::TlsConfig>,
    url: &str,
    start: Instant,
    tally: &Tally,
    progress: &(dyn Fn(u64) + Sync),
) {
    let total = ops.len();
    let next = AtomicUsize::new(0);
    let done = AtomicU64::new(0);
    let endpoint = format!("{}/api/v1/operations", url.trim_end_matches('/'));
    std::thread::scope(|scope| {
        for _ in 0..cfg.concurrency.min(total.max(1)) {
            scope.spawn(|| {
                let mut agent = ureq::Agent::config_builder()
                    .http_status_as_error(false)
                    .timeout_global(Some(Duration::from_secs_f64(cfg.timeout_s)));
                if let Some(t) = tls {
                    agent = agent.tls_config(t.clone());
                }
                let agent: ureq::Agent = agent.build().into();
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= total {
                        break;
                    }
                    let op = &ops[k];
                    let id = op.id(copy);
                    let body = op.body(&id);
                    let at = scheduled(start, cfg.rate, k0 + k);
                    if let Some(wait) = at.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                    let sent_at = if cfg.rate > 0.0 { at } else { Instant::now() };
                    tally.bytes.fetch_add(body.len() as u64, Ordering::Relaxed);
                    let r = post_retrying(
                        &agent,
                        &endpoint,
                        (&body, op.encoding().media_type()),
                        cfg.token.as_ref(),
                    );
                    let ms = sent_at.elapsed().as_secs_f64() * 1e3;
                    let who = format!("{}/{id}", op.door_id);
                    match r {
                        Ok(mut resp) => {
                            let status = resp.status().as_u16();
                            let text = resp.body_mut().read_to_string().unwrap_or_default();
                            match status {
                                201 | 200 => {
                                    let c = if status == 201 {
                                        &tally.accepted
                                    } else {
                                        &tally.duplicates
                                    };
                                    c.fetch_add(1, Ordering::Relaxed);
                                    tally.acked(&op.door_id, &id, ms);
                                }
                                400..=499 => {
                                    tally.rejected.fetch_add(1, Ordering::Relaxed);
                                    tally.problem(format!(
                                        "{who}: HTTP {status}: {}",
                                        message_of(&text)
                                    ));
                                }
                                _ => {
                                    tally.failed.fetch_add(1, Ordering::Relaxed);
                                    tally.problem(format!(
                                        "{who}: HTTP {status}: {}",
                                        message_of(&text)
                                    ));
                                }
                            }
                        }
                        Err(e) => {
                            tally.failed.fetch_add(1, Ordering::Relaxed);
                            tally.problem(format!("{who}: {e}"));
                        }
                    }
                    progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                }
            });
        }
    });
}

/// Most attempts of one operation answered 503 (busy, timeout; with `Retry-After`) or
/// cut by a broken connection.
const MAX_ATTEMPTS: usize = 5;

/// POSTs `body`; a 503 is retried (after its `Retry-After`, at most 5 s), and so is a
/// connection closed or reset under the request (after 1 s; the ids make a repeat
/// harmless), up to [`MAX_ATTEMPTS`] times in all; the last answer is returned.
fn post_retrying(
    agent: &ureq::Agent,
    endpoint: &str,
    (body, content_type): (&[u8], &str),
    token: Option<&crate::auth::SecretText>,
) -> Result<ureq::http::Response<ureq::Body>, ureq::Error> {
    let mut attempt = 1;
    loop {
        let mut req = agent.post(endpoint).header("content-type", content_type);
        if let Some(t) = token {
            req = req.header("authorization", format!("Bearer {}", t.expose()));
        }
        let sent = req.send(body);
        let r = match sent {
            Err(ureq::Error::Io(e))
                if attempt < MAX_ATTEMPTS
                    && matches!(
                        e.kind(),
                        std::io::ErrorKind::BrokenPipe
                            | std::io::ErrorKind::ConnectionReset
                            | std::io::ErrorKind::ConnectionAborted
                            | std::io::ErrorKind::UnexpectedEof
                    ) =>
            {
                std::thread::sleep(Duration::from_secs(1));
                attempt += 1;
                continue;
            }
            other => other?,
        };
        if r.status().as_u16() != 503 || attempt >= MAX_ATTEMPTS {
            return Ok(r);
        }
        let wait = r
            .headers()
            .get("retry-after")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0)
            .map_or(1.0, |s| s.min(5.0));
        std::thread::sleep(Duration::from_secs_f64(wait));
        attempt += 1;
    }
}

/// The TLS settings of `replay`: trust exactly the certificates of `path` (PEM), ring.
fn tls_config(path: &std::path::Path) -> Result<ureq::tls::TlsConfig, ReplayError> {
    let certs =
        crate::transport::tls::certificates("ca", path).map_err(|e| ReplayError::Config {
            field: "ca",
            message: e.to_string(),
        })?;
    let roots: Vec<ureq::tls::Certificate<'static>> = certs
        .iter()
        .map(|c| ureq::tls::Certificate::from_der(c.as_ref()).to_owned())
        .collect();
    Ok(ureq::tls::TlsConfig::builder()
        .provider(ureq::tls::TlsProvider::Rustls)
        .root_certs(ureq::tls::RootCerts::new_with_certs(&roots))
        .unversioned_rustls_crypto_provider(crate::transport::tls::ring_provider())
        .build())
}

fn message_of(text: &str) -> String {
    serde_json::from_str::<serde_json::Value>(text)
        .ok()
        .and_then(|v| v["message"].as_str().map(str::to_string))
        .unwrap_or_else(|| text.chars().take(200).collect())
}

#[allow(clippy::too_many_arguments)]
fn mqtt(
    ops: &[Prepared],
    copy: usize,
    k0: usize,
    cfg: &ReplayConfig,
    (url, auth): (&str, &crate::mqtt_connect::MqttAuth),
    topic: &str,
    start: Instant,
    tally: &Tally,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(), ReplayError> {
    use rumqttc::Outgoing;
    use rumqttc::v5::mqttbytes::QoS;
    use rumqttc::v5::mqttbytes::v5::{Packet, PubAckReason, PublishProperties};
    use rumqttc::v5::{Client, Event};
    let fail = |message: String| ReplayError::Mqtt {
        url: url.to_string(),
        message,
    };
    let total = ops.len();
    let id = format!(
        "doorwatch-replay-{}-{}",
        std::process::id(),
        crate::time::now_ms() % 1_000_000_000
    );
    let mut opts = auth.options(url, id).map_err(|e| fail(e.to_string()))?;
    opts.set_keep_alive(Duration::from_secs(30))
        .set_max_packet_size(Some(1 << 30))
        .set_outgoing_inflight_upper_limit(cfg.concurrency.min(u16::MAX as usize) as u16);
    let (client, mut conn) = Client::new(opts, cfg.concurrency.max(1));
    // Wait for the connection.
    loop {
        match conn.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok(Event::Incoming(Packet::ConnAck(_)))) => break,
            Ok(Ok(_)) => {}
            Ok(Err(e)) => return Err(fail(crate::mqtt_connect::describe(&e))),
            Err(_) => return Err(fail("no CONNACK within 10 s".into())),
        }
    }
    type Pending = std::collections::VecDeque<(String, String, Instant)>;
    let queued: Arc<Mutex<Pending>> = Arc::default();
    let done = AtomicU64::new(0);
    std::thread::scope(|scope| -> Result<(), ReplayError> {
        let q = queued.clone();
        let tally_ref = tally;
        let done_ref = &done;
        let events = scope.spawn(move || {
            let mut inflight: std::collections::HashMap<u16, (String, String, Instant)> =
                Default::default();
            let mut finished = 0usize;
            while finished < total {
                match conn.recv_timeout(Duration::from_secs_f64(cfg.timeout_s)) {
                    Ok(Ok(Event::Outgoing(Outgoing::Publish(pkid)))) => {
                        if let Some(x) = q.lock().unwrap_or_else(|e| e.into_inner()).pop_front() {
                            inflight.insert(pkid, x);
                        }
                    }
                    Ok(Ok(Event::Incoming(Packet::PubAck(ack)))) => {
                        if let Some((door, id, t)) = inflight.remove(&ack.pkid) {
                            finished += 1;
                            if matches!(
                                ack.reason,
                                PubAckReason::Success | PubAckReason::NoMatchingSubscribers
                            ) {
                                tally_ref.accepted.fetch_add(1, Ordering::Relaxed);
                                tally_ref.acked(&door, &id, t.elapsed().as_secs_f64() * 1e3);
                            } else {
                                tally_ref.rejected.fetch_add(1, Ordering::Relaxed);
                                tally_ref.problem(format!(
                                    "{door}/{id}: broker answered {:?}",
                                    ack.reason
                                ));
                            }
                            progress(done_ref.fetch_add(1, Ordering::Relaxed) + 1);
                        }
                    }
                    Ok(Ok(_)) => {}
                    Ok(Err(e)) => {
                        tally_ref.problem(format!("connection: {e}"));
                        break;
                    }
                    Err(_) => {
                        tally_ref.problem(format!("no acknowledgement within {} s", cfg.timeout_s));
                        break;
                    }
                }
            }
            total - finished
        });
        for (k, op) in ops.iter().enumerate() {
            let id = op.id(copy);
            let body = op.body(&id);
            let at = scheduled(start, cfg.rate, k0 + k);
            if let Some(wait) = at.checked_duration_since(Instant::now()) {
                std::thread::sleep(wait);
            }
            let t = if cfg.rate > 0.0 { at } else { Instant::now() };
            tally.bytes.fetch_add(body.len() as u64, Ordering::Relaxed);
            queued
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push_back((op.door_id.clone(), id, t));
            let topic = topic.replace("{door}", &op.door_id);
            let sent = match op.encoding() {
                crate::payload::Encoding::Json => {
                    client.publish(topic, QoS::AtLeastOnce, false, body)
                }
                // The MQTT v5 content-type property names the encoding.
                enc => client.publish_with_properties(
                    topic,
                    QoS::AtLeastOnce,
                    false,
                    body,
                    PublishProperties {
                        content_type: Some(enc.media_type().to_string()),
                        ..PublishProperties::default()
                    },
                ),
            };
            if let Err(e) = sent {
                tally.problem(format!("publish: {e}"));
                break;
            }
        }
        let missing = events.join().unwrap_or(total);
        tally.failed.fetch_add(missing as u64, Ordering::Relaxed);
        let _ = client.disconnect();
        Ok(())
    })
}

/// Publishes `ops` to JetStream (`at(k)`: the scheduled send of the `k`-th operation).
fn nats(
    publisher: &crate::nats::publish::Publisher,
    ops: &[Prepared],
    copy: usize,
    (k0, at): (usize, impl Fn(usize) -> Option<Instant>),
    cfg: &ReplayConfig,
    tally: &Tally,
    progress: &(dyn Fn(u64) + Sync),
) {
    use crate::nats::publish::{Item, Outcome};
    let items: Vec<Item> = ops
        .iter()
        .enumerate()
        .map(|(k, op)| {
            let id = op.id(copy);
            let body = op.body(&id);
            tally.bytes.fetch_add(body.len() as u64, Ordering::Relaxed);
            Item {
                door: op.door_id.clone(),
                id,
                body,
                content_type: op.encoding().media_type(),
                at: at(k0 + k),
            }
        })
        .collect();
    let mut done = 0u64;
    let timeout = Duration::from_secs_f64(cfg.timeout_s);
    publisher.publish(&items, cfg.concurrency, timeout, &mut |k, outcome| {
        let it = &items[k];
        match outcome {
            Outcome::Stored {
                duplicate,
                latency_ms,
            } => {
                let c = if duplicate {
                    &tally.duplicates
                } else {
                    &tally.accepted
                };
                c.fetch_add(1, Ordering::Relaxed);
                tally.acked(&it.door, &it.id, latency_ms);
            }
            Outcome::Refused(m) => {
                tally.rejected.fetch_add(1, Ordering::Relaxed);
                tally.problem(format!("{}/{}: {m}", it.door, it.id));
            }
            Outcome::Failed(m) => {
                tally.failed.fetch_add(1, Ordering::Relaxed);
                tally.problem(format!("{}/{}: {m}", it.door, it.id));
            }
        }
        done += 1;
        progress(done);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let mut v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let p = percentiles(&mut v);
        assert_eq!((p.p50, p.p90, p.p99, p.max), (50.0, 90.0, 99.0, 100.0));
        let mut one = vec![7.0];
        assert_eq!(percentiles(&mut one).p99, 7.0);
        assert_eq!(percentiles(&mut []), Percentiles::default());
    }
}
