//! NATS JetStream ingestion (`serve --nats`): several instances share one stream so that
//! **one door's operations are handled by one instance at a time, in order**.
//!
//! # Design (works on nats-server 2.9)
//!
//! - **Subjects.** Producers publish an operation to `doorwatch.ops.{door}` (the payload
//!   is the `POST /api/v1/operations` body, JSON, or CBOR with the header
//!   `Content-Type: application/cbor`; `Nats-Msg-Id: {door}/{operation}` for JetStream's
//!   de-duplication window). The **server** maps that subject to a partition,
//!   `doorwatch.ops.{door}` → `doorwatch.ops.{P}.{door}`, with its own
//!   `{{partition(N,1)}}` function (FNV-1a 32 of the door id, mod N: see
//!   [`partition_of`]). We chose the server-side mapping over a publisher-computed
//!   partition because then producers need not know N nor the hash, and no producer can
//!   put a door in the wrong partition; nats-server 2.9 cannot put the transform in the
//!   stream (`subject_transform` needs 2.10 and 2.9 silently ignores it), so it is an
//!   operator's server configuration ([`mapping_config`]). At start `serve` checks that
//!   the mapping is in place, with the same N (a few probe messages, recognised by the
//!   header `Doorwatch-Probe` and skipped by the consumers), and refuses to start with
//!   the configuration lines to add otherwise.
//! - **Stream.** `--nats-stream` (default `doorwatch`), subjects `doorwatch.ops.*.*`,
//!   created if missing (file storage, 2 min de-duplication window).
//! - **Partitions.** One durable pull consumer per partition, `doorwatch-p{N}`, filter
//!   `doorwatch.ops.{N}.*`, explicit acknowledgement, **`max_ack_pending` = 1**, ack wait
//!   [`ACK_WAIT`] (kept alive with `+WPI` progress every [`PROGRESS_EVERY`] while an
//!   operation is being diagnosed). With one message outstanding per partition the
//!   server itself never hands out a door's next operation before the previous one is
//!   acknowledged (or terminated) — whichever instance asks — so the order holds through
//!   redeliveries and takeovers too: a redelivered message comes back before any later
//!   one (nats-server serves its redelivery queue first).
//! - **Ownership** ([`lease`]): the KV bucket `doorwatch-owners` (`max_age` =
//!   [`LEASE_TTL`]), key `p-{N}` per partition, value the instance id; `i-{ID}` per live
//!   instance. Every [`TICK`] an instance renews its keys (`update` with the revision it
//!   holds), counts the live instances, takes free partitions (`create`) up to its fair
//!   share ⌈P / instances⌉ and gives back (finishes the current message, then deletes the
//!   key) what it holds beyond it. A renewal that fails means the partition is lost: its
//!   worker stops after the current message. A dead instance's keys expire within
//!   [`LEASE_TTL`]; a survivor takes them on its next tick: ≤ TTL + TICK (7 s) plus, for
//!   a message the dead one held, the rest of its ack wait (≤ 5 s, already running).
//! - **Acknowledgement after the commit.** Accepted (stored, or an idempotent
//!   duplicate): `+ACK`. A committed operation whose ack was lost (instance killed in
//!   between) is redelivered and answered by the store as a duplicate (same
//!   `(door_id, operation_id)`). Refused for a reason other than the store (malformed,
//!   invalid, the subject's door ≠ the payload's `door_id`, an id reused with different
//!   content): a dead letter (`GET /api/v1/rejected`) then `+TERM`, never redelivered.
//!   Store failure (or the writer's queue full): `-NAK` with a 1 s delay (redelivered,
//!   still first in its partition).
//! - Door ids with `.` cannot travel over NATS (a subject token): `replay --nats`
//!   refuses them.

pub mod consumer;
pub mod lease;
pub mod publish;

use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// The subject prefix: producers publish to `doorwatch.ops.{door}`, the server maps it to
/// `doorwatch.ops.{partition}.{door}`.
pub const SUBJECT_PREFIX: &str = "doorwatch.ops";
/// The KV bucket of the partition leases.
pub const OWNERS_BUCKET: &str = "doorwatch-owners";
/// A lease lives this long without renewal.
pub const LEASE_TTL: Duration = Duration::from_secs(6);
/// Leases are renewed, and free partitions looked for, this often.
pub const TICK: Duration = Duration::from_secs(1);
/// Ack wait of the partition consumers.
pub const ACK_WAIT: Duration = Duration::from_secs(5);
/// `+WPI` (work in progress) this often while an operation is being handled.
pub const PROGRESS_EVERY: Duration = Duration::from_secs(2);
/// The header that marks the start-up mapping probes (acknowledged and skipped).
pub const PROBE_HEADER: &str = "Doorwatch-Probe";
/// Where NATS operations are recorded as coming from (the `source` column, `nats`); the
/// subject is kept in each dead letter.
pub const ORIGIN: crate::store::Origin = crate::store::Origin::Nats;

/// NATS JetStream ingestion settings. The password and token are never serialised and
/// never shown by `Debug`.
#[derive(Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NatsConfig {
    /// Server, `nats://HOST:PORT` (plain) or `tls://HOST:PORT` (TLS, rustls with ring).
    pub url: String,
    /// The stream (created if missing, subjects `doorwatch.ops.*.*`).
    pub stream: String,
    /// Number of partitions; the server's mapping must use the same.
    pub partitions: u32,
    /// Login user name (password from `DOORWATCH_NATS_PASSWORD` or a file).
    pub user: Option<String>,
    /// Login password (needs `user`).
    #[serde(skip_serializing)]
    pub password: Option<String>,
    /// Login token (instead of a user and password).
    #[serde(skip_serializing)]
    pub token: Option<String>,
    /// PEM file of the CA certificates that sign the server's certificate (`tls://`).
    pub ca_file: Option<PathBuf>,
    /// This instance's id in the leases; default `HOST-PID-MILLIS`-like, fresh each start.
    pub instance: Option<String>,
}

impl std::fmt::Debug for NatsConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NatsConfig")
            .field("url", &self.url)
            .field("stream", &self.stream)
            .field("partitions", &self.partitions)
            .field("user", &self.user)
            .field("password", &self.password.as_ref().map(|_| "<redacted>"))
            .field("token", &self.token.as_ref().map(|_| "<redacted>"))
            .field("ca_file", &self.ca_file)
            .field("instance", &self.instance)
            .finish()
    }
}

impl Default for NatsConfig {
    fn default() -> Self {
        NatsConfig {
            url: "nats://127.0.0.1:4222".into(),
            stream: "doorwatch".into(),
            partitions: NatsConfig::DEFAULT_PARTITIONS,
            user: None,
            password: None,
            token: None,
            ca_file: None,
            instance: None,
        }
    }
}

/// Why a NATS setting or connection failed.
#[derive(Debug, thiserror::Error)]
pub enum NatsError {
    /// A setting is out of range.
    #[error("invalid NATS setting: {0}")]
    Setting(String),
    /// The server could not be reached, refused us, or is not set up.
    #[error("NATS server {url}: {message}")]
    Server {
        /// The server URL.
        url: String,
        /// What went wrong.
        message: String,
    },
}

/// Most bytes of a NATS password or token.
pub const MAX_SECRET_BYTES: usize = 4096;

impl NatsConfig {
    /// Default [`NatsConfig::partitions`].
    pub const DEFAULT_PARTITIONS: u32 = 16;

    /// Validates the settings (without connecting or reading files).
    pub fn check(&self) -> Result<(), NatsError> {
        let bad = |m: String| Err(NatsError::Setting(m));
        let rest = match self.url.split_once("://") {
            Some(("nats" | "tls", rest)) => rest,
            _ => {
                return bad(format!(
                    "`{}`: expected nats://HOST:PORT or tls://HOST:PORT",
                    crate::logsafe::log_safe(&self.url)
                ));
            }
        };
        if rest.is_empty() || rest.contains(['/', '@', ' ']) {
            return bad(format!(
                "`{}`: expected nats://HOST:PORT (credentials go in --nats-user and \
                 DOORWATCH_NATS_PASSWORD or a file, never in the URL)",
                crate::logsafe::log_safe(&self.url)
            ));
        }
        let name_ok = |s: &str| {
            !s.is_empty()
                && s.len() <= 64
                && s.bytes()
                    .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        };
        if !name_ok(&self.stream) {
            return bad(format!(
                "stream `{}`: 1 to 64 ASCII letters, digits, `-`, `_`",
                crate::logsafe::log_safe(&self.stream)
            ));
        }
        if let Some(i) = &self.instance
            && !name_ok(i)
        {
            return bad("instance id: 1 to 64 ASCII letters, digits, `-`, `_`".into());
        }
        if !(1..=1024).contains(&self.partitions) {
            return bad(format!("partitions {} is outside 1–1024", self.partitions));
        }
        if self.password.is_some() && self.user.is_none() {
            return bad("a NATS password needs a user name (--nats-user)".into());
        }
        if self.token.is_some() && self.user.is_some() {
            return bad("give a NATS user and password or a token, not both".into());
        }
        if let Some(u) = &self.user
            && (u.is_empty() || u.len() > 256 || u.chars().any(|c| c.is_control() || c == ' '))
        {
            return bad("the NATS user name must have 1 to 256 bytes without spaces".into());
        }
        for s in [&self.password, &self.token].into_iter().flatten() {
            if s.is_empty() || s.len() > MAX_SECRET_BYTES {
                return bad(format!(
                    "a NATS password or token must have 1 to {MAX_SECRET_BYTES} bytes"
                ));
            }
        }
        if self.ca_file.is_some() && !self.url.starts_with("tls://") {
            return bad("a CA file (--nats-ca) needs a tls:// URL".into());
        }
        Ok(())
    }

    fn fail(&self, message: impl std::fmt::Display) -> NatsError {
        NatsError::Server {
            url: self.url.clone(),
            message: message.to_string(),
        }
    }

    /// Connects (login, TLS) with a client name.
    pub async fn connect(&self, name: &str) -> Result<async_nats::Client, NatsError> {
        let mut opts = async_nats::ConnectOptions::new()
            .name(name)
            .connection_timeout(Duration::from_secs(5))
            .ping_interval(Duration::from_secs(10));
        if let (Some(u), Some(p)) = (&self.user, &self.password) {
            opts = opts.user_and_password(u.clone(), p.clone());
        } else if let Some(u) = &self.user {
            opts = opts.user_and_password(u.clone(), String::new());
        }
        if let Some(t) = &self.token {
            opts = opts.token(t.clone());
        }
        if self.url.starts_with("tls://") {
            opts = opts.require_tls(true);
            if let Some(ca) = &self.ca_file {
                opts = opts.add_root_certificates(ca.clone());
            }
        }
        opts.connect(self.url.as_str())
            .await
            .map_err(|e| self.fail(describe(&e)))
    }

    /// The stream's subjects filter, `doorwatch.ops.*.*`.
    pub fn stream_subjects() -> String {
        format!("{SUBJECT_PREFIX}.*.*")
    }

    /// Gets the stream, creating it if missing; refuses one without our subjects.
    pub async fn ensure_stream(
        &self,
        js: &async_nats::jetstream::Context,
    ) -> Result<async_nats::jetstream::stream::Stream, NatsError> {
        use async_nats::jetstream::stream;
        let mut s = js
            .get_or_create_stream(stream::Config {
                name: self.stream.clone(),
                subjects: vec![Self::stream_subjects()],
                storage: stream::StorageType::File,
                duplicate_window: Duration::from_secs(120),
                ..Default::default()
            })
            .await
            .map_err(|e| self.fail(format!("stream `{}`: {e}", self.stream)))?;
        let info = s
            .info()
            .await
            .map_err(|e| self.fail(format!("stream `{}`: {e}", self.stream)))?;
        if !info.config.subjects.contains(&Self::stream_subjects()) {
            return Err(self.fail(format!(
                "the existing stream `{}` has subjects {:?}, not `{}`: give another \
                 --nats-stream or change its subjects",
                self.stream,
                info.config.subjects,
                Self::stream_subjects()
            )));
        }
        Ok(s)
    }
}

/// The text of a connection error: async-nats's, with the
/// authorisation case made clear.
fn describe(e: &async_nats::ConnectError) -> String {
    let t = e.to_string();
    let lower = t.to_ascii_lowercase();
    if lower.contains("authoriz") {
        format!("the server refused the login ({t}): check the NATS user and password or token")
    } else if lower.contains("peer certificate") || lower.contains("unknownissuer") {
        format!(
            "the server's TLS certificate is not trusted ({t}): use a tls:// URL with --nats-ca, \
             the PEM file of the CA that signs it (without it: the system's roots)"
        )
    } else {
        t
    }
}

/// The partition of a door: FNV-1a (32 bit) of the door id's bytes, mod `partitions` —
/// what nats-server's `{{partition(N,1)}}` computes for the subject token. Test vectors
/// (checked in the tests against a real server): `T01-D1` → 0, `T02-D3` → 9 of 16
/// (FNV-1a 32: `0xb24b7490`, `0xd8aad5e9`).
pub fn partition_of(door: &str, partitions: u32) -> u32 {
    let mut h: u32 = 0x811c_9dc5;
    for b in door.bytes() {
        h ^= u32::from(b);
        h = h.wrapping_mul(0x0100_0193);
    }
    h % partitions.max(1)
}

/// The server configuration lines of the partition mapping for `partitions`.
pub fn mapping_config(partitions: u32) -> String {
    format!(
        "mappings = {{\n  \"{SUBJECT_PREFIX}.*\": \"{SUBJECT_PREFIX}.{{{{partition({partitions},1)}}}}.{{{{wildcard(1)}}}}\"\n}}"
    )
}

/// Checks that the server maps `doorwatch.ops.{door}` to the partition [`partition_of`]
/// computes with our number of partitions (three probe doors).
async fn check_mapping(
    client: &async_nats::Client,
    cfg: &NatsConfig,
    instance: &str,
) -> Result<(), NatsError> {
    use futures_util::StreamExt;
    let refuse = |what: String| {
        cfg.fail(format!(
            "{what}. The server must map each door's subject to its partition; add to the \
             nats-server configuration (then reload it):\n{}",
            mapping_config(cfg.partitions)
        ))
    };
    for k in 0..3 {
        let door = format!("_probe-{k}-{instance}");
        let mut sub = client
            .subscribe(format!("{SUBJECT_PREFIX}.*.{door}"))
            .await
            .map_err(|e| cfg.fail(e))?;
        let mut headers = async_nats::HeaderMap::new();
        headers.insert(PROBE_HEADER, "1");
        client
            .publish_with_headers(format!("{SUBJECT_PREFIX}.{door}"), headers, "".into())
            .await
            .map_err(|e| cfg.fail(e))?;
        client.flush().await.map_err(|e| cfg.fail(e))?;
        let got = tokio::time::timeout(Duration::from_secs(3), sub.next()).await;
        let _ = sub.unsubscribe().await;
        let Ok(Some(msg)) = got else {
            return Err(refuse(format!(
                "a message to `{SUBJECT_PREFIX}.{door}` did not arrive on \
                 `{SUBJECT_PREFIX}.<partition>.{door}` (no subject mapping)"
            )));
        };
        let expected = partition_of(&door, cfg.partitions);
        let token = msg.subject.as_str().split('.').nth(2).unwrap_or("");
        if token != expected.to_string() {
            return Err(refuse(format!(
                "door `{door}` was mapped to partition {token}, not {expected}: the mapping \
                 does not use {} partitions (--nats-partitions)",
                cfg.partitions
            )));
        }
    }
    Ok(())
}

/// What `/health` shows of the NATS ingestion.
#[derive(Debug, Default)]
pub struct NatsStatus {
    /// Connected (and set up).
    pub connected: AtomicBool,
    /// The partitions this instance owns now.
    pub owned: Mutex<std::collections::BTreeSet<u32>>,
    /// This instance's lease id.
    pub instance: Mutex<String>,
    /// Stop as a killed instance would (tests of the takeover): once set, nothing more
    /// is acknowledged and, at the stop, no lease is given back (they expire).
    pub abandon: AtomicBool,
}

impl NatsStatus {
    /// The owned partitions, ascending.
    pub fn owned(&self) -> Vec<u32> {
        self.owned
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .copied()
            .collect()
    }

    /// The JSON of `/health`.
    pub fn json(&self, cfg: &NatsConfig) -> serde_json::Value {
        serde_json::json!({
            "url": cfg.url,
            "stream": cfg.stream,
            "partitions": cfg.partitions,
            "instance": *self.instance.lock().unwrap_or_else(|e| e.into_inner()),
            "connected": self.connected.load(Ordering::Relaxed),
            "owned": self.owned(),
        })
    }
}

/// A fresh instance id.
fn fresh_instance() -> String {
    format!(
        "serve-{}-{}",
        std::process::id(),
        crate::time::now_ms() % 1_000_000_000
    )
}

/// Runs the NATS ingestion until `stop` turns true. Reports on `ready` once the stream,
/// the mapping and the lease bucket are in place (or the first error).
pub async fn run(
    service: std::sync::Arc<crate::Service>,
    cfg: NatsConfig,
    stop: tokio::sync::watch::Receiver<bool>,
    ready: std::sync::mpsc::Sender<Result<(), crate::ServerError>>,
) {
    let instance = cfg.instance.clone().unwrap_or_else(fresh_instance);
    *service
        .nats_status
        .instance
        .lock()
        .unwrap_or_else(|e| e.into_inner()) = instance.clone();
    let setup = async {
        let client = cfg.connect(&format!("doorwatch-{instance}")).await?;
        let js = async_nats::jetstream::new(client.clone());
        let stream = cfg.ensure_stream(&js).await?;
        check_mapping(&client, &cfg, &instance).await?;
        let owners = lease::bucket(&js)
            .await
            .map_err(|e| cfg.fail(format!("lease bucket `{OWNERS_BUCKET}`: {e}")))?;
        Ok::<_, NatsError>((client, stream, owners))
    };
    let mut stopping = stop.clone();
    let setup = tokio::select! {
        _ = stopping.wait_for(|s| *s) => return,
        r = tokio::time::timeout(Duration::from_secs(14), setup) => r,
    };
    let (client, stream, owners) = match setup {
        Ok(Ok(x)) => x,
        Ok(Err(e)) => {
            let _ = ready.send(Err(crate::ServerError::Nats(e)));
            return;
        }
        Err(_) => {
            let e = cfg.fail("no JetStream set-up within 14 s");
            let _ = ready.send(Err(crate::ServerError::Nats(e)));
            return;
        }
    };
    service.nats_status.connected.store(true, Ordering::Relaxed);
    tracing::info!(
        instance,
        stream = cfg.stream,
        partitions = cfg.partitions,
        "NATS JetStream ingestion ready"
    );
    let _ = ready.send(Ok(()));
    let leases = lease::Leases::new(owners, instance, cfg.partitions);
    leases.run(service.clone(), stream, stop).await;
    service
        .nats_status
        .connected
        .store(false, Ordering::Relaxed);
    let _ = tokio::time::timeout(Duration::from_secs(2), client.flush()).await;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_partition_vectors() {
        // FNV-1a 32 of "a" is 0xe40c292c (the published test vector).
        assert_eq!(partition_of("a", u32::MAX), 0xe40c_292c);
        assert_eq!(partition_of("anything", 1), 0);
        assert_eq!(partition_of("T01-D1", 16), 0);
        assert_eq!(partition_of("T02-D3", 16), 9);
        assert!((0..1000).all(|k| partition_of(&format!("T{k}-D1"), 16) < 16));
    }

    #[test]
    fn settings_are_checked_and_secrets_not_shown() {
        let ok = NatsConfig::default();
        assert!(ok.check().is_ok());
        for bad in [
            NatsConfig {
                url: "http://x:1".into(),
                ..NatsConfig::default()
            },
            NatsConfig {
                url: "nats://user:pw@x:1".into(),
                ..NatsConfig::default()
            },
            NatsConfig {
                stream: "a.b".into(),
                ..NatsConfig::default()
            },
            NatsConfig {
                partitions: 0,
                ..NatsConfig::default()
            },
            NatsConfig {
                password: Some("pw".into()),
                ..NatsConfig::default()
            },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
        let secret = NatsConfig {
            user: Some("u".into()),
            password: Some("hunter2".into()),
            ..NatsConfig::default()
        };
        assert!(!format!("{secret:?}").contains("hunter2"));
        assert!(!serde_json::to_string(&secret).unwrap().contains("hunter2"));
        assert!(mapping_config(16).contains("{{partition(16,1)}}.{{wildcard(1)}}"));
    }
}
