//! `doorwatch serve`: the door-health service (HTTP API, dashboard, SQLite history,
//! MQTT ingestion). See docs/service.md.

use anyhow::Context;
use doorwatch::diagnose::Diagnoser;
use doorwatch::diagnose::DoorModel;
use doorwatch::door::HistoryConfig;
use doorwatch_server::fake::FakeDiagnoser;
use doorwatch_server::store::PerDoor;
use doorwatch_server::{
    Engine, HistoryMode, MqttConfig, Server, ServiceConfig, TlsFiles, TransportConfig,
};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;

const SERVE_HELP: &str = "\
Every operation that arrives (HTTP `POST /api/v1/operations`, an MQTT or a NATS
message) is
checked, diagnosed with the model, written to the SQLite history in one transaction
and acknowledged only after that transaction is on disk (WAL, synchronous=FULL).
Concurrent arrivals share one commit (group commit). A repeated operation id of a
door is answered with the stored diagnosis and not stored twice.

Examples:

  doorwatch token create --db doorwatch.sqlite --name me --scope read,maintain
  doorwatch serve --model model/MODEL.json

  doorwatch serve --model MODEL.json --db /var/lib/doorwatch/history.sqlite
      --listen 0.0.0.0:8443 --tls-cert /etc/doorwatch/cert.pem --tls-key /etc/doorwatch/key.pem
      --mqtt mqtt://broker:1883 --mqtt-share doorwatch --keep-samples

  DOORWATCH_MQTT_PASSWORD=... doorwatch serve --model MODEL.json
      --mqtt mqtts://broker:8883 --mqtt-ca ca.pem --mqtt-user doorwatch

Then open http://127.0.0.1:8080/ (dashboard; sign in with the token) or
/api/v1/openapi.json (API; send `Authorization: Bearer TOKEN`). Every route but
/api/v1/health and the description needs a token with the right scope: see
`doorwatch token create --help`. `--no-auth` turns that off on a loopback address only.


Transport: plain HTTP is served on a loopback address only; on any other address give
a certificate (--tls-cert, --tls-key: HTTPS) or, behind a TLS-terminating proxy,
--insecure-http. Limits answer instead of queueing without bound: a POST beyond
--max-in-flight, or a write beyond --writer-queue, is answered 503 with Retry-After
(retry later; `doorwatch replay` does); a body slower than --body-timeout gets 408; a
request unanswered after --request-timeout gets 503; a connection that does not send
its headers within --header-timeout, or idles past --idle-timeout, is closed. Request
bodies in memory stay under --max-in-flight × --max-body (16 × 16 MiB by default).
Durations: 500ms, 5s, 2m (a bare number is seconds).";

/// Arguments of `doorwatch serve`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = SERVE_HELP)]
pub struct Args {
    /// The trained diagnosis model (`MODEL.json`, written by `doorwatch train`).
    #[arg(
        long,
        value_name = "MODEL.json",
        required_unless_present = "fake_diagnoser"
    )]
    pub model: Option<PathBuf>,
    /// The history: a SQLite file, created (with its schema) if missing, migrated if
    /// old; or a PostgreSQL database, postgres://USER@HOST:PORT/DB[?sslmode=disable|
    /// prefer|require|verify-full] (several instances may share it). The password is
    /// never in the URL: PGPASSWORD or --db-password-file.
    #[arg(long, value_name = "FILE|URL", default_value = "doorwatch.sqlite")]
    pub db: PathBuf,
    /// The PostgreSQL password: the first line of this file (else PGPASSWORD).
    #[arg(long, value_name = "FILE")]
    pub db_password_file: Option<PathBuf>,
    /// HTTP address to listen on, IP:PORT (port 0 picks a free port; the address is
    /// printed on the first line of stdout).
    #[arg(long, value_name = "IP:PORT", default_value = "127.0.0.1:8080")]
    pub listen: String,
    /// Also take operations from this MQTT broker, mqtt://HOST[:PORT] (plain TCP,
    /// default port 1883) or mqtts://HOST[:PORT] (TLS, default port 8883). Messages are
    /// acknowledged (QoS 1) only after their commit (or their dead letter's).
    #[arg(long, value_name = "URL")]
    pub mqtt: Option<String>,
    /// MQTT topic filter to subscribe to; the payload is the POST body. Exactly one `+`
    /// level: it is the door id, and a payload with another door_id is refused.
    #[arg(
        long,
        value_name = "FILTER",
        default_value = "doorwatch/+/operations",
        requires = "mqtt"
    )]
    pub mqtt_topic: String,
    /// Join the MQTT v5 shared subscription `$share/GROUP/FILTER`: the broker splits the
    /// stream between all `serve` instances of the group.
    #[arg(long, value_name = "GROUP", requires = "mqtt")]
    pub mqtt_share: Option<String>,
    /// Fixed MQTT client id: makes the broker session persistent (messages published
    /// while this service is down are delivered when it is back). Default: a fresh id.
    #[arg(long, value_name = "ID", requires = "mqtt")]
    pub mqtt_client_id: Option<String>,
    /// The MQTT login and TLS files.
    #[command(flatten)]
    pub login: super::mqtt_login::MqttLogin,
    /// Also take operations from this NATS server's JetStream, nats://HOST:PORT or
    /// tls://HOST:PORT: subjects doorwatch.ops.{door}, mapped by the server to
    /// doorwatch.ops.{partition}.{door} (checked at start; the configuration lines are
    /// shown if missing). Instances share the partitions by leases; one door's
    /// operations are handled by one instance at a time, in order (docs/service.md).
    #[arg(long, value_name = "URL")]
    pub nats: Option<String>,
    /// The JetStream stream (created if missing, subjects doorwatch.ops.*.*).
    #[arg(
        long,
        value_name = "NAME",
        default_value = "doorwatch",
        requires = "nats"
    )]
    pub nats_stream: String,
    /// Number of partitions: the N of the server's {{partition(N,1)}} mapping.
    #[arg(long, value_name = "N", default_value_t = doorwatch_server::nats::NatsConfig::DEFAULT_PARTITIONS, requires = "nats")]
    pub nats_partitions: u32,
    /// The NATS login and TLS files.
    #[command(flatten)]
    pub nats_login: super::nats_login::NatsLogin,
    /// The most MQTT messages in flight (received, not yet acknowledged): the MQTT v5
    /// receive-maximum and the number handled at once (1–1024).
    #[arg(long, value_name = "N", default_value_t = MqttConfig::DEFAULT_INFLIGHT, requires = "mqtt")]
    pub mqtt_inflight: u16,
    /// Store each operation's raw samples too, losslessly compressed (about 46 kB per
    /// operation of two 3 s strokes at 1 ms, 144 kB at 256 µs, on simulated strokes), for
    /// the current and speed traces of the dashboard, re-diagnosis and training from the
    /// history (`doorwatch export`). Default: results only.
    #[arg(long)]
    pub keep_samples: bool,
    /// Largest accepted body or MQTT payload, bytes (suffixes k, M: 16M = 16 MiB).
    #[arg(long, value_name = "BYTES", default_value = "16M", value_parser = parse_bytes)]
    pub max_body: usize,
    /// The most samples a stroke may have; a longer one is refused (422, or counted as
    /// rejected on MQTT). The default is the longest stroke the simulator makes (10 s)
    /// at the finest sample period doorwatch supports (10 µs).
    #[arg(long, value_name = "N", default_value_t = doorwatch_server::payload::MAX_SAMPLES_PER_STROKE)]
    pub max_samples: usize,
    /// The most operations one database transaction (group commit) takes.
    #[arg(long, value_name = "N", default_value_t = 256)]
    pub max_batch: usize,
    /// Per-door state (each door judged against its own healthy reference, with its
    /// trend and prognosis; docs/pipeline.md "Doors in a fleet"): auto = for operations
    /// that carry `started_at` (the others are judged by the fleet model alone, as
    /// `doorwatch diagnose` judges a dataset without start times); on = for every
    /// operation (the receive time stands in for a missing `started_at`); off = never.
    #[arg(long, value_enum, default_value = "auto")]
    pub history: ServeHistory,
    /// Operations that commission a door (its own healthy reference), as in
    /// `doorwatch diagnose --commissioning-ops`.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub commissioning_ops: usize,
    /// Delete operations (with their samples) received more than DAYS ago (checked at
    /// start and every 10 minutes). Operations of alarms not yet closed are kept; the
    /// doors' counts, states, events and alarms stay. Default: keep everything.
    #[arg(long, value_name = "DAYS")]
    pub retain: Option<f64>,
    /// Delete raw samples received more than DAYS ago (the diagnoses stay).
    #[arg(long, value_name = "DAYS", requires = "keep_samples")]
    pub retain_samples: Option<f64>,
    /// Serve without authentication: anyone who reaches the port reads and writes every
    /// door. Refused unless --listen is a loopback address; warns on every start.
    /// Without it, every route but /api/v1/health (then only `ok`) needs a token: make
    /// them with `doorwatch token create --db FILE`.
    #[arg(long)]
    pub no_auth: bool,
    /// Answer only requests whose `Host` is this name or address (repeat for several;
    /// without the port), against DNS rebinding. Default: any host.
    #[arg(long, value_name = "HOST")]
    pub allowed_host: Vec<String>,
    /// Serve HTTPS with this certificate chain (PEM; the service's certificate first).
    #[arg(long, value_name = "FILE", requires = "tls_key")]
    pub tls_cert: Option<PathBuf>,
    /// The private key of --tls-cert (PEM: PKCS#8, PKCS#1 or SEC1).
    #[arg(long, value_name = "FILE", requires = "tls_cert")]
    pub tls_key: Option<PathBuf>,
    /// Allow plain HTTP on a non-loopback --listen address (only behind a proxy that
    /// terminates TLS: otherwise operations travel unencrypted).
    #[arg(long, conflicts_with = "tls_cert")]
    pub insecure_http: bool,
    /// Time a client has to send a request's headers (also the TLS handshake, and the
    /// wait for the next request on a kept-alive connection); then it is closed.
    #[arg(long, value_name = "DURATION", default_value = "5s", value_parser = parse_ms)]
    pub header_timeout: u64,
    /// Time a client has to send a whole body once its headers are in; then 408.
    #[arg(long, value_name = "DURATION", default_value = "30s", value_parser = parse_ms)]
    pub body_timeout: u64,
    /// Time to answer a request once its headers are in; then 503 with Retry-After (an
    /// operation may have been stored: a retry is answered as a duplicate).
    #[arg(long, value_name = "DURATION", default_value = "60s", value_parser = parse_ms)]
    pub request_timeout: u64,
    /// A connection on which nothing moves this long, with no request being handled
    /// (e.g. a client that does not read its answer), is closed.
    #[arg(long, value_name = "DURATION", default_value = "60s", value_parser = parse_ms)]
    pub idle_timeout: u64,
    /// Most open connections; one more is closed at once.
    #[arg(long, value_name = "N", default_value_t = 1024)]
    pub max_connections: usize,
    /// Most POST requests read or processed at once; one more is answered 503 with
    /// Retry-After at once. Bodies in memory stay under this × --max-body.
    #[arg(long, value_name = "N", default_value_t = 16)]
    pub max_in_flight: usize,
    /// Most writes waiting for the database writer; one more is answered 503 (HTTP) or
    /// left unacknowledged for redelivery (MQTT).
    #[arg(long, value_name = "N", default_value_t = 1024)]
    pub writer_queue: usize,
    /// Diagnose with the built-in deterministic fake instead of a model (tests and load
    /// benchmarks only: fault when a stroke's mean |current| exceeds 2 A).
    #[arg(long, hide = true, conflicts_with = "model")]
    pub fake_diagnoser: bool,
    /// Cost of the fake diagnoser: least-squares passes per stroke.
    #[arg(long, hide = true, default_value_t = 1)]
    pub fake_cost: usize,
    /// The fake diagnoser's fault threshold on a stroke's mean |current|, A.
    #[arg(long, hide = true, default_value_t = 2.0)]
    pub fake_current_limit: f64,
}

/// `--history` of `serve`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ServeHistory {
    /// Per-door state for operations with `started_at`.
    Auto,
    /// Per-door state for every operation.
    On,
    /// No per-door state.
    Off,
}

/// A duration in milliseconds: `500ms`, `5s`, `2m`, or a bare number of seconds.
fn parse_ms(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let (num, mult) = if let Some(n) = t.strip_suffix("ms") {
        (n, 1.0)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1e3)
    } else if let Some(n) = t.strip_suffix('m') {
        (n, 60e3)
    } else {
        (t, 1e3)
    };
    match num.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 && v * mult <= 1e12 => Ok((v * mult).round() as u64),
        _ => Err(format!(
            "`{s}`: expected a duration such as 500ms, 5s or 2m"
        )),
    }
}

fn parse_bytes(s: &str) -> Result<usize, String> {
    let (num, mult) = match s.trim().char_indices().last() {
        Some((k, 'k' | 'K')) => (&s[..k], 1usize << 10),
        Some((k, 'm' | 'M')) => (&s[..k], 1 << 20),
        Some((k, 'g' | 'G')) => (&s[..k], 1 << 30),
        _ => (s, 1),
    };
    num.trim()
        .parse::<usize>()
        .ok()
        .and_then(|n| n.checked_mul(mult))
        .ok_or_else(|| format!("`{s}`: expected a number of bytes such as 16M, 512k or 1048576"))
}

/// Loads `--model`, with a clear message when the file is missing.
fn load_model(path: &Path) -> anyhow::Result<Arc<DoorModel>> {
    if !path.is_file() {
        anyhow::bail!(
            "{}: no such model file (make one with `doorwatch train`, or run `doorwatch demo` \
             and use ./doorwatch-demo/model.json)",
            path.display()
        );
    }
    let model =
        DoorModel::load(path).with_context(|| format!("loading the model {}", path.display()))?;
    Ok(Arc::new(model))
}

/// Runs `doorwatch serve`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (engine, model): (Engine, String) = if args.fake_diagnoser {
        let fake: Arc<dyn Diagnoser> = Arc::new(FakeDiagnoser {
            passes: args.fake_cost.max(1),
            current_limit_a: args.fake_current_limit,
        });
        (
            fake.into(),
            format!(
                "fake diagnoser (testing only: fault when mean |i| > {} A; cost {} passes)",
                args.fake_current_limit,
                args.fake_cost.max(1)
            ),
        )
    } else {
        let path = args.model.clone().context("--model is required")?;
        let model = load_model(&path)?;
        let mode = match args.history {
            ServeHistory::Auto => HistoryMode::Auto,
            ServeHistory::On => HistoryMode::On,
            ServeHistory::Off => HistoryMode::Off,
        };
        let engine = if mode == HistoryMode::Off {
            let d: Arc<dyn Diagnoser> = model;
            d.into()
        } else {
            let config = HistoryConfig {
                commissioning_ops: args.commissioning_ops,
                ..HistoryConfig::default()
            };
            config.check()?;
            Engine::PerDoor {
                judge: PerDoor { model, config },
                mode,
            }
        };
        (engine, path.display().to_string())
    };
    let config = ServiceConfig {
        db: args.db.clone(),
        db_password_file: args.db_password_file.clone(),
        listen: args.listen.clone(),
        keep_samples: args.keep_samples,
        max_body_bytes: args.max_body,
        max_samples_per_stroke: args.max_samples,
        max_batch: args.max_batch,
        mqtt: match &args.mqtt {
            Some(url) => Some(MqttConfig {
                url: url.clone(),
                topic: args.mqtt_topic.clone(),
                share_group: args.mqtt_share.clone(),
                client_id: args.mqtt_client_id.clone(),
                auth: args.login.auth()?,
                max_inflight: args.mqtt_inflight,
            }),
            None => None,
        },
        nats: match &args.nats {
            Some(url) => Some(doorwatch_server::nats::NatsConfig {
                stream: args.nats_stream.clone(),
                partitions: args.nats_partitions,
                ..args.nats_login.config(url)?
            }),
            None => None,
        },
        model: model.clone(),
        auth: !args.no_auth,
        allowed_hosts: args.allowed_host.clone(),
        retain_days: args.retain,
        retain_samples_days: args.retain_samples,
        transport: TransportConfig {
            tls: match (&args.tls_cert, &args.tls_key) {
                (Some(cert), Some(key)) => Some(TlsFiles {
                    cert: cert.clone(),
                    key: key.clone(),
                }),
                _ => None,
            },
            insecure_http: args.insecure_http,
            header_timeout_ms: args.header_timeout,
            body_timeout_ms: args.body_timeout,
            request_timeout_ms: args.request_timeout,
            idle_timeout_ms: args.idle_timeout,
            max_connections: args.max_connections,
            max_in_flight: args.max_in_flight,
            writer_queue: args.writer_queue,
        },
    };
    config.check()?;
    if config.transport.insecure_http
        && config.transport.tls.is_none()
        && !config.listen_addr()?.ip().is_loopback()
    {
        tracing::warn!(
            listen = %config.listen,
            "plain HTTP off loopback (--insecure-http): operations travel unencrypted unless a proxy in front terminates TLS"
        );
    }
    let per_door = match &engine {
        Engine::PerDoor { judge, mode } => Some((judge.model.calibration().is_some(), *mode)),
        Engine::Stateless(_) => None,
    };
    let server = Server::start(config.clone(), engine)?;
    let url = server.url();
    // The banner is best effort: a closed stdout (a supervisor that read the first
    // line and went away) must not stop the service.
    let mut out = std::io::stdout().lock();
    let _ = writeln!(out, "doorwatch serve: listening on {url}");
    let _ = writeln!(out, "  dashboard  {url}/");
    let _ = writeln!(
        out,
        "  API        {url}/api/v1  (description: {url}/api/v1/openapi.json)"
    );
    let is_pg = config
        .db
        .to_str()
        .is_some_and(doorwatch_server::store::pg::is_postgres_url);
    let _ = writeln!(
        out,
        "  database   {} ({}; raw samples {})",
        config.db.display(),
        if is_pg {
            "PostgreSQL, committed before acknowledged"
        } else {
            "WAL, synchronous=FULL"
        },
        if config.keep_samples {
            "kept"
        } else {
            "not kept"
        }
    );
    if let Some(m) = &config.mqtt {
        let _ = writeln!(
            out,
            "  MQTT       {} subscribed to {} (QoS 1, at most {} in flight{})",
            m.url,
            m.subscription(),
            m.max_inflight,
            match &m.auth.username {
                Some(u) => format!(", user {u}"),
                None => String::new(),
            }
        );
    }
    if let Some(n) = &config.nats {
        let _ = writeln!(
            out,
            "  NATS       {} stream {}, {} partitions (owned: see /api/v1/health)",
            n.url, n.stream, n.partitions
        );
    }
    let t = &config.transport;
    let _ = writeln!(
        out,
        "  transport  {}; at most {} connections, {} POSTs in flight (503 beyond)",
        if t.tls.is_some() {
            "HTTPS"
        } else if t.insecure_http {
            "plain HTTP (--insecure-http)"
        } else {
            "plain HTTP (loopback)"
        },
        t.max_connections,
        t.max_in_flight
    );
    let _ = writeln!(out, "  model      {model}");
    if config.auth {
        let live = server
            .service()
            .store
            .tokens()
            .map(|t| t.iter().filter(|t| t.revoked_at.is_none()).count())
            .unwrap_or(0);
        let _ = writeln!(
            out,
            "  auth       tokens required ({live} in force{})",
            if live == 0 {
                format!(
                    "; make one: doorwatch token create --db {} --name NAME --scope read",
                    config.db.display()
                )
            } else {
                String::new()
            }
        );
    } else {
        let _ = writeln!(
            out,
            "  auth       OFF (--no-auth): anyone who reaches {url} reads and writes every door"
        );
    }
    if let Some((calibrated, mode)) = per_door {
        let _ = writeln!(
            out,
            "  doors      per-door state ({}), {}",
            match mode {
                HistoryMode::On => "every operation",
                _ => "operations with started_at",
            },
            if calibrated {
                "fleet calibration of the model"
            } else {
                "no fleet calibration (make one: doorwatch calibrate --db FILE)"
            }
        );
    }
    let _ = writeln!(
        out,
        "Stop with Ctrl-C (in-flight operations are finished first)."
    );
    let _ = out.flush();
    drop(out);
    server.run_until_signal()?;
    eprintln!("doorwatch serve: stopped");
    Ok(())
}
