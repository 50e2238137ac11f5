//! The PostgreSQL history (`serve --db postgres://USER@HOST:PORT/DB`): the same
//! schema, migrations, writes and queries as the SQLite file, for several instances
//! on one database. One concern per file:
//! - [`target`]: the URL, its password (never in argv) and TLS (`sslmode`);
//! - [`schema`]: the migrations (`migrations/postgres/*.sql`) and the day partitions;
//! - `tx`: the writer's transaction and its prepared statements;
//! - `write`: one batch as one transaction, under the advisory locks of its doors;
//! - `alarms`, `prune`: alarm writes, and retention by dropping day partitions;
//! - `queries`: the read side ([`crate::store::Reads`] on a pool of clients);
//! - `tokens`: the token table for `doorwatch token`.
//!
//! The `postgres` client is synchronous (it runs its own small runtime per
//! connection), used like rusqlite: by the writer thread and the blocking pool. A
//! client is opened, and dropped, off any async runtime ([`PgConn`]), since its
//! runtime may be neither started nor dropped inside another.
//!
//! **Several instances**: a door's operations and events are written under the door's
//! advisory lock (`pg_advisory_xact_lock(hashtextextended(door_id, 0))`, taken in
//! door-id order at the start of the batch's transaction and held to its commit); the
//! writer's book is emptied after every batch, so a door's state is always read as
//! committed, under the lock. Idempotency on (`door_id`, `operation_id`) is the primary
//! key of the unpartitioned `operation_keys` (a unique constraint on the partitioned
//! `operations` would have to contain the partition key). `seq` comes from one
//! sequence: unique and, per door, increasing in commit order (it is drawn under the
//! door's lock); across doors and instances it is not in commit order.
//! [`crate::store::Store::last_seq`] counts this instance's commits only.

mod alarms;
pub mod cluster;
mod prune;
pub(crate) mod queries;
pub mod schema;
pub mod target;
pub(crate) mod tokens;
mod tx;
mod write;

pub use schema::PG_MIGRATIONS;
pub use target::{PgTarget, SslChoice, is_postgres_url};

use super::book::PerDoor;
use super::error::{StoreError, pg};
use super::reads::Reads;
use super::writer::Writer;

/// Runs `f` on a thread of its own (outside any async runtime) and waits for it.
pub(crate) fn off_runtime<T: Send>(f: impl FnOnce() -> T + Send) -> T {
    std::thread::scope(|s| match s.spawn(f).join() {
        Ok(v) => v,
        Err(panic) => std::panic::resume_unwind(panic),
    })
}

/// One client, opened and dropped off any async runtime.
pub(crate) struct PgConn {
    client: Option<postgres::Client>,
    db: String,
}

impl PgConn {
    /// Connects (on a thread of its own).
    pub(crate) fn connect(t: &PgTarget) -> Result<PgConn, StoreError> {
        let client = off_runtime(|| t.connect())?;
        Ok(PgConn {
            client: Some(client),
            db: t.shown().to_string(),
        })
    }

    /// The URL shown.
    pub(crate) fn db(&self) -> &str {
        &self.db
    }

    /// Runs `f` with the client (on the calling thread: a blocking-pool thread or a
    /// plain one).
    pub(crate) fn with<R>(
        &mut self,
        f: impl FnOnce(&mut postgres::Client) -> Result<R, StoreError>,
    ) -> Result<R, StoreError> {
        match self.client.as_mut() {
            Some(c) => f(c),
            None => Err(StoreError::WriterGone),
        }
    }

    /// Whether the connection is broken (then it is not kept).
    pub(crate) fn is_closed(&self) -> bool {
        self.client.as_ref().is_none_or(|c| c.is_closed())
    }
}

impl Drop for PgConn {
    fn drop(&mut self) {
        if let Some(c) = self.client.take() {
            off_runtime(move || drop(c));
        }
    }
}

/// Opens a PostgreSQL store: connects, migrates, makes the day partitions, and starts
/// the writer thread. Returns the writer and the read side.
pub(crate) fn open(
    t: &PgTarget,
    max_batch: usize,
    per_door: Option<PerDoor>,
    queue: usize,
) -> Result<(Writer, Box<dyn Reads>), StoreError> {
    let db = t.shown().to_string();
    let (mut w, last) = off_runtime(|| -> Result<_, StoreError> {
        let mut c = t.connect()?;
        schema::migrate(&mut c, &db)?;
        let last: i64 = c
            .query_one("SELECT COALESCE(max(seq), 0) FROM operations", &[])
            .map_err(pg(&db))?
            .get(0);
        let mut w = write::PgWriter::new(c, &db, per_door);
        w.ensure_partitions(crate::time::now_ms());
        Ok((w, last))
    })?;
    let writer = Writer::spawn(
        std::path::Path::new(&db),
        last,
        max_batch,
        queue,
        move |batch| w.write_batch(batch),
    )?;
    Ok((writer, Box::new(queries::PgReads::new(t.clone()))))
}
