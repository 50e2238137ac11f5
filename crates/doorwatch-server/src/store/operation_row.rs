//! A new operation's write, the part both backends share (`super::write`,
//! `super::pg::write`): its judgement (as queued, or with its door's state), the values
//! its `operations` row, its door's counters and the alarm it may open take from it and
//! its diagnosis ([`OperationRow`], computed once here), and the answers: the row
//! written, or the copy found stored under the same ids (a retry, or a conflict).
//! Nothing here knows SQL: each backend binds these values in its own statements.

use super::book::{BookDb, DoorBook, PerDoor};
use super::error::{BatchError, StoreError};
use super::views::Written;
use super::writer::{Judgement, OperationWork, Reply};
use crate::time::format_rfc3339_ms;
use doorwatch::Operation;
use doorwatch::diagnose::{Diagnosis, Verdict};
use doorwatch::door::{DoorReport, Fleet, observation};
use std::path::Path;

/// A number as stored: `NULL` when absent or not finite.
fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// What a new operation's rows take from it and its judgement, for either backend.
pub(crate) struct OperationRow {
    /// When it was received (the batch's time), ms since the epoch.
    pub(crate) received_ms: i64,
    /// Its diagnosis (judged with its door's state when it was queued estimated).
    pub(crate) diagnosis: Diagnosis,
    /// What the door's state said (per-door diagnosis only).
    pub(crate) report: Option<DoorReport>,
    /// Judged as a late arrival (the door's state was not changed).
    pub(crate) late: bool,
    /// The diagnosis as the JSON stored.
    pub(crate) diagnosis_json: String,
    /// The door report as the JSON stored.
    pub(crate) report_json: Option<String>,
    /// SPE (Q) statistic, as stored.
    pub(crate) spe: Option<f64>,
    /// Hotelling T², as stored.
    pub(crate) t2: Option<f64>,
    /// Combined index φ, as stored.
    pub(crate) phi: Option<f64>,
    /// The limits of SPE, T² and φ in force, as stored.
    pub(crate) limits: [Option<f64>; 3],
    /// The six parameters in Table 2 order, as stored.
    pub(crate) params: [Option<f64>; 6],
    /// The ambient temperature the operation gives, °C, as stored.
    pub(crate) ambient_c: Option<f64>,
    /// When the operation started, ms since the epoch, if it says.
    pub(crate) started_ms: Option<i64>,
    /// When it happened: its start, else its receipt, ms since the epoch (orders the
    /// door's latest operation and its alarm's faults).
    pub(crate) at_ms: i64,
    /// The health index of the door report, as an alarm opened by this operation
    /// stores it.
    pub(crate) health_index: Option<f64>,
    /// Its slope per operation, likewise.
    pub(crate) trend: Option<f64>,
    /// Whether the door report raised the trend alarm.
    pub(crate) trend_alarm: bool,
}

impl OperationRow {
    /// The row of `work` received at `now`: its diagnosis as queued, or judged with its
    /// door's state (read through `db`, advanced in `book`; `fleet` is the per-door
    /// model), and the values stored of it.
    pub(crate) fn judge(
        path: &Path,
        work: &OperationWork,
        fleet: Option<&Fleet<'_>>,
        now: i64,
        db: &dyn BookDb,
        book: &mut DoorBook,
    ) -> Result<OperationRow, BatchError> {
        let op = &*work.op;
        // Cloned, not taken: a failed batch is retried job by job.
        let judgement = work.judgement.as_deref().cloned();
        let (d, report, late) = judge(path, op, judgement, fleet, now, db, book)?;
        let (diagnosis_json, report_json) = encode(path, op, &d, report.as_ref())?;
        let started_ms = op.started_at.map(|t| t.as_millisecond());
        Ok(OperationRow {
            received_ms: now,
            late,
            diagnosis_json,
            report_json,
            spe: finite(d.spe),
            t2: finite(d.t2),
            phi: finite(d.phi),
            limits: [d.limits.spe, d.limits.t2, d.limits.phi].map(|l| finite(Some(l))),
            params: stored_params(&d),
            ambient_c: finite(op.ambient_c),
            started_ms,
            at_ms: started_ms.unwrap_or(now),
            health_index: finite(report.as_ref().and_then(|r| r.health_index)),
            trend: finite(report.as_ref().and_then(|r| r.trend)),
            trend_alarm: report.as_ref().is_some_and(|r| r.trend_alarm),
            diagnosis: d,
            report,
        })
    }

    /// What the door's counters `healthy`, `fault` and `undetermined` add: 1 for the
    /// operation's verdict, 0 for the others.
    pub(crate) fn verdict_counts(&self) -> [i64; 3] {
        let v = self.diagnosis.verdict;
        [Verdict::Healthy, Verdict::Fault, Verdict::Undetermined].map(|k| i64::from(v == k))
    }

    /// The answer once the row is written as `seq` (and, for a fault, counted on alarm
    /// `alarm_id`).
    pub(crate) fn written(self, seq: i64, alarm_id: Option<i64>) -> Reply {
        Reply::Operation(Box::new(Written {
            seq,
            received_ms: self.received_ms,
            duplicate: false,
            diagnosis: self.diagnosis,
            door: self.report,
            alarm_id,
            late: self.late,
        }))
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
fn judge(
    path: &Path,
    op: &Operation,
    judgement: Option<Judgement>,
    fleet: Option<&Fleet<'_>>,
    now: i64,
    db: &dyn BookDb,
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
            let j = book.judge(db, fleet, op, est, obs)?;
            Ok((j.diagnosis, Some(j.report), j.late))
        }
        None => Err(corrupt("judged twice".into())),
    }
}

/// The diagnosis and the door report as the JSON stored.
fn encode(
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
fn stored_params(d: &Diagnosis) -> [Option<f64>; 6] {
    d.params
        .map(|p| p.to_array().map(Some))
        .unwrap_or([None; 6])
        .map(finite)
}

/// The fleet of the book's per-door model, if it has one.
pub(crate) fn fleet_of<'a>(
    path: &Path,
    per_door: Option<&'a PerDoor>,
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
