//! One group commit in SQLite: every queued write of a batch in one `IMMEDIATE`
//! transaction — an operation's row, its samples (`--keep-samples`), its door's summary
//! row, its door's state ([`super::book`]) and alarm ([`super::alarms`]); a maintenance
//! event ([`super::events`]); an alarm's acknowledgement or closing — committed once. A retried operation (same ids, same fingerprint) is answered with
//! the stored copy; a different one under a stored id is a conflict. Any other failure
//! fails the whole batch: the transaction is dropped, so it is rolled back.

use super::book::{BookDb, DoorBook};
use super::codec::StoredSamples;
use super::error::{BatchError, StoreError};
use super::fingerprint::fingerprint;
use super::views::{Origin, Written, train_of};
use super::writer::{Judgement, Reply, Work, WriteJob};
use crate::time::format_rfc3339_ms;
use doorwatch::Operation;
use doorwatch::diagnose::{Diagnosis, Verdict};
use doorwatch::door::{DoorReport, Fleet, observation};
use rusqlite::{Connection, OptionalExtension, Transaction, TransactionBehavior, params};
use std::path::Path;

/// The answer for each job of a batch (in order), and the newest `seq` written.
pub(crate) type BatchResult = (Vec<Result<Reply, StoreError>>, Option<i64>);

pub(crate) fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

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
    let mut results = Vec::with_capacity(batch.len());
    let mut newest = None;
    let now = crate::time::now_ms();
    let per_door = book.per_door().cloned();
    let fleet = fleet_of(path, per_door.as_ref())?;
    for job in batch.iter_mut() {
        let res = match &mut job.work {
            Work::Operation {
                op,
                judgement,
                origin,
                samples,
            } => {
                let w = Op {
                    tx: &tx,
                    path,
                    now,
                    fleet: fleet.as_ref(),
                };
                // Cloned, not taken: a failed batch is retried job by job.
                let r = w.write(
                    op,
                    judgement.as_deref().cloned(),
                    *origin,
                    samples.as_ref(),
                    book,
                )?;
                if let Ok(Reply::Operation(wr)) = &r
                    && !wr.duplicate
                {
                    newest = Some(wr.seq);
                }
                r
            }
            Work::Event(ev) => super::events::write_event(&tx, path, ev, now, book)?,
            Work::Rejected(r) => super::rejected::write_rejected(&tx, path, r, now)?,
            Work::Alarm {
                alarm_id,
                action,
                note,
                by,
            } => super::alarms::act(
                &tx,
                path,
                *alarm_id,
                action,
                note.as_deref(),
                by.as_deref(),
                now,
                book,
            )?,
            Work::Prune(p) => Ok(super::prune::prune(&tx, path, p)?),
        };
        results.push(res);
    }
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
    fn write(
        &self,
        op: &Operation,
        judgement: Option<Judgement>,
        origin: Origin,
        samples: Option<&StoredSamples>,
        book: &mut DoorBook,
    ) -> Result<Result<Reply, StoreError>, BatchError> {
        let (tx, path, now) = (self.tx, self.path, self.now);
        let e = |step: &'static str| step_err(path, step);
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
        let (d, report, late) = judge(path, op, judgement, self.fleet, now, tx, book)?;
        let (json, report_json) = encode(path, op, &d, report.as_ref())?;
        let p = stored_params(&d);
        let started_ms = op.started_at.map(|t| t.as_millisecond());
        let at_ms = started_ms.unwrap_or(now);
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
            origin.as_str(),
            op.profile_s,
            op.label,
            d.verdict.as_str(),
            d.class,
            d.reason,
            finite(d.spe),
            finite(d.t2),
            finite(d.phi),
            finite(Some(d.limits.spe)),
            finite(Some(d.limits.t2)),
            finite(Some(d.limits.phi)),
            p[0],
            p[1],
            p[2],
            p[3],
            p[4],
            p[5],
            d.top_contributor,
            fp,
            json,
            started_ms,
            finite(op.ambient_c),
            report_json,
            late,
        ])
        .map_err(e("insert operation"))?;
        let seq = tx.last_insert_rowid();
        if let Some(s) = samples {
            tx.prepare_cached(
                "INSERT INTO samples (seq, open_n, close_n, data, codec)
                 VALUES (?1, ?2, ?3, ?4, ?5)",
            )
            .map_err(e("prepare"))?
            .execute(params![seq, s.open_n, s.close_n, s.data, s.codec])
            .map_err(e("insert samples"))?;
        }
        let alarm_id = if d.verdict == Verdict::Fault {
            Some(super::alarms::count_fault(
                tx,
                path,
                &op.door_id,
                seq,
                at_ms,
                &d,
                report.as_ref(),
                book,
            )?)
        } else {
            None
        };
        let v = d.verdict;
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
            (v == Verdict::Healthy) as i64,
            (v == Verdict::Fault) as i64,
            (v == Verdict::Undetermined) as i64,
            seq,
            op.operation_id,
            now,
            v.as_str(),
            d.class,
            at_ms,
        ])
        .map_err(e("update door"))?;
        Ok(Ok(Reply::Operation(Box::new(Written {
            seq,
            received_ms: now,
            duplicate: false,
            diagnosis: d,
            door: report,
            alarm_id,
            late,
        }))))
    }
}

/// What is stored of an operation found under the same ids:
/// `(seq, received_ms, fingerprint, diagnosis, door_report, alarm_id, late)`.
pub(crate) type StoredCopy = (i64, i64, i64, String, Option<String>, Option<i64>, bool);

fn corrupt_of(path: &Path, op: &Operation) -> impl Fn(String) -> BatchError {
    let path = path.to_path_buf();
    let what = format!("{}/{}", op.door_id, op.operation_id);
    move |message| BatchError::Corrupt {
        path: path.clone(),
        what: what.clone(),
        message,
    }
}

/// The answer to an operation found stored: the stored copy for a retry (same
/// fingerprint `fp`), a conflict otherwise.
pub(crate) fn stored_copy(
    path: &Path,
    op: &Operation,
    fp: i64,
    (seq, received_ms, stored_fp, diag, report, alarm_id, late): StoredCopy,
) -> Result<Result<Reply, StoreError>, BatchError> {
    let corrupt = corrupt_of(path, op);
    if stored_fp != fp {
        return Ok(Err(StoreError::Conflict {
            door_id: op.door_id.clone(),
            operation_id: op.operation_id.clone(),
            received_at: format_rfc3339_ms(received_ms),
        }));
    }
    let diagnosis =
        serde_json::from_str(&diag).map_err(|err| corrupt(format!("diagnosis: {err}")))?;
    let door = report
        .map(|r| serde_json::from_str(&r))
        .transpose()
        .map_err(|err| corrupt(format!("door report: {err}")))?;
    Ok(Ok(Reply::Operation(Box::new(Written {
        seq,
        received_ms,
        duplicate: true,
        diagnosis,
        door,
        alarm_id,
        late,
    }))))
}

/// The operation's diagnosis, its door's report and whether it came late: as given, or
/// judged with the door's state (advancing it in `book`).
pub(crate) fn judge(
    path: &Path,
    op: &Operation,
    judgement: Option<Judgement>,
    fleet: Option<&Fleet<'_>>,
    now: i64,
    tx: &dyn BookDb,
    book: &mut DoorBook,
) -> Result<(Diagnosis, Option<DoorReport>, bool), BatchError> {
    let corrupt = corrupt_of(path, op);
    match judgement {
        Some(Judgement::Done(d)) => Ok((d, None, false)),
        Some(Judgement::Estimated(est)) => {
            let fleet = fleet
                .ok_or_else(|| corrupt("estimated, but the store has no per-door model".into()))?;
            let mut obs = observation(op);
            if obs.t.is_none() {
                obs.t = Some(now as f64 / 1000.0);
            }
            let j = book.judge(tx, fleet, op, est, obs)?;
            Ok((j.diagnosis, Some(j.report), j.late))
        }
        None => Err(corrupt("judged twice".into())),
    }
}

/// The diagnosis and the door report as the JSON stored.
pub(crate) fn encode(
    path: &Path,
    op: &Operation,
    d: &Diagnosis,
    report: Option<&DoorReport>,
) -> Result<(String, Option<String>), BatchError> {
    let corrupt = corrupt_of(path, op);
    let json = serde_json::to_string(d)
        .map_err(|err| corrupt(format!("diagnosis does not serialise: {err}")))?;
    let report_json = report
        .map(serde_json::to_string)
        .transpose()
        .map_err(|err| corrupt(format!("door report does not serialise: {err}")))?;
    Ok((json, report_json))
}

/// The six parameters of a diagnosis as stored (`NULL` when absent or not finite).
pub(crate) fn stored_params(d: &Diagnosis) -> [Option<f64>; 6] {
    d.params
        .map(|p| p.to_array().map(Some))
        .unwrap_or([None; 6])
        .map(finite)
}

/// The fleet of the book's per-door model, if it has one.
pub(crate) fn fleet_of<'a>(
    path: &Path,
    per_door: Option<&'a super::book::PerDoor>,
) -> Result<Option<Fleet<'a>>, BatchError> {
    per_door
        .map(|p| p.fleet())
        .transpose()
        .map_err(|err| BatchError::Corrupt {
            path: path.to_path_buf(),
            what: "the model".into(),
            message: err.to_string(),
        })
}
