//! Maintenance events in SQLite: stored by the writer (ordered with the operations),
//! re-commissioning the door after `maintenance` or `replacement`, and listed per door.

use super::book::DoorBook;
use super::error::{BatchError, StoreError};
use super::reads::SqliteReads;
use super::views::{EventRecord, NewEvent, StoredState};
use super::write::step_err;
use super::writer::Reply;
use crate::time::format_rfc3339_ms;
use doorwatch::dataset::EventKind;
use rusqlite::{OptionalExtension, Transaction, params};
use std::path::Path;

/// Stores `ev`; a `maintenance` or `replacement` of a door that has operations starts
/// its new commissioning from the next operation on.
pub(crate) fn write_event(
    tx: &Transaction<'_>,
    path: &Path,
    ev: &NewEvent,
    now: i64,
    book: &mut DoorBook,
) -> Result<Result<Reply, StoreError>, BatchError> {
    let e = |step: &'static str| step_err(path, step);
    let recommissions = matches!(ev.kind, EventKind::Maintenance | EventKind::Replacement);
    let recommissioned =
        recommissions && book.per_door().is_some() && book.recommission(tx, &ev.door_id)?;
    tx.prepare_cached(
        "INSERT INTO door_events (door_id, kind, at_ms, note, by, received_ms, recommissioned)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)",
    )
    .map_err(e("prepare"))?
    .execute(params![
        ev.door_id,
        ev.kind.as_str(),
        ev.at_ms,
        ev.note,
        ev.by,
        now,
        recommissioned
    ])
    .map_err(e("insert event"))?;
    let event_id = tx.last_insert_rowid();
    Ok(Ok(Reply::Event(EventRecord::stored(
        ev,
        event_id,
        now,
        recommissioned,
    ))))
}

fn kind_of(s: &str) -> rusqlite::Result<EventKind> {
    EventKind::ALL
        .into_iter()
        .find(|k| k.as_str() == s)
        .ok_or_else(|| {
            rusqlite::Error::FromSqlConversionFailure(
                2,
                rusqlite::types::Type::Text,
                format!("unknown event kind `{s}`").into(),
            )
        })
}

impl SqliteReads {
    /// A door's events, in time order.
    pub fn events(&self, door_id: &str) -> Result<Vec<EventRecord>, StoreError> {
        self.read(|c| {
            let mut st = c.prepare_cached(
                "SELECT event_id, door_id, kind, at_ms, note, by, received_ms, recommissioned
                 FROM door_events
                 WHERE door_id = ?1 ORDER BY at_ms, event_id",
            )?;
            let rows = st.query_map([door_id], |r| {
                let kind = kind_of(&r.get::<_, String>(2)?)?;
                Ok(EventRecord {
                    event_id: r.get(0)?,
                    door_id: r.get(1)?,
                    kind,
                    at: format_rfc3339_ms(r.get(3)?),
                    note: r.get(4)?,
                    by: r.get(5)?,
                    received_at: format_rfc3339_ms(r.get(6)?),
                    recommissioned: r.get(7)?,
                })
            })?;
            rows.collect()
        })
    }

    /// A door's stored state, if it has one.
    pub fn door_state(&self, door_id: &str) -> Result<Option<StoredState>, StoreError> {
        let row: Option<(String, Option<String>)> = self.read(|c| {
            c.prepare_cached("SELECT state, report FROM door_state WHERE door_id = ?1")?
                .query_row([door_id], |r| Ok((r.get(0)?, r.get(1)?)))
                .optional()
        })?;
        let Some((state, report)) = row else {
            return Ok(None);
        };
        StoredState::from_stored(&state, report.as_deref())
            .map(Some)
            .map_err(|message| StoreError::Corrupt {
                path: self.path.clone(),
                what: format!("door state {door_id}"),
                message,
            })
    }
}
