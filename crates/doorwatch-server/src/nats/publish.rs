//! Publishing operations to JetStream (`replay --nats`): subject `doorwatch.ops.{door}`
//! (the server maps it to the door's partition), header `Nats-Msg-Id: {door}/{operation}`
//! (JetStream drops a repeat within the stream's de-duplication window and says so in
//! its acknowledgement) and `Content-Type`; each message counts once the stream has
//! acknowledged it (stored on the server, not yet in a doorwatch database).

use super::{NatsConfig, NatsError, SUBJECT_PREFIX};
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// One message to publish.
pub struct Item {
    /// The door (the subject's last token).
    pub door: String,
    /// The operation id.
    pub id: String,
    /// The payload.
    pub body: Vec<u8>,
    /// `application/json` or `application/cbor`.
    pub content_type: &'static str,
    /// When to send it (none: at once); latency is measured from it.
    pub at: Option<Instant>,
}

/// What became of one message.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// The stream acknowledged it; `duplicate`: it already had this `Nats-Msg-Id`.
    Stored {
        /// A repeat within the de-duplication window.
        duplicate: bool,
        /// From the scheduled (or actual) send to the acknowledgement, ms.
        latency_ms: f64,
    },
    /// Not sendable (a door id that is not a subject token).
    Refused(String),
    /// Not acknowledged (no stream takes the subject, timeout, connection lost).
    Failed(String),
}

/// Whether `door` can be one subject token.
pub fn is_subject_token(door: &str) -> bool {
    !door.is_empty()
        && door
            .bytes()
            .all(|b| b.is_ascii_graphic() && !matches!(b, b'.' | b'*' | b'>'))
}

/// A JetStream connection on its own small runtime (the replay client is synchronous).
pub struct Publisher {
    rt: tokio::runtime::Runtime,
    js: async_nats::jetstream::Context,
}

impl Publisher {
    /// Connects (waits at most 5 s).
    pub fn connect(cfg: &NatsConfig) -> Result<Publisher, NatsError> {
        cfg.check()?;
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .map_err(|e| NatsError::Setting(format!("starting the async runtime: {e}")))?;
        let js = rt.block_on(async {
            let client = cfg.connect("doorwatch-replay").await?;
            Ok::<_, NatsError>(async_nats::jetstream::new(client))
        })?;
        Ok(Publisher { rt, js })
    }

    /// Publishes `items` in order, each at its time, at most `window` awaiting their
    /// acknowledgement; `done(k, outcome)` for each (in order).
    pub fn publish(
        &self,
        items: &[Item],
        window: usize,
        timeout: Duration,
        done: &mut dyn FnMut(usize, Outcome),
    ) {
        self.rt.block_on(async {
            let mut pending = VecDeque::new();
            for (k, it) in items.iter().enumerate() {
                while pending.len() >= window.max(1) {
                    if let Some((j, fut, t)) = pending.pop_front() {
                        done(j, settle(fut, t, timeout).await);
                    }
                }
                if !is_subject_token(&it.door) {
                    done(
                        k,
                        Outcome::Refused(format!(
                            "door id `{}` cannot be a NATS subject token (no `.`, `*`, `>`)",
                            crate::logsafe::log_safe(&it.door)
                        )),
                    );
                    continue;
                }
                if let Some(wait) = it.at.and_then(|t| t.checked_duration_since(Instant::now())) {
                    tokio::time::sleep(wait).await;
                }
                let t = it.at.unwrap_or_else(Instant::now);
                let mut headers = async_nats::HeaderMap::new();
                headers.insert("Nats-Msg-Id", format!("{}/{}", it.door, it.id).as_str());
                headers.insert("Content-Type", it.content_type);
                let sent = self
                    .js
                    .send_publish(
                        format!("{SUBJECT_PREFIX}.{}", it.door),
                        async_nats::jetstream::message::PublishMessage::build()
                            .payload(it.body.clone().into())
                            .headers(headers),
                    )
                    .await;
                match sent {
                    Ok(fut) => pending.push_back((k, fut, t)),
                    Err(e) => done(k, Outcome::Failed(format!("publish: {e}"))),
                }
            }
            while let Some((j, fut, t)) = pending.pop_front() {
                done(j, settle(fut, t, timeout).await);
            }
        });
    }
}

async fn settle(
    fut: async_nats::jetstream::context::PublishAckFuture,
    t: Instant,
    timeout: Duration,
) -> Outcome {
    match tokio::time::timeout(timeout, fut).await {
        Ok(Ok(ack)) => Outcome::Stored {
            duplicate: ack.duplicate,
            latency_ms: t.elapsed().as_secs_f64() * 1e3,
        },
        Ok(Err(e)) => Outcome::Failed(format!(
            "not stored by a stream ({e}): is the server's subject mapping in place and the \
             stream created (`doorwatch serve --nats` creates it)?"
        )),
        Err(_) => Outcome::Failed(format!("no acknowledgement within {timeout:?}")),
    }
}
