//! Partition ownership by leases in the JetStream KV bucket [`OWNERS_BUCKET`] (see the
//! module doc of [`crate::nats`]): keys `p-{N}` (a partition, value the owner's id) and
//! `i-{ID}` (a live instance), all expiring [`LEASE_TTL`] after their last write.

use super::{LEASE_TTL, OWNERS_BUCKET, TICK};
use crate::Service;
use async_nats::jetstream::kv;
use futures_util::StreamExt;
use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;

/// The lease bucket, created if missing: a KV bucket with history 1 and `max_age` =
/// [`LEASE_TTL`]. Its stream is made here with the KV conventions (async-nats 0.53's
/// `create_key_value` cannot read nats-server 2.9's answer).
pub async fn bucket(js: &async_nats::jetstream::Context) -> Result<kv::Store, String> {
    use async_nats::jetstream::stream;
    let made = js
        .get_or_create_stream(stream::Config {
            name: format!("KV_{OWNERS_BUCKET}"),
            description: Some("doorwatch partition leases".into()),
            subjects: vec![format!("$KV.{OWNERS_BUCKET}.>")],
            max_messages_per_subject: 1,
            max_age: LEASE_TTL,
            duplicate_window: LEASE_TTL,
            storage: stream::StorageType::File,
            allow_rollup: true,
            deny_delete: true,
            allow_direct: true,
            discard: stream::DiscardPolicy::New,
            ..Default::default()
        })
        .await;
    match js.get_key_value(OWNERS_BUCKET).await {
        Ok(s) => Ok(s),
        Err(e) => Err(match made {
            Err(m) => format!("{m}; {e}"),
            Ok(_) => e.to_string(),
        }),
    }
}

fn key(p: u32) -> String {
    format!("p-{p}")
}

/// One partition this instance holds: the revision of its lease and its worker.
struct Held {
    rev: u64,
    stop: watch::Sender<bool>,
    task: tokio::task::JoinHandle<()>,
}

/// The leases of one instance.
pub struct Leases {
    kv: kv::Store,
    instance: String,
    partitions: u32,
    held: BTreeMap<u32, Held>,
}

impl Leases {
    /// Leases of `instance` over `partitions` partitions, none held yet.
    pub fn new(kv: kv::Store, instance: String, partitions: u32) -> Leases {
        Leases {
            kv,
            instance,
            partitions,
            held: BTreeMap::new(),
        }
    }

    /// Every [`TICK`]: renew, rebalance, take free partitions; until `stop`, then give
    /// everything back (each worker finishes its current message first).
    pub async fn run(
        mut self,
        service: Arc<Service>,
        stream: async_nats::jetstream::stream::Stream,
        mut stop: watch::Receiver<bool>,
    ) {
        let mut tick = tokio::time::interval(TICK);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = stop.wait_for(|s| *s) => break,
                _ = tick.tick() => {}
            }
            // Bounded: a request to an unreachable server must not hold the loop.
            tokio::select! {
                _ = stop.wait_for(|s| *s) => break,
                _ = tokio::time::timeout(LEASE_TTL, self.tick(&service, &stream)) => {}
            }
        }
        if service
            .nats_status
            .abandon
            .load(std::sync::atomic::Ordering::Relaxed)
        {
            for h in self.held.values() {
                let _ = h.stop.send(true);
            }
            return;
        }
        // Every worker told first, so they finish their current fetch side by side
        // (one fetch, ≤ 1 s, not one per partition), then each lease given back.
        for h in self.held.values() {
            let _ = h.stop.send(true);
        }
        let all: Vec<u32> = self.held.keys().copied().collect();
        for p in all {
            self.release(p).await;
        }
        self.publish(&service);
        let me = self.kv.delete(format!("i-{}", self.instance));
        let _ = tokio::time::timeout(Duration::from_secs(2), me).await;
    }

    fn publish(&self, service: &Service) {
        *service
            .nats_status
            .owned
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = self.held.keys().copied().collect();
    }

    async fn tick(
        &mut self,
        service: &Arc<Service>,
        stream: &async_nats::jetstream::stream::Stream,
    ) {
        let me = axum::body::Bytes::from(self.instance.clone());
        if let Err(e) = self
            .kv
            .put(format!("i-{}", self.instance), me.clone())
            .await
        {
            tracing::warn!(error = %e, "NATS: cannot renew this instance's presence");
        }
        // Renew; a failed renewal (expired, taken, or no connection) loses the partition.
        let mut lost = Vec::new();
        for (p, h) in self.held.iter_mut() {
            if h.task.is_finished() {
                lost.push(*p);
                continue;
            }
            match self.kv.update(key(*p), me.clone(), h.rev).await {
                Ok(rev) => h.rev = rev,
                Err(e) => {
                    tracing::warn!(partition = p, error = %e, "NATS: lease lost; this instance stops consuming the partition");
                    lost.push(*p);
                }
            }
        }
        for p in lost {
            if let Some(h) = self.held.remove(&p) {
                let _ = h.stop.send(true);
            }
        }
        self.publish(service);
        let keys = match self.keys().await {
            Ok(k) => k,
            Err(e) => {
                tracing::warn!(error = %e, "NATS: cannot list the leases");
                return;
            }
        };
        let members = keys.iter().filter(|k| k.starts_with("i-")).count().max(1) as u32;
        let fair = self.partitions.div_ceil(members) as usize;
        // Give back what is beyond the fair share, the highest partitions first.
        while self.held.len() > fair {
            let Some(&p) = self.held.keys().next_back() else {
                break;
            };
            tracing::info!(
                partition = p,
                fair,
                members,
                "NATS: handing a partition over"
            );
            self.release(p).await;
        }
        for p in 0..self.partitions {
            if self.held.len() >= fair {
                break;
            }
            if self.held.contains_key(&p) || keys.contains(&key(p)) {
                continue;
            }
            if let Ok(rev) = self.kv.create(key(p), me.clone()).await {
                let (tx, rx) = watch::channel(false);
                let task = tokio::spawn(super::consumer::work(
                    service.clone(),
                    stream.clone(),
                    p,
                    rx,
                ));
                tracing::info!(partition = p, "NATS: partition taken");
                self.held.insert(
                    p,
                    Held {
                        rev,
                        stop: tx,
                        task,
                    },
                );
            }
        }
        self.publish(service);
    }

    /// The live keys of the bucket.
    async fn keys(&self) -> Result<HashSet<String>, String> {
        let list = async {
            let mut keys = self.kv.keys().await.map_err(|e| e.to_string())?;
            let mut out = HashSet::new();
            while let Some(k) = keys.next().await {
                out.insert(k.map_err(|e| e.to_string())?);
            }
            Ok(out)
        };
        tokio::time::timeout(Duration::from_secs(2), list)
            .await
            .map_err(|_| "no answer within 2 s".to_string())?
    }

    /// Stops `p`'s worker after its current message, then deletes the lease (if still
    /// ours) so that another instance takes it at once.
    async fn release(&mut self, p: u32) {
        let Some(h) = self.held.remove(&p) else {
            return;
        };
        let _ = h.stop.send(true);
        let _ = tokio::time::timeout(Duration::from_secs(10), h.task).await;
        let gone = self.kv.delete_expect_revision(key(p), Some(h.rev));
        match tokio::time::timeout(Duration::from_secs(2), gone).await {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                tracing::debug!(partition = p, error = %e, "NATS: lease not deleted (it expires)")
            }
            Err(_) => tracing::debug!(partition = p, "NATS: lease not deleted in 2 s (it expires)"),
        }
    }
}
