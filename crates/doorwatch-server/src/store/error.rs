//! The store's errors: [`StoreError`] for callers, [`BatchError`] for a failed group
//! commit (one cause, shared by every operation of the batch).

use std::path::PathBuf;
use std::sync::Arc;

/// Errors of the history store.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    /// An SQLite error.
    #[error("database {path}: {source}")]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// The underlying error.
        source: rusqlite::Error,
    },
    /// A PostgreSQL error.
    #[error("database {db}: {}", chain(source))]
    Postgres {
        /// The database's URL (never with a password).
        db: String,
        /// The underlying error.
        source: postgres::Error,
    },
    /// The `--db` URL or its password cannot be used.
    #[error("database URL {url}: {message}")]
    DbUrl {
        /// The URL as given (a password in it is refused, never shown).
        url: String,
        /// What is wrong.
        message: String,
    },
    /// The database was written by a newer doorwatch.
    #[error(
        "database {path} has schema version {found}, newer than this doorwatch knows ({known}); upgrade doorwatch"
    )]
    TooNew {
        /// The database file.
        path: PathBuf,
        /// Its version.
        found: i64,
        /// The newest version this build knows.
        known: i64,
    },
    /// The journal could not be switched to WAL (e.g. a network file system).
    #[error("database {path}: journal mode is `{mode}`, WAL is required")]
    NotWal {
        /// The database file.
        path: PathBuf,
        /// The mode SQLite reported.
        mode: String,
    },
    /// A stored row could not be decoded.
    #[error("database {path}: stored row {what} is corrupt: {message}")]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// Which row.
        what: String,
        /// What is wrong.
        message: String,
    },
    /// The thing a write refers to does not exist.
    #[error("no {what}")]
    NotFound {
        /// What (e.g. `alarm 7`).
        what: String,
    },
    /// An alarm's state does not allow the action.
    #[error("alarm {alarm_id}: {message}")]
    Transition {
        /// The alarm.
        alarm_id: i64,
        /// Why.
        message: String,
    },
    /// The same `operation_id` is already stored for the door with different content.
    #[error(
        "operation `{operation_id}` of door `{door_id}` is already stored (received {received_at}) with different content; operation ids must be unique per door"
    )]
    Conflict {
        /// The door.
        door_id: String,
        /// The operation.
        operation_id: String,
        /// When the stored one was received.
        received_at: String,
    },
    /// The group commit holding this operation failed and was rolled back whole: nothing
    /// of it is stored. The same cause is shared by every operation of the batch.
    #[error("group commit of {operations} operation(s) rolled back: {cause}")]
    Batch {
        /// How many operations the failed transaction held.
        operations: usize,
        /// Why it failed.
        cause: Arc<BatchError>,
    },
    /// The writer thread could not be started.
    #[error("database {path}: cannot start the writer thread: {source}")]
    Spawn {
        /// The database file.
        path: PathBuf,
        /// The error of the operating system.
        source: std::io::Error,
    },
    /// The writer thread has stopped (the service is shutting down).
    #[error("the database writer has stopped")]
    WriterGone,
    /// A token's settings are invalid.
    #[error(transparent)]
    Auth(#[from] crate::auth::AuthError),
    /// A token of that name exists already.
    #[error("a token named `{name}` exists already (names are unique; revoked ones too)")]
    TokenExists {
        /// The name.
        name: String,
    },
    /// The writer's queue is full: nothing was stored; retry later.
    #[error("the database writer has {queue} writes waiting (its queue is full); retry later")]
    Busy {
        /// The queue's bound.
        queue: usize,
    },
}

/// Why a group-commit transaction failed.
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    /// SQLite refused a step of the transaction.
    #[error("database {path}: {step}: {source}")]
    Sqlite {
        /// The database file.
        path: PathBuf,
        /// The step that failed (`begin`, `insert operation`, `commit`, …).
        step: &'static str,
        /// The underlying error.
        source: rusqlite::Error,
    },
    /// PostgreSQL refused a step of the transaction.
    #[error("database {db}: {step}: {}", chain(source))]
    Postgres {
        /// The database's URL (never with a password).
        db: String,
        /// The step that failed.
        step: &'static str,
        /// The underlying error.
        source: postgres::Error,
    },
    /// A stored diagnosis (of an earlier copy of a retried operation) is unreadable, or
    /// a new one does not serialise.
    #[error("database {path}: stored row {what} is corrupt: {message}")]
    Corrupt {
        /// The database file.
        path: PathBuf,
        /// Which row (`door/operation`).
        what: String,
        /// What is wrong.
        message: String,
    },
}

/// Maps an SQLite error of `path` to a [`StoreError::Sqlite`].
pub(crate) fn sql(path: &std::path::Path) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
    move |source| StoreError::Sqlite {
        path: path.to_path_buf(),
        source,
    }
}

/// Maps a PostgreSQL error of `db` to a [`StoreError::Postgres`].
pub(crate) fn pg(db: &str) -> impl Fn(postgres::Error) -> StoreError + '_ {
    move |source| StoreError::Postgres {
        db: db.to_string(),
        source,
    }
}

/// A PostgreSQL error with its causes (its own text is only the kind: `db error`,
/// `error performing TLS handshake`).
pub(crate) fn chain(e: &postgres::Error) -> String {
    let mut out = e.to_string();
    let mut cause = std::error::Error::source(e);
    while let Some(c) = cause {
        out.push_str(": ");
        out.push_str(&c.to_string());
        cause = c.source();
    }
    out
}
