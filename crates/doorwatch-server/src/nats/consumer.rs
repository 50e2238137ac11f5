//! One partition's worker: its durable pull consumer (`max_ack_pending` 1: the server
//! hands out the partition's next message only after this one is acknowledged), each
//! message ingested, then acknowledged after the commit (see [`crate::nats`]).

use super::{ACK_WAIT, ORIGIN, PROBE_HEADER, PROGRESS_EVERY, SUBJECT_PREFIX};
use crate::Service;
use crate::logsafe::log_safe;
use async_nats::jetstream::consumer::{AckPolicy, DeliverPolicy, PullConsumer, pull};
use async_nats::jetstream::{AckKind, Message};
use futures_util::StreamExt;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;
use tokio::sync::watch;

/// How long a redelivery of a message the store could not take waits.
const RETRY_DELAY: Duration = Duration::from_secs(1);

/// The durable consumer of partition `p`.
pub fn consumer_config(p: u32) -> pull::Config {
    pull::Config {
        durable_name: Some(format!("doorwatch-p{p}")),
        description: Some(format!("doorwatch partition {p}")),
        filter_subject: format!("{SUBJECT_PREFIX}.{p}.*"),
        deliver_policy: DeliverPolicy::All,
        ack_policy: AckPolicy::Explicit,
        ack_wait: ACK_WAIT,
        max_ack_pending: 1,
        max_deliver: -1,
        ..Default::default()
    }
}

async fn sleep_or_stop(stop: &mut watch::Receiver<bool>, d: Duration) {
    tokio::select! {
        _ = stop.wait_for(|s| *s) => {}
        _ = tokio::time::sleep(d) => {}
    }
}

/// Consumes partition `p` until `stop` turns true (finishing the current message).
pub async fn work(
    service: Arc<Service>,
    stream: async_nats::jetstream::stream::Stream,
    p: u32,
    mut stop: watch::Receiver<bool>,
) {
    let config = consumer_config(p);
    let name = config.durable_name.clone().unwrap_or_default();
    let consumer: PullConsumer = loop {
        if *stop.borrow() {
            return;
        }
        match stream.get_or_create_consumer(&name, config.clone()).await {
            Ok(c) => break c,
            Err(e) => {
                tracing::warn!(partition = p, error = %e, "NATS: cannot open the partition's consumer; retrying");
                sleep_or_stop(&mut stop, Duration::from_secs(1)).await;
            }
        }
    };
    while !*stop.borrow() {
        let batch = consumer
            .fetch()
            .max_messages(1)
            .expires(Duration::from_secs(1))
            .messages()
            .await;
        let mut batch = match batch {
            Ok(b) => b,
            Err(e) => {
                tracing::warn!(partition = p, error = %e, "NATS: fetch failed; retrying");
                sleep_or_stop(&mut stop, Duration::from_secs(1)).await;
                continue;
            }
        };
        // The fetch expires after 1 s; a lost connection must not hold the worker.
        while let Ok(Some(m)) = tokio::time::timeout(Duration::from_secs(3), batch.next()).await {
            match m {
                Ok(m) => handle(&service, m).await,
                Err(e) => {
                    tracing::debug!(partition = p, error = %e, "NATS: fetch ended");
                    break;
                }
            }
        }
    }
}

/// `work` while telling the server every [`PROGRESS_EVERY`] that `m` is in progress.
async fn with_progress<F: std::future::Future>(m: &Message, work: F) -> F::Output {
    tokio::pin!(work);
    let start = tokio::time::Instant::now() + PROGRESS_EVERY;
    let mut every = tokio::time::interval_at(start, PROGRESS_EVERY);
    loop {
        tokio::select! {
            out = &mut work => return out,
            _ = every.tick() => {
                let _ = m.ack_with(AckKind::Progress).await;
            }
        }
    }
}

/// Ingests one message and acknowledges it after its commit (or its dead letter's);
/// a store failure is negatively acknowledged (redelivered after [`RETRY_DELAY`]).
async fn handle(service: &Arc<Service>, m: Message) {
    let raw_subject = m.subject.as_str().to_string();
    let subject = log_safe(&raw_subject).into_owned();
    // `doorwatch.ops.{partition}.{door}`: the consumer's filter matched it.
    let door = raw_subject
        .strip_prefix(SUBJECT_PREFIX)
        .and_then(|r| r.strip_prefix('.'))
        .and_then(|r| r.split_once('.'))
        .map_or("", |(_, d)| d)
        .to_string();
    let header = |name: &str| {
        m.headers
            .as_ref()
            .and_then(|h| h.get(name))
            .map(|v| v.as_str().to_string())
    };
    if header(PROBE_HEADER).is_some() {
        let _ = m.ack().await;
        return;
    }
    let content_type = header("Content-Type");
    let encoding = crate::payload::Encoding::of_message(content_type.as_deref(), &m.payload);
    let ingest = service.ingest_encoded(
        m.payload.clone(),
        encoding,
        ORIGIN,
        None,
        Some(door.clone()),
    );
    let answer = with_progress(&m, ingest).await;
    let settle = match answer {
        Ok(ing) => {
            tracing::debug!(
                subject,
                door = ing.diagnosis.door_id,
                op = ing.diagnosis.operation_id,
                duplicate = ing.duplicate,
                "NATS operation stored"
            );
            Some(AckKind::Ack)
        }
        Err(e) if crate::dead_letter::is_dead_letter(&e) => {
            service
                .counters
                .rejected_nats
                .fetch_add(1, Ordering::Relaxed);
            let at = crate::dead_letter::Arrival {
                broker: "NATS",
                origin: ORIGIN,
                topic: &raw_subject,
                topic_door: &door,
            };
            if crate::dead_letter::store(service, &at, &e, &m.payload, encoding).await {
                Some(AckKind::Term)
            } else {
                None
            }
        }
        Err(e) => {
            tracing::error!(subject, error = %log_safe(&e.to_string()), "NATS operation not stored; not acknowledged (redelivered)");
            None
        }
    };
    if service.nats_status.abandon.load(Ordering::Relaxed) {
        return;
    }
    let kind = settle.unwrap_or(AckKind::Nak(Some(RETRY_DELAY)));
    let acked = matches!(kind, AckKind::Ack | AckKind::Term);
    match m.ack_with(kind).await {
        Ok(()) if acked => {
            service.counters.nats_acked.fetch_add(1, Ordering::Relaxed);
        }
        Ok(()) => {}
        Err(e) => tracing::warn!(subject, error = %e, "NATS acknowledgement not sent"),
    }
}
