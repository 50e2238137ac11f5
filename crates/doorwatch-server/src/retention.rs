//! Retention: with `serve --retain DAYS` / `--retain-samples DAYS`, a task deletes
//! operations and raw samples older than that, at start and every
//! [`RETENTION_EVERY`], in writer steps of at most [`PRUNE_STEP`] rows (ordered with the
//! writes; see [`crate::store::prune`] for what is kept).

use crate::service::Service;
use crate::store::Reply;
use crate::store::prune::{Prune, Pruned};
use crate::time::now_ms;
use std::sync::Arc;
use std::time::Duration;

/// How often the task looks for old rows.
pub const RETENTION_EVERY: Duration = Duration::from_secs(600);
/// The most rows of each kind one writer step deletes.
pub const PRUNE_STEP: usize = 5000;

const DAY_MS: f64 = 86_400_000.0;

/// The cutoffs for `now_ms`: `(operations, samples)` before these times go.
pub fn cutoffs(
    retain_days: Option<f64>,
    retain_samples_days: Option<f64>,
    now_ms: i64,
) -> (Option<i64>, Option<i64>) {
    let at = |d: f64| now_ms.saturating_sub((d * DAY_MS) as i64);
    (retain_days.map(at), retain_samples_days.map(at))
}

/// Deletes everything older than the settings say; returns what went.
pub async fn prune_now(service: &Service) -> Pruned {
    let (ops, samples) = cutoffs(
        service.config.retain_days,
        service.config.retain_samples_days,
        now_ms(),
    );
    let mut total = Pruned::default();
    if ops.is_none() && samples.is_none() {
        return total;
    }
    let step = Prune {
        operations_before_ms: ops,
        samples_before_ms: samples,
        limit: PRUNE_STEP,
    };
    loop {
        match service.store.submit_prune(step).await {
            Ok(Ok(Reply::Pruned(n))) => {
                total.operations += n.operations;
                total.samples += n.samples;
                if n.operations < PRUNE_STEP && n.samples < PRUNE_STEP {
                    break;
                }
            }
            Ok(Ok(other)) => {
                tracing::error!("retention: the writer answered {other:?}");
                break;
            }
            Ok(Err(e)) => {
                tracing::error!(error = %e, "retention step failed; retried later");
                break;
            }
            Err(_) => break,
        }
    }
    if total.operations + total.samples > 0 {
        tracing::info!(
            operations = total.operations,
            samples = total.samples,
            "retention: deleted old rows"
        );
    }
    total
}

/// Runs until `stop` turns true.
pub async fn run(service: Arc<Service>, mut stop: tokio::sync::watch::Receiver<bool>) {
    if service.config.retain_days.is_none() && service.config.retain_samples_days.is_none() {
        return;
    }
    loop {
        prune_now(&service).await;
        tokio::select! {
            _ = stop.wait_for(|s| *s) => break,
            _ = tokio::time::sleep(RETENTION_EVERY) => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cutoffs_are_days_before_now() {
        let now = 10 * 86_400_000;
        assert_eq!(cutoffs(None, None, now), (None, None));
        assert_eq!(
            cutoffs(Some(7.0), Some(0.5), now),
            (Some(3 * 86_400_000), Some(now - 43_200_000))
        );
    }
}
