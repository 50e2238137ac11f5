//! Alarms in PostgreSQL: the writes of `super::super::alarms` (a fault opens or counts
//! on its door's alarm; a maintainer's action moves it) and the row they are read from.

use super::tx::{PgTx, col, no_row};
use crate::store::alarm_action::{answer, forget_if_inactive, transition};
use crate::store::book::DoorBook;
use crate::store::error::BatchError;
use crate::store::operation_row::OperationRow;
use crate::store::views::{AlarmRecord, AlarmSeverity, Change};
use crate::store::writer::{AlarmWork, JobResult};
use crate::time::format_rfc3339_ms;
use doorwatch::door::alarm::{AlarmAction, AlarmState, opens_alarm};

/// The columns [`alarm_row`] reads, in order.
pub(crate) const ALARM_COLUMNS: &str = "alarm_id, door_id, state, opened_ms, opened_seq, class, \
    spe, t2, phi, health_index, trend, trend_alarm, faults, last_seq, last_ms, acknowledged_by, \
    acknowledged_ms, closed_by, closed_ms, finding, note";

/// An alarm from a row of [`ALARM_COLUMNS`]; the error names what is wrong.
pub(crate) fn alarm_row(r: &postgres::Row) -> Result<AlarmRecord, String> {
    let g = |e: postgres::Error| e.to_string();
    let state: String = r.try_get(2).map_err(g)?;
    let state =
        AlarmState::parse(&state).ok_or_else(|| format!("unknown alarm state `{state}`"))?;
    let change = |by: Option<String>, at: Option<i64>| {
        at.map(|at| Change {
            by,
            at: format_rfc3339_ms(at),
        })
    };
    Ok(AlarmRecord {
        alarm_id: r.try_get(0).map_err(g)?,
        door_id: r.try_get(1).map_err(g)?,
        state,
        opened_at: format_rfc3339_ms(r.try_get(3).map_err(g)?),
        opened_seq: r.try_get(4).map_err(g)?,
        class: r.try_get(5).map_err(g)?,
        severity: AlarmSeverity {
            spe: r.try_get(6).map_err(g)?,
            t2: r.try_get(7).map_err(g)?,
            phi: r.try_get(8).map_err(g)?,
        },
        health_index: r.try_get(9).map_err(g)?,
        trend: r.try_get(10).map_err(g)?,
        trend_alarm: r.try_get(11).map_err(g)?,
        faults: r.try_get(12).map_err(g)?,
        last_seq: r.try_get(13).map_err(g)?,
        last_fault_at: format_rfc3339_ms(r.try_get(14).map_err(g)?),
        acknowledged: change(r.try_get(15).map_err(g)?, r.try_get(16).map_err(g)?),
        closed: change(r.try_get(17).map_err(g)?, r.try_get(18).map_err(g)?),
        finding: r.try_get(19).map_err(g)?,
        note: r.try_get(20).map_err(g)?,
    })
}

/// Counts the fault verdict of operation `seq` of `door_id` (its values in `row`) on
/// the door's active alarm, or opens one. Returns the alarm's id.
pub(crate) fn count_fault(
    tx: &PgTx<'_, '_>,
    door_id: &str,
    seq: i64,
    row: &OperationRow,
    book: &mut DoorBook,
) -> Result<i64, BatchError> {
    let active = book.active_alarm(tx, door_id)?;
    let id = match active {
        Some(id) if !opens_alarm(row.diagnosis.verdict, true) => {
            tx.execute(
                "count fault on alarm",
                "UPDATE alarms SET faults = faults + 1, last_seq = greatest(last_seq, $2),
                    last_ms = greatest(last_ms, $3) WHERE alarm_id = $1",
                &[&id, &seq, &row.at_ms],
            )?;
            id
        }
        _ => {
            let rows = tx.query(
                "open alarm",
                "INSERT INTO alarms (door_id, opened_seq, opened_ms, class, spe, t2, phi,
                    health_index, trend, trend_alarm, state, faults, last_seq, last_ms)
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, 'open', 1, $2, $3)
                 RETURNING alarm_id",
                &[
                    &door_id,
                    &seq,
                    &row.at_ms,
                    &row.diagnosis.class,
                    &row.spe,
                    &row.t2,
                    &row.phi,
                    &row.health_index,
                    &row.trend,
                    &row.trend_alarm,
                ],
            )?;
            let id: i64 = match rows.first() {
                Some(r) => col(tx.db, r, 0)?,
                None => return Err(no_row(tx.db, "open alarm")),
            };
            book.set_active(door_id, Some(id));
            id
        }
    };
    tx.execute(
        "link alarm",
        "UPDATE operations SET alarm_id = $1 WHERE seq = $2 AND received_ms = $3",
        &[&id, &seq, &row.received_ms],
    )?;
    Ok(id)
}

fn read_alarm(
    tx: &PgTx<'_, '_>,
    alarm_id: i64,
    lock: bool,
) -> Result<Option<AlarmRecord>, BatchError> {
    let text = if lock {
        "SELECT alarm_id, door_id, state, opened_ms, opened_seq, class, spe, t2, phi,
            health_index, trend, trend_alarm, faults, last_seq, last_ms, acknowledged_by,
            acknowledged_ms, closed_by, closed_ms, finding, note
         FROM alarms WHERE alarm_id = $1 FOR UPDATE"
    } else {
        "SELECT alarm_id, door_id, state, opened_ms, opened_seq, class, spe, t2, phi,
            health_index, trend, trend_alarm, faults, last_seq, last_ms, acknowledged_by,
            acknowledged_ms, closed_by, closed_ms, finding, note
         FROM alarms WHERE alarm_id = $1"
    };
    match tx.query_opt("read alarm", text, &[&alarm_id])? {
        Some(r) => alarm_row(&r)
            .map(Some)
            .map_err(|message| BatchError::Corrupt {
                path: tx.path().to_path_buf(),
                what: format!("alarm {alarm_id}"),
                message,
            }),
        None => Ok(None),
    }
}

/// A maintainer's action on an alarm: 404 when there is no such alarm, 409 when its
/// state does not allow the action.
pub(crate) fn act(tx: &PgTx<'_, '_>, a: &AlarmWork, now: i64, book: &mut DoorBook) -> JobResult {
    let alarm_id = a.alarm_id;
    // The door's lock first (as its operations take it), so that no instance counts a
    // fault on this alarm while it closes. Taken after the batch's own doors' locks: a
    // cycle with another instance is broken by PostgreSQL's deadlock detection (the
    // batch fails and its jobs are written one by one).
    tx.query(
        "lock the alarm's door",
        "SELECT pg_advisory_xact_lock(hashtextextended(door_id, 0)) FROM alarms
         WHERE alarm_id = $1",
        &[&alarm_id],
    )?;
    let found = read_alarm(tx, alarm_id, true)?;
    let (alarm, to) = match transition(alarm_id, found, &a.action) {
        Ok(t) => t,
        Err(refused) => return Ok(Err(refused)),
    };
    let (by, note) = (a.by.as_deref(), a.note.as_deref());
    match &a.action {
        AlarmAction::Acknowledge => tx.execute(
            "update alarm",
            "UPDATE alarms SET state = $2, acknowledged_by = $3, acknowledged_ms = $4
             WHERE alarm_id = $1",
            &[&alarm_id, &to.as_str(), &by, &now],
        )?,
        AlarmAction::Close(finding) => tx.execute(
            "update alarm",
            "UPDATE alarms SET state = $2, closed_by = $3, closed_ms = $4, finding = $5,
                note = $6 WHERE alarm_id = $1",
            &[&alarm_id, &to.as_str(), &by, &now, &finding.as_str(), &note],
        )?,
    };
    forget_if_inactive(tx, book, &alarm, to)?;
    answer(tx.path(), alarm_id, read_alarm(tx, alarm_id, false)?)
}
