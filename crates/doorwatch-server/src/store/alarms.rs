//! Alarms in SQLite: a fault verdict opens or counts on its door's alarm (in the
//! operation's transaction), a maintainer's action moves it (in the writer, so that it
//! is ordered with the operations), and the queries list them. The rules are
//! [`doorwatch::door::alarm`]'s.

use super::alarm_action::{answer, forget_if_inactive, transition};
use super::book::DoorBook;
use super::error::{BatchError, StoreError};
use super::operation_row::OperationRow;
use super::reads::SqliteReads;
use super::views::{AlarmQuery, AlarmRecord, AlarmSeverity, Change};
use super::write::step_err;
use super::writer::{AlarmWork, JobResult};
use crate::time::format_rfc3339_ms;
use doorwatch::door::alarm::{AlarmAction, AlarmState, opens_alarm};
use rusqlite::{OptionalExtension, Transaction, params};
use std::path::Path;

/// The columns [`alarm_row`] reads, in order.
const ALARM_COLUMNS: &str = "alarm_id, door_id, state, opened_ms, opened_seq, class, spe, t2, \
    phi, health_index, trend, trend_alarm, faults, last_seq, last_ms, acknowledged_by, \
    acknowledged_ms, closed_by, closed_ms, finding, note";

fn alarm_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<AlarmRecord> {
    let state: String = r.get(2)?;
    let state = AlarmState::parse(&state).ok_or_else(|| {
        rusqlite::Error::FromSqlConversionFailure(
            2,
            rusqlite::types::Type::Text,
            format!("unknown alarm state `{state}`").into(),
        )
    })?;
    let change = |by: Option<String>, at: Option<i64>| {
        at.map(|at| Change {
            by,
            at: format_rfc3339_ms(at),
        })
    };
    Ok(AlarmRecord {
        alarm_id: r.get(0)?,
        door_id: r.get(1)?,
        state,
        opened_at: format_rfc3339_ms(r.get(3)?),
        opened_seq: r.get(4)?,
        class: r.get(5)?,
        severity: AlarmSeverity {
            spe: r.get(6)?,
            t2: r.get(7)?,
            phi: r.get(8)?,
        },
        health_index: r.get(9)?,
        trend: r.get(10)?,
        trend_alarm: r.get(11)?,
        faults: r.get(12)?,
        last_seq: r.get(13)?,
        last_fault_at: format_rfc3339_ms(r.get(14)?),
        acknowledged: change(r.get(15)?, r.get(16)?),
        closed: change(r.get(17)?, r.get(18)?),
        finding: r.get(19)?,
        note: r.get(20)?,
    })
}

/// Counts the fault verdict of operation `seq` of `door_id` (its values in `row`) on
/// the door's active alarm, or opens one. Returns the alarm's id; the operation row gets
/// it too.
pub(crate) fn count_fault(
    tx: &Transaction<'_>,
    path: &Path,
    door_id: &str,
    seq: i64,
    row: &OperationRow,
    book: &mut DoorBook,
) -> Result<i64, BatchError> {
    let e = |step: &'static str| step_err(path, step);
    let active = book.active_alarm(tx, door_id)?;
    let id = match active {
        Some(id) if !opens_alarm(row.diagnosis.verdict, true) => {
            tx.prepare_cached(
                "UPDATE alarms SET faults = faults + 1, last_seq = max(last_seq, ?2),
                    last_ms = max(last_ms, ?3) WHERE alarm_id = ?1",
            )
            .map_err(e("prepare"))?
            .execute(params![id, seq, row.at_ms])
            .map_err(e("count fault on alarm"))?;
            id
        }
        _ => {
            tx.prepare_cached(
                "INSERT INTO alarms (door_id, opened_seq, opened_ms, class, spe, t2, phi,
                    health_index, trend, trend_alarm, state, faults, last_seq, last_ms)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, 'open', 1, ?2, ?3)",
            )
            .map_err(e("prepare"))?
            .execute(params![
                door_id,
                seq,
                row.at_ms,
                row.diagnosis.class,
                row.spe,
                row.t2,
                row.phi,
                row.health_index,
                row.trend,
                row.trend_alarm,
            ])
            .map_err(e("open alarm"))?;
            let id = tx.last_insert_rowid();
            book.set_active(door_id, Some(id));
            id
        }
    };
    tx.prepare_cached("UPDATE operations SET alarm_id = ?1 WHERE seq = ?2")
        .map_err(e("prepare"))?
        .execute(params![id, seq])
        .map_err(e("link alarm"))?;
    Ok(id)
}

/// A maintainer's action on an alarm: 404 when there is no such alarm, 409 when its
/// state does not allow the action.
pub(crate) fn act(
    tx: &Transaction<'_>,
    path: &Path,
    a: &AlarmWork,
    now: i64,
    book: &mut DoorBook,
) -> JobResult {
    let e = |step: &'static str| step_err(path, step);
    let alarm_id = a.alarm_id;
    let read = |tx: &Transaction<'_>| {
        tx.prepare_cached(&format!(
            "SELECT {ALARM_COLUMNS} FROM alarms WHERE alarm_id = ?1"
        ))?
        .query_row([alarm_id], alarm_row)
        .optional()
    };
    let found = read(tx).map_err(e("read alarm"))?;
    let (alarm, to) = match transition(alarm_id, found, &a.action) {
        Ok(t) => t,
        Err(refused) => return Ok(Err(refused)),
    };
    let (by, note) = (a.by.as_deref(), a.note.as_deref());
    match &a.action {
        AlarmAction::Acknowledge => tx
            .prepare_cached(
                "UPDATE alarms SET state = ?2, acknowledged_by = ?3, acknowledged_ms = ?4
                 WHERE alarm_id = ?1",
            )
            .map_err(e("prepare"))?
            .execute(params![alarm_id, to.as_str(), by, now]),
        AlarmAction::Close(finding) => tx
            .prepare_cached(
                "UPDATE alarms SET state = ?2, closed_by = ?3, closed_ms = ?4, finding = ?5,
                    note = ?6 WHERE alarm_id = ?1",
            )
            .map_err(e("prepare"))?
            .execute(params![
                alarm_id,
                to.as_str(),
                by,
                now,
                finding.as_str(),
                note
            ]),
    }
    .map_err(e("update alarm"))?;
    forget_if_inactive(tx, book, &alarm, to)?;
    answer(path, alarm_id, read(tx).map_err(e("read alarm"))?)
}

impl SqliteReads {
    /// Alarms, newest first (see [`AlarmQuery`]).
    pub fn alarms(&self, q: &AlarmQuery) -> Result<Vec<AlarmRecord>, StoreError> {
        let text = format!(
            "SELECT {ALARM_COLUMNS} FROM alarms
             WHERE (?1 IS NULL OR state = ?1) AND (?2 IS NULL OR door_id = ?2)
               AND last_ms >= ?3
             ORDER BY alarm_id DESC LIMIT ?4"
        );
        self.read(|c| {
            let mut st = c.prepare_cached(&text)?;
            let rows = st.query_map(
                params![
                    q.state.map(AlarmState::as_str),
                    q.door_id,
                    q.since_ms.unwrap_or(i64::MIN),
                    i64::try_from(q.limit).unwrap_or(i64::MAX)
                ],
                alarm_row,
            )?;
            rows.collect()
        })
    }

    /// One alarm.
    pub fn alarm(&self, alarm_id: i64) -> Result<Option<AlarmRecord>, StoreError> {
        let text = format!("SELECT {ALARM_COLUMNS} FROM alarms WHERE alarm_id = ?1");
        self.read(|c| {
            c.prepare_cached(&text)?
                .query_row([alarm_id], alarm_row)
                .optional()
        })
    }
}
