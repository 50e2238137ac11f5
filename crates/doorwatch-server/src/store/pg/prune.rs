//! Retention in PostgreSQL: whole day partitions older than the cut are dropped
//! instead of deleting rows. Before a day of `operations` goes, the operations of alarms
//! that are not closed are moved out of it (the partition is detached first, so they
//! land in the DEFAULT partition), as SQLite keeps them (`super::super::prune`); their
//! keys stay, the others' keys go. Rows in the DEFAULT partition older than the cut
//! (kept operations whose alarm has closed since, rows of a day that had no partition)
//! are deleted row by row, at most `limit` a step. `ALTER TABLE … DETACH PARTITION`
//! locks `operations` for the rest of the transaction: writers of other instances wait
//! for that step (milliseconds for a day's rows; measured in docs/scaling.md).

use super::schema::{DAY_MS, day_of};
use super::tx::{PgTx, col};
use crate::store::error::BatchError;
use crate::store::prune::{Prune, Pruned};
use crate::store::writer::Reply;

const KEEP: &str = "o.alarm_id IS NOT NULL AND EXISTS (SELECT 1 FROM alarms a
    WHERE a.alarm_id = o.alarm_id AND a.state <> 'closed')";

/// The day partitions of `table` (`operations` or `samples`): `(name, day)`.
fn days(tx: &PgTx<'_, '_>, table: &str) -> Result<Vec<(String, i64)>, BatchError> {
    let rows = tx.query(
        "list partitions",
        "SELECT c.relname::text FROM pg_inherits i JOIN pg_class c ON c.oid = i.inhrelid
         WHERE i.inhparent = $1::text::regclass ORDER BY 1",
        &[&table],
    )?;
    let mut out = Vec::new();
    for r in rows {
        let name: String = col(tx.db, &r, 0)?;
        let day = name
            .strip_prefix(table)
            .and_then(|s| s.strip_prefix('_'))
            .and_then(day_of);
        if let Some(day) = day {
            out.push((name, day));
        }
    }
    Ok(out)
}

fn count(tx: &PgTx<'_, '_>, text: &str) -> Result<usize, BatchError> {
    let rows = tx.query_text("count", text, &[])?;
    let n: i64 = match rows.first() {
        Some(r) => col(tx.db, r, 0)?,
        None => 0,
    };
    Ok(usize::try_from(n).unwrap_or(0))
}

/// One retention step (within the batch's transaction).
pub(crate) fn prune(tx: &PgTx<'_, '_>, p: &Prune, _now: i64) -> Result<Reply, BatchError> {
    let limit = i64::try_from(p.limit).unwrap_or(i64::MAX);
    let mut out = Pruned::default();
    if let Some(before) = p.samples_before_ms {
        for (name, day) in days(tx, "samples")? {
            if (day + 1) * DAY_MS <= before {
                out.samples += count(tx, &format!("SELECT count(*) FROM {name}"))?;
                tx.batch("drop samples partition", &format!("DROP TABLE {name}"))?;
            }
        }
        out.samples += tx.execute(
            "prune samples",
            "DELETE FROM samples WHERE (seq, received_ms) IN (
                SELECT seq, received_ms FROM samples_default WHERE received_ms < $1 LIMIT $2)",
            &[&before, &limit],
        )? as usize;
    }
    if let Some(before) = p.operations_before_ms {
        let samples_days = days(tx, "samples")?;
        for (name, day) in days(tx, "operations")? {
            if (day + 1) * DAY_MS > before {
                continue;
            }
            let (lo, hi) = (day * DAY_MS, (day + 1) * DAY_MS);
            let samples = samples_days
                .iter()
                .find(|(_, d)| *d == day)
                .map(|(n, _)| n.clone());
            tx.batch(
                "detach partition",
                &format!("ALTER TABLE operations DETACH PARTITION {name}"),
            )?;
            if let Some(s) = &samples {
                tx.batch(
                    "detach partition",
                    &format!("ALTER TABLE samples DETACH PARTITION {s}"),
                )?;
            }
            let total = count(tx, &format!("SELECT count(*) FROM {name}"))?;
            let kept = tx.query_text(
                "keep operations of open alarms",
                &format!(
                    "WITH k AS (INSERT INTO operations SELECT o.* FROM {name} o WHERE {KEEP}
                     RETURNING 1) SELECT count(*) FROM k"
                ),
                &[],
            )?;
            let kept: i64 = match kept.first() {
                Some(r) => col(tx.db, r, 0)?,
                None => 0,
            };
            out.operations += total.saturating_sub(usize::try_from(kept).unwrap_or(0));
            if let Some(s) = &samples {
                let all = count(tx, &format!("SELECT count(*) FROM {s}"))?;
                let moved = tx.query_text(
                    "keep samples of open alarms",
                    &format!(
                        "WITH k AS (INSERT INTO samples SELECT s.* FROM {s} s
                         WHERE (s.seq, s.received_ms) IN (SELECT seq, received_ms FROM operations
                             WHERE received_ms >= {lo} AND received_ms < {hi})
                         RETURNING 1) SELECT count(*) FROM k"
                    ),
                    &[],
                )?;
                let moved: i64 = match moved.first() {
                    Some(r) => col(tx.db, r, 0)?,
                    None => 0,
                };
                out.samples += all.saturating_sub(usize::try_from(moved).unwrap_or(0));
                tx.batch("drop samples partition", &format!("DROP TABLE {s}"))?;
            }
            tx.execute(
                "drop operation keys",
                "DELETE FROM operation_keys k WHERE k.received_ms >= $1 AND k.received_ms < $2
                   AND NOT EXISTS (SELECT 1 FROM operations o
                                   WHERE o.seq = k.seq AND o.received_ms = k.received_ms)",
                &[&lo, &hi],
            )?;
            tx.batch("drop partition", &format!("DROP TABLE {name}"))?;
        }
        // Old rows outside the day partitions, row by row.
        let old = tx.query(
            "find old rows",
            "SELECT seq, received_ms FROM operations_default o
             WHERE o.received_ms < $1 AND NOT (o.alarm_id IS NOT NULL AND EXISTS (
                 SELECT 1 FROM alarms a WHERE a.alarm_id = o.alarm_id AND a.state <> 'closed'))
             LIMIT $2",
            &[&before, &limit],
        )?;
        let mut seqs = Vec::with_capacity(old.len());
        let mut times = Vec::with_capacity(old.len());
        for r in &old {
            seqs.push(col::<i64>(tx.db, r, 0)?);
            times.push(col::<i64>(tx.db, r, 1)?);
        }
        if !seqs.is_empty() {
            out.samples += tx.execute(
                "prune samples of operations",
                "DELETE FROM samples WHERE (seq, received_ms) IN
                    (SELECT * FROM unnest($1::bigint[], $2::bigint[]))",
                &[&seqs, &times],
            )? as usize;
            out.operations += tx.execute(
                "prune operations",
                "DELETE FROM operations WHERE (seq, received_ms) IN
                    (SELECT * FROM unnest($1::bigint[], $2::bigint[]))",
                &[&seqs, &times],
            )? as usize;
            tx.execute(
                "prune operation keys",
                "DELETE FROM operation_keys WHERE (seq, received_ms) IN
                    (SELECT * FROM unnest($1::bigint[], $2::bigint[]))",
                &[&seqs, &times],
            )?;
        }
    }
    Ok(Reply::Pruned(out))
}
