//! MQTT ingestion: subscribe (QoS 1) to `doorwatch/+/operations` — or
//! `$share/GROUP/doorwatch/+/operations`, an MQTT v5 shared subscription through which
//! the broker splits the stream between several instances — and acknowledge each
//! message only after its operation (or its dead letter) is committed.
//!
//! - The payload is CBOR when the MQTT v5 content-type property says
//!   `application/cbor` (JSON when it says `application/json`); without the property,
//!   CBOR when its first byte is a CBOR map head (0xa0–0xbb, 0xbf) or the self-described
//!   CBOR tag, else JSON (which starts with `{` or whitespace).
//! - The door id is the topic level the filter's `+` matches: a payload whose `door_id`
//!   differs is refused (`door_mismatch`).
//! - Accepted (stored, or an idempotent duplicate): PUBACK after the commit.
//! - Refused for a reason other than the store (malformed payload, invalid content, a
//!   door mismatch, an id reused with different content, a diagnosis failure): logged
//!   (warn, escaped), counted (`rejected_mqtt` in `/health`), stored as a dead letter
//!   (`GET /api/v1/rejected`), and acknowledged after that commit, so that the broker
//!   does not redeliver it forever.
//! - Store failure (disk full, I/O error), also of the dead letter: not acknowledged;
//!   the broker redelivers it after the next reconnection.
//! - In flight: at most `max_inflight` messages (default 16) — the MQTT v5
//!   receive-maximum asked of the broker, and a semaphore on the handling tasks: when
//!   it is full the client stops reading from the broker until a task finishes.

use crate::logsafe::log_safe;
use crate::service::{MqttConfig, ServerError, Service};
use crate::store::Origin;
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::{Packet, Publish, SubscribeReasonCode};
use rumqttc::v5::{AsyncClient, Event};
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// Runs the MQTT client until `stop` turns true. Reports on `ready` once subscribed (or
/// the first connection error).
pub async fn run(
    service: Arc<Service>,
    cfg: MqttConfig,
    mut stop: tokio::sync::watch::Receiver<bool>,
    ready: std::sync::mpsc::Sender<Result<(), ServerError>>,
) {
    let url = cfg.url.clone();
    let fail = |message: String| ServerError::Mqtt {
        url: url.clone(),
        message,
    };
    let persistent = cfg.client_id.is_some();
    let client_id = cfg.client_id.clone().unwrap_or_else(|| {
        format!(
            "doorwatch-serve-{}-{}",
            std::process::id(),
            crate::time::now_ms() % 1_000_000_000
        )
    });
    let mut opts = match cfg.auth.options(&cfg.url, client_id.clone()) {
        Ok(o) => o,
        Err(e) => {
            let _ = ready.send(Err(fail(e.to_string())));
            return;
        }
    };
    let inflight = usize::from(cfg.max_inflight.max(1));
    opts.set_manual_acks(true)
        .set_receive_maximum(Some(cfg.max_inflight.max(1)))
        .set_keep_alive(Duration::from_secs(30))
        .set_max_packet_size(Some((service.config.max_body_bytes + (64 << 10)) as u32));
    if persistent {
        opts.set_clean_start(false)
            .set_session_expiry_interval(Some(86_400));
    }
    // Room for every in-flight task's acknowledgement while the loop waits for a permit.
    let (client, mut events) = AsyncClient::new(opts, inflight + 256);
    let subscription = cfg.subscription();
    let mut ready = Some(ready);
    let permits = Arc::new(tokio::sync::Semaphore::new(inflight));
    // At most `inflight` tasks: each holds a permit.
    let mut tasks = tokio::task::JoinSet::new();
    let cfg = Arc::new(cfg);
    loop {
        let ev = tokio::select! {
            _ = stop.wait_for(|s| *s) => break,
            ev = events.poll() => ev,
        };
        while tasks.try_join_next().is_some() {}
        match ev {
            Ok(Event::Incoming(Packet::ConnAck(_))) => {
                tracing::info!(client_id, "MQTT connected; subscribing to {subscription}");
                if let Err(e) = client
                    .subscribe(subscription.clone(), QoS::AtLeastOnce)
                    .await
                {
                    tracing::error!(error = %e, "MQTT subscribe request failed");
                }
            }
            Ok(Event::Incoming(Packet::SubAck(ack))) => {
                let ok = ack
                    .return_codes
                    .iter()
                    .all(|c| matches!(c, SubscribeReasonCode::Success(_)));
                if ok {
                    service.mqtt_connected.store(true, Ordering::Relaxed);
                    tracing::info!("MQTT subscribed to {subscription}");
                    if let Some(r) = ready.take() {
                        let _ = r.send(Ok(()));
                    }
                } else {
                    let msg = format!(
                        "the broker refused the subscription to `{subscription}`: {:?}",
                        ack.return_codes
                    );
                    tracing::error!("{msg}");
                    if let Some(r) = ready.take() {
                        let _ = r.send(Err(fail(msg)));
                        return;
                    }
                }
            }
            Ok(Event::Incoming(Packet::Publish(p))) => {
                // Full: stop reading from the broker until a task finishes.
                let permit = tokio::select! {
                    _ = stop.wait_for(|s| *s) => break,
                    p = permits.clone().acquire_owned() => p,
                };
                let Ok(permit) = permit else { break };
                let (svc, c, conf) = (service.clone(), client.clone(), cfg.clone());
                tasks.spawn(async move {
                    handle(svc, c, &conf, p).await;
                    drop(permit);
                });
            }
            Ok(Event::Incoming(Packet::Disconnect(d))) => {
                service.mqtt_connected.store(false, Ordering::Relaxed);
                tracing::warn!(reason = ?d.reason_code, "the MQTT broker disconnected us");
            }
            Ok(_) => {}
            Err(e) => {
                service.mqtt_connected.store(false, Ordering::Relaxed);
                if let Some(r) = ready.take() {
                    let _ = r.send(Err(fail(crate::mqtt_connect::describe(&e))));
                    return;
                }
                tracing::warn!(error = %e, "MQTT connection lost; reconnecting in 1 s");
                tokio::select! {
                    _ = stop.wait_for(|s| *s) => break,
                    _ = tokio::time::sleep(Duration::from_secs(1)) => {}
                }
            }
        }
    }
    // Stopping: finish (commit and acknowledge) what is in flight, then disconnect.
    let drain = async {
        loop {
            tokio::select! {
                done = tasks.join_next() => if done.is_none() { break },
                _ = events.poll() => {}
            }
        }
    };
    let _ = tokio::time::timeout(Duration::from_secs(10), drain).await;
    let _ = client.disconnect().await;
    let _ = tokio::time::timeout(Duration::from_secs(2), async {
        while events.poll().await.is_ok() {}
    })
    .await;
    service.mqtt_connected.store(false, Ordering::Relaxed);
}

async fn handle(service: Arc<Service>, client: AsyncClient, cfg: &MqttConfig, p: Publish) {
    let raw_topic = String::from_utf8_lossy(&p.topic).into_owned();
    let topic = log_safe(&raw_topic).into_owned();
    // The broker matched the filter, so the `+` level exists; an empty door (never a
    // valid id) refuses the message otherwise.
    let topic_door = cfg.door_of(&raw_topic).unwrap_or("").to_string();
    let content_type = p
        .properties
        .as_ref()
        .and_then(|pr| pr.content_type.as_deref());
    let encoding = crate::payload::Encoding::of_message(content_type, &p.payload);
    match service
        .ingest_encoded(
            p.payload.clone(),
            encoding,
            Origin::Mqtt,
            None,
            Some(topic_door.clone()),
        )
        .await
    {
        Ok(ing) => {
            tracing::debug!(
                topic,
                door = ing.diagnosis.door_id,
                op = ing.diagnosis.operation_id,
                duplicate = ing.duplicate,
                "MQTT operation stored"
            );
            ack(&service, &client, &p).await;
        }
        // Not the store's fault: the message would fail again. A dead letter, then
        // acknowledged: never redelivered forever.
        Err(e) if crate::dead_letter::is_dead_letter(&e) => {
            service
                .counters
                .rejected_mqtt
                .fetch_add(1, Ordering::Relaxed);
            let at = crate::dead_letter::Arrival {
                broker: "MQTT",
                origin: Origin::Mqtt,
                topic: &raw_topic,
                topic_door: &topic_door,
            };
            if crate::dead_letter::store(&service, &at, &e, &p.payload, encoding).await {
                ack(&service, &client, &p).await;
            }
        }
        Err(e) => {
            tracing::error!(topic, error = %log_safe(&e.to_string()), "MQTT operation not stored; not acknowledged (the broker will redeliver it)");
        }
    }
}

async fn ack(service: &Service, client: &AsyncClient, p: &Publish) {
    match client.ack(p).await {
        Ok(()) => {
            service.counters.mqtt_acked.fetch_add(1, Ordering::Relaxed);
        }
        Err(e) => tracing::warn!(error = %e, "MQTT acknowledgement not sent"),
    }
}
