//! The writer's book of doors: every door's state ([`doorwatch::door::DoorState`]) and
//! active alarm, read from the database the first time the door is written in a run and
//! kept in memory after, and written back in the transaction that changed them. A
//! failed transaction is rolled back, and so is the book ([`DoorBook::forget`]): the
//! next batch reads the doors again from what is committed.
//!
//! The book knows no SQL: it reads and writes through [`BookDb`], implemented by the
//! SQLite transaction (here) and by the PostgreSQL one (`super::pg::write`).

use super::error::BatchError;
use super::views::StoredState;
use doorwatch::Operation;
use doorwatch::diagnose::{DoorModel, Scratch};
use doorwatch::door::{
    DoorReport, DoorState, Estimated, Fleet, HistoryConfig, Judged, Observation, STATE_VERSION,
};
use rusqlite::{OptionalExtension, Transaction, params};
use std::collections::{BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What judges operations with their door's state: the model and the history settings.
#[derive(Debug, Clone)]
pub struct PerDoor {
    /// The model (with its fleet calibration, if any).
    pub model: Arc<DoorModel>,
    /// The per-door settings.
    pub config: HistoryConfig,
}

impl PerDoor {
    /// The prepared model; fails when the model cannot carry door state.
    pub fn fleet(&self) -> Result<Fleet<'_>, doorwatch::door::DoorError> {
        Fleet::new(&self.model, self.config.clone())
    }
}

/// The rows the book reads and writes, in the batch's transaction.
pub(crate) trait BookDb {
    /// The door's stored state row: `(version, state JSON, report JSON)`.
    fn read_state(
        &self,
        path: &Path,
        door_id: &str,
    ) -> Result<Option<(i64, String, Option<String>)>, BatchError>;
    /// The door's newest alarm that is not closed.
    fn read_active_alarm(&self, path: &Path, door_id: &str) -> Result<Option<i64>, BatchError>;
    /// Inserts or replaces the door's state row.
    fn write_state(
        &self,
        path: &Path,
        door_id: &str,
        state: &str,
        report: Option<&str>,
        seq: i64,
    ) -> Result<(), BatchError>;
}

fn sqlite_err(path: &Path, step: &'static str) -> impl Fn(rusqlite::Error) -> BatchError {
    super::write::step_err(path, step)
}

impl BookDb for Transaction<'_> {
    fn read_state(
        &self,
        path: &Path,
        door_id: &str,
    ) -> Result<Option<(i64, String, Option<String>)>, BatchError> {
        self.query_row(
            "SELECT version, state, report FROM door_state WHERE door_id = ?1",
            [door_id],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .optional()
        .map_err(sqlite_err(path, "read door state"))
    }

    fn read_active_alarm(&self, path: &Path, door_id: &str) -> Result<Option<i64>, BatchError> {
        self.query_row(
            "SELECT max(alarm_id) FROM alarms WHERE door_id = ?1 AND state != 'closed'",
            [door_id],
            |r| r.get(0),
        )
        .map_err(sqlite_err(path, "find active alarm"))
    }

    fn write_state(
        &self,
        path: &Path,
        door_id: &str,
        state: &str,
        report: Option<&str>,
        seq: i64,
    ) -> Result<(), BatchError> {
        self.prepare_cached(
            "INSERT INTO door_state (door_id, version, state, report, updated_seq)
             VALUES (?1, ?2, ?3, ?4, ?5)
             ON CONFLICT (door_id) DO UPDATE SET version = excluded.version,
                state = excluded.state, report = excluded.report,
                updated_seq = excluded.updated_seq",
        )
        .map_err(sqlite_err(path, "prepare"))?
        .execute(params![
            door_id,
            i64::from(STATE_VERSION),
            state,
            report,
            seq
        ])
        .map_err(sqlite_err(path, "write door state"))?;
        Ok(())
    }
}

/// The doors the writer has seen in this run.
pub(crate) struct DoorBook {
    path: PathBuf,
    per_door: Option<PerDoor>,
    states: HashMap<String, StoredState>,
    dirty: BTreeSet<String>,
    active: HashMap<String, Option<i64>>,
    scratch: Scratch,
}

impl DoorBook {
    pub(crate) fn new(path: &Path, per_door: Option<PerDoor>) -> Self {
        DoorBook {
            path: path.to_path_buf(),
            per_door,
            states: HashMap::new(),
            dirty: BTreeSet::new(),
            active: HashMap::new(),
            scratch: Scratch::default(),
        }
    }

    fn corrupt(&self, what: String, message: String) -> BatchError {
        BatchError::Corrupt {
            path: self.path.clone(),
            what,
            message,
        }
    }

    /// The per-door judge, if the service has one.
    pub(crate) fn per_door(&self) -> Option<&PerDoor> {
        self.per_door.as_ref()
    }

    /// The door's state, read from the database (or new) the first time.
    pub(crate) fn state(
        &mut self,
        tx: &dyn BookDb,
        door_id: &str,
    ) -> Result<&mut StoredState, BatchError> {
        if !self.states.contains_key(door_id) {
            let row = tx.read_state(&self.path, door_id)?;
            let stored = match row {
                None => StoredState {
                    state: DoorState::new(door_id),
                    report: None,
                },
                Some((version, _, _)) if version != i64::from(STATE_VERSION) => {
                    // A state of another format: the door is commissioned again (its
                    // stored operations stay; see docs/service.md).
                    tracing::warn!(
                        door = %door_id.escape_debug(),
                        version,
                        "door state of another version: re-commissioning the door"
                    );
                    StoredState {
                        state: DoorState::new(door_id),
                        report: None,
                    }
                }
                Some((_, text, report)) => {
                    let state = DoorState::from_json(&text).map_err(|e| {
                        self.corrupt(format!("door state {door_id}"), e.to_string())
                    })?;
                    let report = match report {
                        Some(r) => Some(serde_json::from_str::<DoorReport>(&r).map_err(|e| {
                            self.corrupt(format!("door report {door_id}"), e.to_string())
                        })?),
                        None => None,
                    };
                    StoredState { state, report }
                }
            };
            self.states.insert(door_id.to_string(), stored);
        }
        self.states
            .get_mut(door_id)
            .ok_or_else(|| BatchError::Corrupt {
                path: self.path.clone(),
                what: format!("door state {door_id}"),
                message: "vanished from the writer's book".into(),
            })
    }

    /// Judges an estimated operation with its door's state (advancing the state unless
    /// the operation arrived late).
    pub(crate) fn judge(
        &mut self,
        tx: &dyn BookDb,
        fleet: &Fleet<'_>,
        op: &Operation,
        est: Estimated,
        obs: Observation,
    ) -> Result<Judged, BatchError> {
        let mut scratch = std::mem::take(&mut self.scratch);
        let out = self.state(tx, &op.door_id).map(|stored| {
            let j = fleet.judge(&mut stored.state, op, est, obs, &mut scratch);
            if !j.late {
                stored.report = Some(j.report.clone());
            }
            j
        });
        self.scratch = scratch;
        let j = out?;
        if !j.late {
            self.dirty.insert(op.door_id.clone());
        }
        Ok(j)
    }

    /// Starts a new commissioning of the door (after maintenance or a replacement).
    /// Returns false when the door had no operation yet (nothing to re-commission).
    pub(crate) fn recommission(
        &mut self,
        tx: &dyn BookDb,
        door_id: &str,
    ) -> Result<bool, BatchError> {
        let stored = self.state(tx, door_id)?;
        if stored.state.operations == 0 {
            return Ok(false);
        }
        stored.state.recommission();
        stored.report = None;
        self.dirty.insert(door_id.to_string());
        Ok(true)
    }

    /// The door's active (open or acknowledged) alarm.
    pub(crate) fn active_alarm(
        &mut self,
        tx: &dyn BookDb,
        door_id: &str,
    ) -> Result<Option<i64>, BatchError> {
        if let Some(a) = self.active.get(door_id) {
            return Ok(*a);
        }
        let a = tx.read_active_alarm(&self.path, door_id)?;
        self.active.insert(door_id.to_string(), a);
        Ok(a)
    }

    /// Records the door's active alarm (`None`: it has none).
    pub(crate) fn set_active(&mut self, door_id: &str, alarm: Option<i64>) {
        self.active.insert(door_id.to_string(), alarm);
    }

    /// Writes the states changed since the last flush (in the batch's transaction).
    pub(crate) fn flush(&mut self, tx: &dyn BookDb, seq: i64) -> Result<(), BatchError> {
        for door in std::mem::take(&mut self.dirty) {
            let Some(s) = self.states.get(&door) else {
                continue;
            };
            let report = match &s.report {
                Some(r) => Some(
                    serde_json::to_string(r)
                        .map_err(|e| self.corrupt(format!("door report {door}"), e.to_string()))?,
                ),
                None => None,
            };
            tx.write_state(
                &self.path,
                &door,
                &s.state.to_json(),
                report.as_deref(),
                seq,
            )?;
        }
        Ok(())
    }

    /// Forgets everything in memory (after a rolled-back transaction).
    pub(crate) fn forget(&mut self) {
        self.states.clear();
        self.dirty.clear();
        self.active.clear();
    }
}
