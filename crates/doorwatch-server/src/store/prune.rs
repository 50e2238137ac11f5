//! Retention: deleting what is older than the service keeps (`serve --retain DAYS`,
//! `--retain-samples DAYS`), a bounded number of rows per writer job so that a large
//! backlog never holds the write lock long. Operations of alarms that are not closed
//! are kept whatever their age (the evidence a maintainer has still to look at); the
//! doors' counts, states, events and alarm records stay.

use super::error::BatchError;
use super::write::step_err;
use super::writer::Reply;
use rusqlite::{Transaction, params};
use std::path::Path;

/// One pruning step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Prune {
    /// Delete operations (and their samples) received before this time, ms.
    pub operations_before_ms: Option<i64>,
    /// Delete raw samples of operations received before this time, ms.
    pub samples_before_ms: Option<i64>,
    /// The most rows of each kind this step deletes.
    pub limit: usize,
}

/// What a pruning step deleted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Pruned {
    /// Operations deleted (with their samples).
    pub operations: usize,
    /// Samples deleted (of operations kept).
    pub samples: usize,
}

/// Deletes, within the batch's transaction.
pub(crate) fn prune(tx: &Transaction<'_>, path: &Path, p: &Prune) -> Result<Reply, BatchError> {
    let e = |step: &'static str| step_err(path, step);
    let limit = i64::try_from(p.limit).unwrap_or(i64::MAX);
    let mut out = Pruned::default();
    if let Some(before) = p.samples_before_ms {
        out.samples = tx
            .execute(
                "DELETE FROM samples WHERE seq IN (
                     SELECT s.seq FROM samples s JOIN operations o ON o.seq = s.seq
                     WHERE o.received_ms < ?1 LIMIT ?2)",
                params![before, limit],
            )
            .map_err(e("prune samples"))?;
    }
    if let Some(before) = p.operations_before_ms {
        let keep = "o.alarm_id IS NOT NULL AND EXISTS (SELECT 1 FROM alarms a
                    WHERE a.alarm_id = o.alarm_id AND a.state != 'closed')";
        let seqs = format!(
            "SELECT o.seq FROM operations o WHERE o.received_ms < ?1 AND NOT ({keep}) LIMIT ?2"
        );
        out.samples += tx
            .execute(
                &format!("DELETE FROM samples WHERE seq IN ({seqs})"),
                params![before, limit],
            )
            .map_err(e("prune samples of operations"))?;
        out.operations = tx
            .execute(
                &format!("DELETE FROM operations WHERE seq IN ({seqs})"),
                params![before, limit],
            )
            .map_err(e("prune operations"))?;
    }
    Ok(Reply::Pruned(out))
}

#[cfg(test)]
mod tests {
    use crate::fake::FakeDiagnoser;
    use crate::store::testutil::{op, temp};
    use crate::store::{Judgement, Origin, Reply, Store};
    use doorwatch::diagnose::Diagnoser;
    use std::sync::Arc;

    use super::*;

    fn count(path: &Path, sql: &str) -> i64 {
        rusqlite::Connection::open(path)
            .expect("open")
            .query_row(sql, [], |r| r.get(0))
            .expect("count")
    }

    #[test]
    fn old_rows_go_in_bounded_steps_and_open_alarms_keep_theirs() {
        let path = temp("prune");
        let store = Store::open(&path, true, 16, None).expect("open");
        let f = FakeDiagnoser::default();
        for k in 0..10 {
            let o = op(&k.to_string());
            let d = f.diagnose(&o);
            store
                .submit(Arc::new(o), Judgement::Done(d), Origin::Http)
                .blocking_recv()
                .expect("answer")
                .expect("stored");
        }
        // Make 0..6 old, close the alarm the fake's faults opened, and put 0 in an
        // open alarm.
        let c = rusqlite::Connection::open(&path).expect("conn");
        c.execute_batch(
            "UPDATE operations SET received_ms = 1000 WHERE CAST(operation_id AS INTEGER) < 6;
             UPDATE alarms SET state = 'closed';
             INSERT INTO alarms (door_id, opened_seq, opened_ms, class, trend_alarm, state,
                                 faults, last_seq, last_ms)
             VALUES ('T01-D1', 1, 1000, 'roller', 0, 'open', 1, 1, 1000);
             UPDATE operations SET alarm_id = last_insert_rowid() WHERE operation_id = '0';",
        )
        .expect("age");
        let step = |p: Prune| match store.submit_prune(p).blocking_recv().expect("answer") {
            Ok(Reply::Pruned(n)) => n,
            other => panic!("{other:?}"),
        };
        // Samples only, older than 2000 ms: six, two per step.
        let samples = Prune {
            operations_before_ms: None,
            samples_before_ms: Some(2000),
            limit: 2,
        };
        assert_eq!(step(samples).samples, 2);
        assert_eq!(count(&path, "SELECT count(*) FROM samples"), 8);
        assert_eq!(count(&path, "SELECT count(*) FROM operations"), 10);
        let ops = Prune {
            operations_before_ms: Some(2000),
            samples_before_ms: None,
            limit: 3,
        };
        assert_eq!(step(ops).operations, 3);
        assert_eq!(step(ops).operations, 2, "the open alarm's operation stays");
        assert_eq!(step(ops).operations, 0);
        assert_eq!(count(&path, "SELECT count(*) FROM operations"), 5);
        assert_eq!(
            count(
                &path,
                "SELECT count(*) FROM operations WHERE operation_id = '0'"
            ),
            1
        );
        assert_eq!(
            count(
                &path,
                "SELECT count(*) FROM samples s LEFT JOIN operations o USING (seq) WHERE o.seq IS NULL"
            ),
            0,
            "no orphan samples"
        );
        assert_eq!(
            count(&path, "SELECT sum(operations) FROM doors"),
            10,
            "counts stay"
        );
    }
}
