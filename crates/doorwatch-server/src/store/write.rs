//! One group commit in SQLite: every queued write of a batch in one `IMMEDIATE`
//! transaction — an operation's row, its samples (`--keep-samples`), its door's summary
//! row, its door's state ([`super::book`]) and alarm ([`super::alarms`]); a maintenance
//! event ([`super::events`]); an alarm's acknowledgement or closing — committed once. A retried operation (same ids, same fingerprint) is answered with
//! the stored copy; a different one under a stored id is a conflict. Any other failure
//! fails the whole batch: the transaction is dropped, so it is rolled back.

use super::alarms::count_fault;
use super::book::DoorBook;
use super::error::BatchError;
use super::fingerprint::fingerprint;
use super::operation_row::{OperationRow, fleet_of, stored_copy};
use super::views::train_of;
use super::writer::{BatchResult, JobResult, OperationWork, Work, WriteJob, write_jobs};
use doorwatch::diagnose::Verdict;
use doorwatch::door::Fleet;
use rusqlite::{Connection, OptionalExtension, Transaction, TransactionBehavior, params};
use std::path::Path;

/// Writes `batch` in one transaction and commits it. On failure nothing is written and
/// the book forgets what it had read or changed.
pub(crate) fn write_batch(
    conn: &mut Connection,
    path: &Path,
    batch: &mut [WriteJob],
    book: &mut DoorBook,
) -> Result<BatchResult, BatchError> {
    let r = write_all(conn, path, batch, book);
    if r.is_err() {
        book.forget();
    }
    r
}

/// The SQLite error of a step of a batch.
pub(crate) fn step_err(path: &Path, step: &'static str) -> impl Fn(rusqlite::Error) -> BatchError {
    let path = path.to_path_buf();
    move |source| BatchError::Sqlite {
        path: path.clone(),
        step,
        source,
    }
}

fn write_all(
    conn: &mut Connection,
    path: &Path,
    batch: &mut [WriteJob],
    book: &mut DoorBook,
) -> Result<BatchResult, BatchError> {
    let e = |step: &'static str| step_err(path, step);
    let tx = conn
        .transaction_with_behavior(TransactionBehavior::Immediate)
        .map_err(e("begin"))?;
    let now = crate::time::now_ms();
    let per_door = book.per_door().cloned();
    let fleet = fleet_of(path, per_door.as_ref())?;
    let op = Op {
        tx: &tx,
        path,
        now,
        fleet: fleet.as_ref(),
    };
    let (results, newest) = write_jobs(batch, |work| match work {
        Work::Operation(w) => op.write(w, book),
        Work::Event(ev) => super::events::write_event(&tx, path, ev, now, book),
        Work::Rejected(r) => super::rejected::write_rejected(&tx, path, r, now),
        Work::Alarm(a) => super::alarms::act(&tx, path, a, now, book),
        Work::Prune(p) => super::prune::prune(&tx, path, p).map(Ok),
    })?;
    book.flush(&tx, newest.unwrap_or(0))?;
    tx.commit().map_err(e("commit"))?;
    Ok((results, newest))
}

/// One operation's write within a batch.
struct Op<'a, 'c> {
    tx: &'a Transaction<'c>,
    path: &'a Path,
    now: i64,
    fleet: Option<&'a Fleet<'a>>,
}

impl Op<'_, '_> {
    fn write(&self, w: &OperationWork, book: &mut DoorBook) -> JobResult {
        let (tx, path, now) = (self.tx, self.path, self.now);
        let e = |step: &'static str| step_err(path, step);
        let op = &*w.op;
        let fp = fingerprint(op) as i64;
        let existing = tx
            .prepare_cached(
                "SELECT seq, received_ms, fingerprint, diagnosis, door_report, alarm_id, late
                 FROM operations WHERE door_id = ?1 AND operation_id = ?2",
            )
            .map_err(e("prepare"))?
            .query_row(params![op.door_id, op.operation_id], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, i64>(1)?,
                    r.get::<_, i64>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, Option<String>>(4)?,
                    r.get::<_, Option<i64>>(5)?,
                    r.get::<_, bool>(6)?,
                ))
            })
            .optional()
            .map_err(e("find operation"))?;
        if let Some(found) = existing {
            return stored_copy(path, op, fp, found);
        }
        let row = OperationRow::judge(path, w, self.fleet, now, tx, book)?;
        let (d, p) = (&row.diagnosis, &row.params);
        tx.prepare_cached(
            "INSERT INTO operations (door_id, operation_id, received_ms, source, profile_s,
                label, verdict, class, reason, spe, t2, phi, spe_limit, t2_limit, phi_limit,
                j_c, alpha_c, beta_c, j_o, alpha_o, beta_o, top_contributor, fingerprint,
                diagnosis, started_ms, ambient_c, door_report, late)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15,
                ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24, ?25, ?26, ?27, ?28)",
        )
        .map_err(e("prepare"))?
        .execute(params![
            op.door_id,
            op.operation_id,
            now,
            w.origin.as_str(),
            op.profile_s,
            op.label,
            d.verdict.as_str(),
            d.class,
            d.reason,
            row.spe,
            row.t2,
            row.phi,
            row.limits[0],
            row.limits[1],
            row.limits[2],
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            d.top_contributor,
            fp,
            row.diagnosis_json,
            row.started_ms,
            row.ambient_c,
            row.report_json,
            row.late,
        ])
        .map_err(e("insert operation"))?;
        let seq = tx.last_insert_rowid();
        if let Some(s) = &w.samples {
            tx.prepare_cached(
                "INSERT INTO samples (seq, open_n, close_n, data, codec)
                 VALUES (?1, ?2, ?3, ?4, ?5)",
            )
            .map_err(e("prepare"))?
            .execute(params![seq, s.open_n, s.close_n, s.data, s.codec])
            .map_err(e("insert samples"))?;
        }
        let alarm_id = if d.verdict == Verdict::Fault {
            Some(count_fault(tx, path, &op.door_id, seq, &row, book)?)
        } else {
            None
        };
        let counts = row.verdict_counts();
        tx.prepare_cached(
            "INSERT INTO doors (door_id, train, operations, healthy, fault, undetermined,
                last_seq, last_operation_id, last_received_ms, last_verdict, last_class,
                last_at_ms)
             VALUES (?1, ?2, 1, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11)
             ON CONFLICT (door_id) DO UPDATE SET
                operations = operations + 1,
                healthy = healthy + excluded.healthy,
                fault = fault + excluded.fault,
                undetermined = undetermined + excluded.undetermined,
                last_seq = iif(excluded.last_at_ms >= coalesce(last_at_ms, excluded.last_at_ms),
                               excluded.last_seq, last_seq),
                last_operation_id = iif(excluded.last_at_ms >= coalesce(last_at_ms,
                               excluded.last_at_ms), excluded.last_operation_id, last_operation_id),
                last_received_ms = iif(excluded.last_at_ms >= coalesce(last_at_ms,
                               excluded.last_at_ms), excluded.last_received_ms, last_received_ms),
                last_verdict = iif(excluded.last_at_ms >= coalesce(last_at_ms, excluded.last_at_ms),
                               excluded.last_verdict, last_verdict),
                last_class = iif(excluded.last_at_ms >= coalesce(last_at_ms, excluded.last_at_ms),
                               excluded.last_class, last_class),
                last_at_ms = max(coalesce(last_at_ms, excluded.last_at_ms), excluded.last_at_ms)",
        )
        .map_err(e("prepare"))?
        .execute(params![
            op.door_id,
            train_of(&op.door_id),
            counts[0],
            counts[1],
            counts[2],
            seq,
            op.operation_id,
            now,
            d.verdict.as_str(),
            d.class,
            row.at_ms,
        ])
        .map_err(e("update door"))?;
        Ok(Ok(row.written(seq, alarm_id)))
    }
}
