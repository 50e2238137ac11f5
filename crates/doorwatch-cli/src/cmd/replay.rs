//! `doorwatch replay`: send a dataset's operations to a running service (HTTP), to an
//! MQTT broker or to NATS JetStream — backfill and load generator.

use anyhow::Context;
use doorwatch::dataset::{ReadOptions, SizeHint, Source};
use doorwatch_server::payload::Encoding;
use doorwatch_server::replay::{Prepared, ReplayConfig, Replayer, Target};
use std::path::PathBuf;

const REPLAY_HELP: &str = "\
Reads a dataset (a folder with manifest.csv, or a .jsonl file) in batches and sends
every operation: over HTTP to `POST /api/v1/operations` of a running `doorwatch
serve` (an answer means the operation is committed), or published at QoS 1 to an
MQTT broker (an acknowledgement means the broker has it). Prints counts, throughput
and latency percentiles; exits with status 1 if any operation was not acknowledged.

Examples:

  doorwatch replay data/ --to http://127.0.0.1:8080

  doorwatch replay data/ --to https://doorwatch.example:8443 --ca service-ca.pem

  doorwatch replay ops.jsonl --to http://127.0.0.1:8080 --rate 200 --concurrency 8

  doorwatch replay data/ --mqtt mqtt://127.0.0.1:1883 --ack-log acked.tsv

  doorwatch replay data/ --nats nats://127.0.0.1:4222 --cbor

  doorwatch replay ops.jsonl --to http://127.0.0.1:8080 --cbor

  DOORWATCH_MQTT_PASSWORD=... doorwatch replay data/ --mqtt mqtts://broker:8883
      --mqtt-ca ca.pem --mqtt-user train-01";

/// Arguments of `doorwatch replay`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = REPLAY_HELP)]
pub struct Args {
    /// The dataset: a folder (with manifest.csv) or a JSON Lines file (.jsonl).
    #[arg(value_name = "DATASET")]
    pub dataset: PathBuf,
    /// The service, http://HOST:PORT or https://HOST:PORT (with --ca). An answer 503
    /// (the service busy; `Retry-After`) is retried, up to 5 attempts in all.
    #[arg(
        long,
        value_name = "URL",
        required_unless_present_any = ["mqtt", "nats"],
        conflicts_with_all = ["mqtt", "nats"]
    )]
    pub to: Option<String>,
    /// For an https:// service: the certificate(s) to trust, PEM — the service's own
    /// certificate (self-signed) or the CA that signed it. Only these are trusted.
    #[arg(long, value_name = "FILE", requires = "to")]
    pub ca: Option<PathBuf>,
    /// Publish to this MQTT broker instead, mqtt://HOST[:PORT] or mqtts://HOST[:PORT].
    #[arg(long, value_name = "URL", conflicts_with = "nats")]
    pub mqtt: Option<String>,
    /// Publish to this NATS server's JetStream instead, nats://HOST:PORT or
    /// tls://HOST:PORT: subject doorwatch.ops.{door}, header Nats-Msg-Id
    /// {door}/{operation} (a repeat within the stream's de-duplication window is
    /// counted as already stored). An acknowledgement means the stream has it.
    #[arg(long, value_name = "URL")]
    pub nats: Option<String>,
    /// The NATS login and TLS files.
    #[command(flatten)]
    pub nats_login: super::nats_login::NatsLogin,
    /// MQTT topic; `{door}` is replaced by the door id.
    #[arg(
        long,
        value_name = "TOPIC",
        default_value = "doorwatch/{door}/operations",
        requires = "mqtt"
    )]
    pub topic: String,
    /// The MQTT login and TLS files.
    #[command(flatten)]
    pub login: super::mqtt_login::MqttLogin,
    /// Operations per second (0: as fast as the service answers). With a rate, latency
    /// is measured from each operation's scheduled send time.
    #[arg(long, value_name = "OPS_PER_S", default_value_t = 0.0)]
    pub rate: f64,
    /// Requests in flight at once (HTTP connections; MQTT QoS 1 window).
    #[arg(long, value_name = "N", default_value_t = 4)]
    pub concurrency: usize,
    /// Send the dataset N times; copies after the first get operation ids suffixed
    /// `.r1`, `.r2`, … (the id alphabet allows `.`) (new operations: load generation).
    #[arg(long, value_name = "N", default_value_t = 1)]
    pub repeat: usize,
    /// Per-request timeout, seconds.
    #[arg(long, value_name = "S", default_value_t = 60.0)]
    pub timeout: f64,
    /// Write `DOOR_ID<TAB>OPERATION_ID` for every acknowledged operation to FILE, as the
    /// acknowledgements arrive.
    #[arg(long, value_name = "FILE")]
    pub ack_log: Option<PathBuf>,
    /// Print the report as JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// A file holding the API token (`doorwatch token create --scope ingest`), sent as
    /// `Authorization: Bearer …`. Default: the environment variable DOORWATCH_TOKEN, if
    /// set. (Never on the command line, where other users see it.)
    #[arg(long, value_name = "FILE")]
    pub token_file: Option<PathBuf>,
    /// Send the operations as CBOR (RFC 8949) instead of JSON, the sample columns as
    /// RFC 8746 typed arrays of float64 (tag 86): `Content-Type: application/cbor` over
    /// HTTP, the MQTT v5 content-type property `application/cbor` over MQTT.
    #[arg(long)]
    pub cbor: bool,
}

/// Operations read (and held serialised) at a time.
const BATCH: usize = 256;

/// Runs `doorwatch replay`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let target = match (&args.to, &args.mqtt, &args.nats) {
        (Some(u), _, _) => Target::Http(u.trim_end_matches('/').to_string()),
        (None, Some(m), _) => Target::Mqtt {
            url: m.clone(),
            topic: args.topic.clone(),
            auth: args.login.auth()?,
        },
        (None, None, Some(n)) => Target::Nats(args.nats_login.config(n)?),
        (None, None, None) => {
            anyhow::bail!("give --to http(s)://HOST:PORT, --mqtt URL or --nats URL")
        }
    };
    let cfg = ReplayConfig {
        target,
        rate: args.rate,
        concurrency: args.concurrency,
        repeat: args.repeat,
        timeout_s: args.timeout,
        token: super::token::api_token(args.token_file.as_deref())?,
        ca: args.ca.clone(),
    };
    cfg.check()?;
    let opts = ReadOptions::default();
    let source = Source::open(&args.dataset, &opts)?;
    let per_pass = match source.size_hint() {
        SizeHint::Operations(n) => n,
        SizeHint::Bytes(_) => count_lines(&args.dataset)?,
    };
    let total = per_pass * args.repeat as u64;
    let pb = super::common::progress(total, "replay");
    let mut replayer = Replayer::new(&cfg, args.ack_log.as_deref())?;
    let encoding = if args.cbor {
        Encoding::Cbor
    } else {
        Encoding::Json
    };
    let mut done = 0u64;
    // A dataset that fits in one batch is read and serialised once for every copy (so
    // that a load test measures the service, not the reading); larger ones stream.
    let mut cached: Option<Vec<Prepared>> = None;
    for copy in 0..args.repeat {
        if let Some(prepared) = &cached {
            let base = done;
            replayer.send(prepared, copy, &|n| pb.set_position(base + n))?;
            done += prepared.len() as u64;
            continue;
        }
        let mut batches = 0;
        let mut last = Vec::new();
        for batch in source.batches(&opts, BATCH)? {
            let batch = batch?;
            let prepared = batch
                .operations
                .iter()
                .map(|op| Prepared::with_encoding(op, encoding))
                .collect::<Result<Vec<_>, _>>()?;
            let base = done;
            replayer.send(&prepared, copy, &|n| pb.set_position(base + n))?;
            done += prepared.len() as u64;
            batches += 1;
            last = prepared;
        }
        if batches == 1 {
            cached = Some(last);
        }
    }
    pb.finish_and_clear();
    let r = replayer.finish()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let what = match &cfg.target {
            Target::Http(u) => format!("to {u}"),
            Target::Mqtt { url, .. } => format!("to MQTT broker {url}"),
            Target::Nats(n) => format!("to NATS JetStream {}", n.url),
        };
        println!(
            "replayed {} operations {what} in {:.2} s",
            r.sent, r.elapsed_s
        );
        println!(
            "  acknowledged {} ({} new, {} already stored), refused {}, failed {}",
            r.accepted + r.duplicates,
            r.accepted,
            r.duplicates,
            r.rejected,
            r.failed
        );
        println!(
            "  throughput   {:.1} operations/s ({:.1} MB/s of bodies)",
            r.throughput_per_s,
            r.bytes_sent as f64 / 1e6 / r.elapsed_s.max(1e-9)
        );
        println!(
            "  latency ms   p50 {:.2}  p90 {:.2}  p99 {:.2}  max {:.2}",
            r.latency_ms.p50, r.latency_ms.p90, r.latency_ms.p99, r.latency_ms.max
        );
        for p in &r.problems {
            println!("  problem: {p}");
        }
    }
    if r.rejected + r.failed > 0 {
        anyhow::bail!(
            "{} of {} operations were not acknowledged ({} refused, {} failed)",
            r.rejected + r.failed,
            r.sent,
            r.rejected,
            r.failed
        );
    }
    Ok(())
}

fn count_lines(path: &std::path::Path) -> anyhow::Result<u64> {
    use std::io::BufRead;
    let f = std::fs::File::open(path).with_context(|| format!("{}", path.display()))?;
    let mut n = 0;
    for line in std::io::BufReader::new(f).split(b'\n') {
        let line = line.with_context(|| format!("{}", path.display()))?;
        if line.iter().any(|b| !b.is_ascii_whitespace()) {
            n += 1;
        }
    }
    Ok(n)
}
