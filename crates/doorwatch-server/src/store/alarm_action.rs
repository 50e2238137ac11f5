//! A maintainer's action on an alarm, the part both backends share (`super::alarms`,
//! `super::pg::alarms`): whether there is such an alarm and whether its state allows the
//! action (the rules are [`doorwatch::door::alarm`]'s), the writer's book once the alarm
//! moved, and the answer. Reading, locking and updating the alarm's row is each
//! backend's.

use super::book::{BookDb, DoorBook};
use super::error::{BatchError, StoreError};
use super::views::AlarmRecord;
use super::writer::{JobResult, Reply};
use doorwatch::door::alarm::{AlarmAction, AlarmState};
use std::path::Path;

/// The alarm `alarm_id` as read (`None`: there is none) and the state `action` moves it
/// to; or the refusal: 404 ([`StoreError::NotFound`]) when there is no such alarm, 409
/// ([`StoreError::Transition`]) when its state does not allow the action.
pub(crate) fn transition(
    alarm_id: i64,
    alarm: Option<AlarmRecord>,
    action: &AlarmAction,
) -> Result<(AlarmRecord, AlarmState), StoreError> {
    let Some(alarm) = alarm else {
        return Err(StoreError::NotFound {
            what: format!("alarm {alarm_id}"),
        });
    };
    match action.apply(alarm.state) {
        Ok(to) => Ok((alarm, to)),
        Err(t) => Err(StoreError::Transition {
            alarm_id: alarm.alarm_id,
            message: t.to_string(),
        }),
    }
}

/// After `alarm` moved to `to`: when `to` is not active and `alarm` was its door's
/// active alarm, the book forgets it (the door's next fault opens a new one).
pub(crate) fn forget_if_inactive(
    db: &dyn BookDb,
    book: &mut DoorBook,
    alarm: &AlarmRecord,
    to: AlarmState,
) -> Result<(), BatchError> {
    if !to.is_active() && book.active_alarm(db, &alarm.door_id)? == Some(alarm.alarm_id) {
        book.set_active(&alarm.door_id, None);
    }
    Ok(())
}

/// The answer to the action on alarm `alarm_id`: the alarm as read again after the
/// change (`changed`); a row that vanished meanwhile is corrupt.
pub(crate) fn answer(path: &Path, alarm_id: i64, changed: Option<AlarmRecord>) -> JobResult {
    match changed {
        Some(a) => Ok(Ok(Reply::Alarm(Box::new(a)))),
        None => Err(BatchError::Corrupt {
            path: path.to_path_buf(),
            what: format!("alarm {alarm_id}"),
            message: "vanished while it was changed".into(),
        }),
    }
}
