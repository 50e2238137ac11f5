//! The broker ingestions' (MQTT, NATS) handling of a refused message: which refusals are
//! dead letters (the message would fail again: store it in `rejected`, then acknowledge
//! it so that the broker does not redeliver it forever), and storing the letter.

use crate::logsafe::log_safe;
use crate::payload::Encoding;
use crate::service::{IngestError, Service};
use crate::store::{NewRejected, Origin, Reply, StoreError};
use std::sync::atomic::Ordering;

/// Whether `e` is not the store's fault (malformed payload, invalid content, a door
/// mismatch, an id reused with different content, a diagnosis failure): the message
/// would fail again, so it becomes a dead letter and is acknowledged.
pub fn is_dead_letter(e: &IngestError) -> bool {
    matches!(
        e,
        IngestError::Payload(_)
            | IngestError::Internal(_)
            | IngestError::DoorMismatch { .. }
            | IngestError::Store(StoreError::Conflict { .. })
    )
}

/// Where a refused message arrived: `broker` names it in the logs (`MQTT`, `NATS`),
/// `topic` is its topic or subject, `topic_door` the door that names.
pub struct Arrival<'a> {
    /// `MQTT` or `NATS`, for the logs.
    pub broker: &'static str,
    /// The origin recorded.
    pub origin: Origin,
    /// The topic or subject (raw).
    pub topic: &'a str,
    /// The door the topic names.
    pub topic_door: &'a str,
}

/// Logs the refusal `e` (a dead letter, [`is_dead_letter`]) and stores the letter;
/// true once it is committed (then acknowledge the message), false if the store failed
/// (do not acknowledge: the broker redelivers it).
pub async fn store(
    service: &Service,
    at: &Arrival<'_>,
    e: &IngestError,
    payload: &axum::body::Bytes,
    encoding: Encoding,
) -> bool {
    let topic = log_safe(at.topic).into_owned();
    let broker = at.broker;
    let message = e.to_string();
    if matches!(e, IngestError::Internal(_)) {
        tracing::error!(topic, code = e.code(), error = %log_safe(&message), "{broker} operation failed diagnosis (dead letter)");
    } else {
        tracing::warn!(topic, code = e.code(), error = %log_safe(&message), "{broker} message refused (dead letter)");
    }
    let door_id = match e {
        IngestError::DoorMismatch { door_id, .. } => Some(door_id.clone()),
        _ => payload_door(payload, encoding).await,
    };
    let letter = NewRejected::new(
        at.origin,
        Some(at.topic),
        Some(at.topic_door),
        door_id.as_deref(),
        e.code(),
        &message,
        payload,
    );
    match service.store.submit_rejected(letter).await {
        Ok(Ok(Reply::Rejected(id))) => {
            tracing::debug!(topic, rejected_id = id, "dead letter stored");
            true
        }
        Ok(Ok(other)) => {
            tracing::error!(
                topic,
                "the writer answered a dead letter with {other:?}; not acknowledged"
            );
            false
        }
        Ok(Err(se)) => {
            service
                .counters
                .store_errors
                .fetch_add(1, Ordering::Relaxed);
            tracing::error!(topic, error = %log_safe(&se.to_string()), "dead letter not stored; not acknowledged (the broker will redeliver it)");
            false
        }
        Err(_) => {
            tracing::error!(
                topic,
                "the database writer has stopped; dead letter not stored, not acknowledged"
            );
            false
        }
    }
}

/// The payload's `door_id` if it is JSON with a string `door_id` (for the dead letter;
/// none for a refused CBOR payload).
async fn payload_door(payload: &axum::body::Bytes, encoding: Encoding) -> Option<String> {
    #[derive(serde::Deserialize)]
    struct Head {
        door_id: Option<String>,
    }
    if encoding == Encoding::Cbor {
        return None;
    }
    let bytes = payload.clone();
    tokio::task::spawn_blocking(move || {
        serde_json::from_slice::<Head>(&bytes)
            .ok()
            .and_then(|h| h.door_id)
    })
    .await
    .ok()
    .flatten()
}
