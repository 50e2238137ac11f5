//! One group commit in PostgreSQL: every queued write of a batch in one transaction,
//! as in SQLite (`super::super::write`), with what several instances on one database
//! need:
//! - **one writer per door at a time**: the transaction first takes the advisory lock
//!   of every door its operations and events touch (`pg_advisory_xact_lock`, in door-id
//!   order, so two instances never wait on each other in a cycle), and holds them to its
//!   commit; a door's state is read only under its lock;
//! - **no stale cache**: the book of doors is emptied after every batch (committed or
//!   not), so each batch reads the states and active alarms of its doors as committed,
//!   whichever instance wrote them last;
//! - **idempotency** on (`door_id`, `operation_id`) is the primary key of
//!   `operation_keys` (the partitioned `operations` cannot hold that unique constraint:
//!   it would have to contain the partition key); a retry is found there under the lock.
//!
//! An alarm's acknowledgement or closing takes its door's lock and its row's
//! (`FOR UPDATE`).

use super::alarms::count_fault;
use super::schema::{DAY_MS, DAYS_AHEAD, ensure_days};
use super::tx::{PgTx, Prepared, col};
use crate::store::book::{DoorBook, PerDoor};
use crate::store::error::BatchError;
use crate::store::fingerprint::fingerprint;
use crate::store::operation_row::{OperationRow, fleet_of, stored_copy};
use crate::store::rejected::{MAX_REJECTED_ROWS, NewRejected};
use crate::store::views::{EventRecord, NewEvent, train_of};
use crate::store::writer::{
    BatchResult, JobResult, OperationWork, Reply, Work, WriteJob, write_jobs,
};
use doorwatch::dataset::EventKind;
use doorwatch::diagnose::Verdict;
use doorwatch::door::Fleet;
use std::cell::RefCell;

/// The writer thread's side of a PostgreSQL store.
pub(crate) struct PgWriter {
    pub(crate) client: postgres::Client,
    pub(crate) db: String,
    pub(crate) book: DoorBook,
    pub(crate) prepared: RefCell<Prepared>,
    /// The last day (since the epoch) whose partitions are known to exist.
    pub(crate) ready_until: i64,
}

impl PgWriter {
    pub(crate) fn new(client: postgres::Client, db: &str, per_door: Option<PerDoor>) -> Self {
        PgWriter {
            client,
            db: db.to_string(),
            book: DoorBook::new(std::path::Path::new(db), per_door),
            prepared: RefCell::new(Prepared::new()),
            ready_until: i64::MIN,
        }
    }

    /// Makes the day partitions up to [`DAYS_AHEAD`] after `now`'s day, when missing.
    pub(crate) fn ensure_partitions(&mut self, now: i64) {
        let today = now.div_euclid(DAY_MS);
        if self.ready_until > today {
            return;
        }
        ensure_days(&mut self.client, &self.db, today, today + DAYS_AHEAD);
        self.ready_until = today + DAYS_AHEAD;
    }

    /// Writes `batch` in one transaction and commits it.
    pub(crate) fn write_batch(
        &mut self,
        batch: &mut [WriteJob],
    ) -> Result<BatchResult, BatchError> {
        let now = crate::time::now_ms();
        self.ensure_partitions(now);
        let r = self.write_all(batch, now);
        // Another instance may advance these doors before our next batch.
        self.book.forget();
        r
    }

    fn write_all(&mut self, batch: &mut [WriteJob], now: i64) -> Result<BatchResult, BatchError> {
        let PgWriter {
            client,
            db,
            book,
            prepared,
            ..
        } = self;
        let tx = client
            .transaction()
            .map_err(super::tx::step_err(db, "begin"))?;
        let tx = PgTx::new(tx, prepared, db);
        let mut doors: Vec<&str> = batch
            .iter()
            .filter_map(|j| match &j.work {
                Work::Operation(w) => Some(w.op.door_id.as_str()),
                Work::Event(ev) => Some(ev.door_id.as_str()),
                _ => None,
            })
            .collect();
        doors.sort_unstable();
        doors.dedup();
        if !doors.is_empty() {
            tx.query(
                "lock doors",
                "SELECT pg_advisory_xact_lock(hashtextextended(d, 0))
                 FROM (SELECT d FROM unnest($1::text[]) AS d ORDER BY d) AS s",
                &[&doors],
            )?;
        }
        let per_door = book.per_door().cloned();
        let fleet = fleet_of(tx.path(), per_door.as_ref())?;
        let (results, newest) = write_jobs(batch, |work| match work {
            Work::Operation(w) => write_operation(&tx, w, now, fleet.as_ref(), book),
            Work::Event(ev) => write_event(&tx, ev, now, book),
            Work::Rejected(r) => write_rejected(&tx, r, now),
            Work::Alarm(a) => super::alarms::act(&tx, a, now, book),
            Work::Prune(p) => super::prune::prune(&tx, p, now).map(Ok),
        })?;
        book.flush(&tx, newest.unwrap_or(0))?;
        tx.commit()?;
        Ok((results, newest))
    }
}

/// Stores an operation (see `super::super::write`), or answers the copy found stored.
fn write_operation(
    tx: &PgTx<'_, '_>,
    w: &OperationWork,
    now: i64,
    fleet: Option<&Fleet<'_>>,
    book: &mut DoorBook,
) -> JobResult {
    let db = tx.db;
    let op = &*w.op;
    let fp = fingerprint(op) as i64;
    let existing = tx.query_opt(
        "find operation",
        "SELECT o.seq, o.received_ms, o.fingerprint, o.diagnosis, o.door_report, o.alarm_id,
                o.late
         FROM operation_keys k JOIN operations o ON o.seq = k.seq AND o.received_ms = k.received_ms
         WHERE k.door_id = $1 AND k.operation_id = $2",
        &[&op.door_id, &op.operation_id],
    )?;
    if let Some(r) = existing {
        let found = (
            col(db, &r, 0)?,
            col(db, &r, 1)?,
            col(db, &r, 2)?,
            col(db, &r, 3)?,
            col(db, &r, 4)?,
            col(db, &r, 5)?,
            col(db, &r, 6)?,
        );
        return stored_copy(tx.path(), op, fp, found);
    }
    let row = OperationRow::judge(tx.path(), w, fleet, now, tx, book)?;
    let (d, p) = (&row.diagnosis, &row.params);
    let seq: i64 = {
        let r = tx.query("next seq", "SELECT nextval('operations_seq')", &[])?;
        match r.first() {
            Some(r) => col(db, r, 0)?,
            None => return Err(super::tx::no_row(db, "next seq")),
        }
    };
    tx.execute(
        "insert operation key",
        "INSERT INTO operation_keys (door_id, operation_id, seq, received_ms)
         VALUES ($1, $2, $3, $4)",
        &[&op.door_id, &op.operation_id, &seq, &now],
    )?;
    tx.execute(
        "insert operation",
        "INSERT INTO operations (seq, door_id, operation_id, received_ms, source, profile_s,
            label, verdict, class, reason, spe, t2, phi, spe_limit, t2_limit, phi_limit,
            j_c, alpha_c, beta_c, j_o, alpha_o, beta_o, top_contributor, fingerprint,
            diagnosis, started_ms, ambient_c, door_report, late)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15, $16,
            $17, $18, $19, $20, $21, $22, $23, $24, $25, $26, $27, $28, $29)",
        &[
            &seq,
            &op.door_id,
            &op.operation_id,
            &now,
            &w.origin.as_str(),
            &op.profile_s,
            &op.label,
            &d.verdict.as_str(),
            &d.class,
            &d.reason,
            &row.spe,
            &row.t2,
            &row.phi,
            &row.limits[0],
            &row.limits[1],
            &row.limits[2],
            &p[0],
            &p[1],
            &p[2],
            &p[3],
            &p[4],
            &p[5],
            &d.top_contributor,
            &fp,
            &row.diagnosis_json,
            &row.started_ms,
            &row.ambient_c,
            &row.report_json,
            &row.late,
        ],
    )?;
    if let Some(s) = &w.samples {
        tx.execute(
            "insert samples",
            "INSERT INTO samples (seq, received_ms, open_n, close_n, data, codec)
             VALUES ($1, $2, $3, $4, $5, $6)",
            &[&seq, &now, &s.open_n, &s.close_n, &s.data, &s.codec],
        )?;
    }
    let alarm_id = if d.verdict == Verdict::Fault {
        Some(count_fault(tx, &op.door_id, seq, &row, book)?)
    } else {
        None
    };
    let counts = row.verdict_counts();
    tx.execute(
        "update door",
        "INSERT INTO doors AS t (door_id, train, operations, healthy, fault, undetermined,
            last_seq, last_operation_id, last_received_ms, last_verdict, last_class, last_at_ms)
         VALUES ($1, $2, 1, $3, $4, $5, $6, $7, $8, $9, $10, $11)
         ON CONFLICT (door_id) DO UPDATE SET
            operations = t.operations + 1,
            healthy = t.healthy + excluded.healthy,
            fault = t.fault + excluded.fault,
            undetermined = t.undetermined + excluded.undetermined,
            last_seq = CASE WHEN excluded.last_at_ms >= coalesce(t.last_at_ms, excluded.last_at_ms)
                THEN excluded.last_seq ELSE t.last_seq END,
            last_operation_id = CASE WHEN excluded.last_at_ms >= coalesce(t.last_at_ms,
                excluded.last_at_ms) THEN excluded.last_operation_id ELSE t.last_operation_id END,
            last_received_ms = CASE WHEN excluded.last_at_ms >= coalesce(t.last_at_ms,
                excluded.last_at_ms) THEN excluded.last_received_ms ELSE t.last_received_ms END,
            last_verdict = CASE WHEN excluded.last_at_ms >= coalesce(t.last_at_ms,
                excluded.last_at_ms) THEN excluded.last_verdict ELSE t.last_verdict END,
            last_class = CASE WHEN excluded.last_at_ms >= coalesce(t.last_at_ms,
                excluded.last_at_ms) THEN excluded.last_class ELSE t.last_class END,
            last_at_ms = greatest(coalesce(t.last_at_ms, excluded.last_at_ms), excluded.last_at_ms)",
        &[
            &op.door_id,
            &train_of(&op.door_id),
            &counts[0],
            &counts[1],
            &counts[2],
            &seq,
            &op.operation_id,
            &now,
            &d.verdict.as_str(),
            &d.class,
            &row.at_ms,
        ],
    )?;
    Ok(Ok(row.written(seq, alarm_id)))
}

/// Stores a maintenance event (see `super::super::events`).
fn write_event(tx: &PgTx<'_, '_>, ev: &NewEvent, now: i64, book: &mut DoorBook) -> JobResult {
    let recommissions = matches!(ev.kind, EventKind::Maintenance | EventKind::Replacement);
    let recommissioned =
        recommissions && book.per_door().is_some() && book.recommission(tx, &ev.door_id)?;
    let rows = tx.query(
        "insert event",
        "INSERT INTO door_events (door_id, kind, at_ms, note, by, received_ms, recommissioned)
         VALUES ($1, $2, $3, $4, $5, $6, $7) RETURNING event_id",
        &[
            &ev.door_id,
            &ev.kind.as_str(),
            &ev.at_ms,
            &ev.note,
            &ev.by,
            &now,
            &recommissioned,
        ],
    )?;
    let event_id = match rows.first() {
        Some(r) => col(tx.db, r, 0)?,
        None => return Err(super::tx::no_row(tx.db, "insert event")),
    };
    Ok(Ok(Reply::Event(EventRecord::stored(
        ev,
        event_id,
        now,
        recommissioned,
    ))))
}

/// Stores a dead letter and deletes those beyond the newest [`MAX_REJECTED_ROWS`].
fn write_rejected(tx: &PgTx<'_, '_>, r: &NewRejected, now: i64) -> JobResult {
    let rows = tx.query(
        "insert rejected",
        "INSERT INTO rejected (received_ms, origin, topic, topic_door, door_id, code, message,
                               payload_bytes, payload_head)
         VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9) RETURNING rejected_id",
        &[
            &now,
            &r.origin.as_str(),
            &r.topic,
            &r.topic_door,
            &r.door_id,
            &r.code,
            &r.message,
            &i64::try_from(r.payload_bytes).unwrap_or(i64::MAX),
            &r.payload_head,
        ],
    )?;
    let id: i64 = match rows.first() {
        Some(row) => col(tx.db, row, 0)?,
        None => return Err(super::tx::no_row(tx.db, "insert rejected")),
    };
    tx.execute(
        "trim rejected",
        "DELETE FROM rejected WHERE rejected_id <= $1",
        &[&id.saturating_sub(MAX_REJECTED_ROWS)],
    )?;
    Ok(Ok(Reply::Rejected(id)))
}
