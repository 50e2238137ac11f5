//! MQTT ingestion: subscribe (QoS 1) to `doorwatch/+/operations` — or
//! `$share/GROUP/doorwatch/+/operations`, an MQTT v5 shared subscription through which
//! the broker splits the stream between several instances — and acknowledge each
//! message only after its operation is committed.
//!
//! - Accepted (stored, or an idempotent duplicate): PUBACK after the commit.
//! - Malformed payload, or an id reused with different content: logged (warn, with the
//!   topic and the message), counted (`rejected_mqtt` in `/health`), stored nowhere,
//!   and acknowledged so that the broker does not redeliver it forever.
//! - Store failure (disk full, I/O error): not acknowledged; the broker redelivers it
//!   after the next reconnection.

use crate::logsafe::log_safe;
use crate::service::{IngestError, MqttConfig, ServerError, Service};
use crate::store::{Origin, StoreError};
use rumqttc::v5::mqttbytes::QoS;
use rumqttc::v5::mqttbytes::v5::{Packet, Publish, SubscribeReasonCode};
use rumqttc::v5::{AsyncClient, Event, MqttOptions};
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
    let (host, port) = match cfg.host_port() {
        Ok(hp) => hp,
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    let persistent = cfg.client_id.is_some();
    let client_id = cfg.client_id.clone().unwrap_or_else(|| {
        format!(
            "doorwatch-serve-{}-{}",
            std::process::id(),
            crate::time::now_ms() % 1_000_000_000
        )
    });
    let mut opts = MqttOptions::new(client_id.clone(), host, port);
    opts.set_manual_acks(true)
        .set_keep_alive(Duration::from_secs(30))
        .set_max_packet_size(Some((service.config.max_body_bytes + (64 << 10)) as u32));
    if persistent {
        opts.set_clean_start(false)
            .set_session_expiry_interval(Some(86_400));
    }
    let (client, mut events) = AsyncClient::new(opts, 256);
    let subscription = cfg.subscription();
    let mut ready = Some(ready);
    let mut tasks = tokio::task::JoinSet::new();
    let fail = |message: String| ServerError::Mqtt {
        url: cfg.url.clone(),
        message,
    };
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
                let (svc, c) = (service.clone(), client.clone());
                tasks.spawn(handle(svc, c, p));
            }
            Ok(Event::Incoming(Packet::Disconnect(d))) => {
                service.mqtt_connected.store(false, Ordering::Relaxed);
                tracing::warn!(reason = ?d.reason_code, "the MQTT broker disconnected us");
            }
            Ok(_) => {}
            Err(e) => {
                service.mqtt_connected.store(false, Ordering::Relaxed);
                if let Some(r) = ready.take() {
                    let _ = r.send(Err(fail(format!("cannot connect: {e}"))));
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

async fn handle(service: Arc<Service>, client: AsyncClient, p: Publish) {
    let topic = log_safe(&String::from_utf8_lossy(&p.topic)).into_owned();
    match service.ingest(p.payload.clone(), Origin::Mqtt).await {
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
        Err(IngestError::Payload(e)) => {
            service
                .counters
                .rejected_mqtt
                .fetch_add(1, Ordering::Relaxed);
            tracing::warn!(topic, error = %log_safe(&e.to_string()), "MQTT payload refused (acknowledged, not stored)");
            ack(&service, &client, &p).await;
        }
        // A message the diagnoser fails on would fail again: never redelivered forever.
        Err(e @ IngestError::Internal(_)) => {
            service
                .counters
                .rejected_mqtt
                .fetch_add(1, Ordering::Relaxed);
            tracing::error!(topic, error = %log_safe(&e.to_string()), "MQTT operation failed diagnosis (acknowledged, not stored)");
            ack(&service, &client, &p).await;
        }
        Err(IngestError::Store(e @ StoreError::Conflict { .. })) => {
            service
                .counters
                .rejected_mqtt
                .fetch_add(1, Ordering::Relaxed);
            tracing::warn!(topic, error = %log_safe(&e.to_string()), "MQTT operation refused (acknowledged, not stored)");
            ack(&service, &client, &p).await;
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
