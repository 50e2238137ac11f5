//! The read side of the history as one trait, [`Reads`], with two implementations:
//! [`SqliteReads`] (a pool of read-only connections to the file; its queries are in
//! `queries`, `alarms`, `events`, `rejected`, `tokens`, `export`) and
//! `super::pg::PgReads` (a pool of PostgreSQL clients). The write side is the writer
//! thread's batch function (`super::write::write_batch`, `super::pg::write`).
//! [`super::Store`] holds one `Box<dyn Reads>` and hands out its methods.

use super::error::StoreError;
use super::export::{Labelled, LabelledQuery};
use super::rejected::RejectedRecord;
use super::tokens::TokenRecord;
use super::views::{
    AlarmQuery, AlarmRecord, DoorSummary, EventRecord, OperationDetail, OperationSummary, OpsQuery,
    StoredState, Totals,
};
use std::path::PathBuf;

/// The queries of the API, the dashboard and the token lookup, on either backend.
pub trait Reads: Send + Sync {
    /// Totals for `/health`.
    fn totals(&self) -> Result<Totals, StoreError>;
    /// At most `limit` doors with ids after `after`, by door id.
    fn doors_page(&self, after: Option<&str>, limit: usize)
    -> Result<Vec<DoorSummary>, StoreError>;
    /// Whether the door has any stored operation.
    fn has_door(&self, door_id: &str) -> Result<bool, StoreError>;
    /// A door's operations, oldest first (see [`OpsQuery`]).
    fn door_operations(
        &self,
        door_id: &str,
        q: OpsQuery,
    ) -> Result<Vec<OperationSummary>, StoreError>;
    /// One operation in full, or `None` if it is not stored.
    fn operation(
        &self,
        door_id: &str,
        operation_id: &str,
    ) -> Result<Option<OperationDetail>, StoreError>;
    /// The setting of the door's latest operation (by start time), if it has any.
    fn latest_profile(&self, door_id: &str) -> Result<Option<f64>, StoreError>;
    /// Alarms, newest first (see [`AlarmQuery`]).
    fn alarms(&self, q: &AlarmQuery) -> Result<Vec<AlarmRecord>, StoreError>;
    /// One alarm.
    fn alarm(&self, alarm_id: i64) -> Result<Option<AlarmRecord>, StoreError>;
    /// A door's events, in time order.
    fn events(&self, door_id: &str) -> Result<Vec<EventRecord>, StoreError>;
    /// A door's stored state, if it has one.
    fn door_state(&self, door_id: &str) -> Result<Option<StoredState>, StoreError>;
    /// Dead letters, newest first (`after`: only those older than that id).
    fn rejected(&self, limit: usize, after: Option<i64>)
    -> Result<Vec<RejectedRecord>, StoreError>;
    /// The token with this id and the hash of its secret.
    #[allow(clippy::type_complexity)]
    fn token(&self, token_id: &str) -> Result<Option<(TokenRecord, Vec<u8>)>, StoreError>;
    /// Every token.
    fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError>;
    /// The labelled training set (see [`super::export`]).
    fn labelled(&self, q: &LabelledQuery) -> Result<Labelled, StoreError>;
}

/// The SQLite read side: the file and its pool of read-only connections.
pub(crate) struct SqliteReads {
    pub(super) path: PathBuf,
    pub(super) readers: super::queries::Readers,
}

impl SqliteReads {
    pub(crate) fn new(path: PathBuf) -> Self {
        SqliteReads {
            path,
            readers: Default::default(),
        }
    }
}

impl Reads for SqliteReads {
    fn totals(&self) -> Result<Totals, StoreError> {
        SqliteReads::totals(self)
    }
    fn doors_page(
        &self,
        after: Option<&str>,
        limit: usize,
    ) -> Result<Vec<DoorSummary>, StoreError> {
        SqliteReads::doors_page(self, after, limit)
    }
    fn has_door(&self, door_id: &str) -> Result<bool, StoreError> {
        SqliteReads::has_door(self, door_id)
    }
    fn door_operations(
        &self,
        door_id: &str,
        q: OpsQuery,
    ) -> Result<Vec<OperationSummary>, StoreError> {
        SqliteReads::door_operations(self, door_id, q)
    }
    fn operation(
        &self,
        door_id: &str,
        operation_id: &str,
    ) -> Result<Option<OperationDetail>, StoreError> {
        SqliteReads::operation(self, door_id, operation_id)
    }
    fn latest_profile(&self, door_id: &str) -> Result<Option<f64>, StoreError> {
        SqliteReads::latest_profile(self, door_id)
    }
    fn alarms(&self, q: &AlarmQuery) -> Result<Vec<AlarmRecord>, StoreError> {
        SqliteReads::alarms(self, q)
    }
    fn alarm(&self, alarm_id: i64) -> Result<Option<AlarmRecord>, StoreError> {
        SqliteReads::alarm(self, alarm_id)
    }
    fn events(&self, door_id: &str) -> Result<Vec<EventRecord>, StoreError> {
        SqliteReads::events(self, door_id)
    }
    fn door_state(&self, door_id: &str) -> Result<Option<StoredState>, StoreError> {
        SqliteReads::door_state(self, door_id)
    }
    fn rejected(
        &self,
        limit: usize,
        after: Option<i64>,
    ) -> Result<Vec<RejectedRecord>, StoreError> {
        SqliteReads::rejected(self, limit, after)
    }
    fn token(&self, token_id: &str) -> Result<Option<(TokenRecord, Vec<u8>)>, StoreError> {
        SqliteReads::token(self, token_id)
    }
    fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        SqliteReads::tokens(self)
    }
    fn labelled(&self, q: &LabelledQuery) -> Result<Labelled, StoreError> {
        SqliteReads::labelled(self, q)
    }
}
