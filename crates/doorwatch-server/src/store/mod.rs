//! The history store: a SQLite file (the embedded default) or a PostgreSQL database
//! ([`pg`], `--db postgres://…`, for several instances on one database), behind one
//! interface: [`Store`]'s writes (the writer thread's batch function, one per backend)
//! and [`Reads`] (the queries, one implementation per backend).
//!
//! The SQLite history: one file, WAL journal, `synchronous=FULL`.
//!
//! A transaction is on disk (the WAL fsynced) when `COMMIT` returns, so an operation
//! acknowledged after its commit survives a crash of the process (`kill -9`) and of the
//! machine. A single writer thread owns the write connection and commits every request
//! waiting at that moment in one transaction (group commit: one fsync for the batch),
//! then answers each request. Readers use a small pool of read-only connections.
//!
//! One concern per file:
//! - [`schema`]: the migrations (`migrations/*.sql`) and opening the write connection;
//! - [`fingerprint`]: content fingerprints (retry or conflict);
//! - [`codec`]: the raw-samples blob;
//! - [`views`]: the rows handed out (serde types), backend-independent;
//! - `writer`: the writer thread and its group commit, which knows no SQL;
//! - `write`: one batch as one SQLite transaction (operation, samples, door summary);
//! - `operation_row`: what both backends store of a new operation (its judgement and
//!   the values of its rows), and the answers of its write;
//! - `book`: the writer's cache of door states and active alarms ([`PerDoor`] judges);
//! - `alarms`, `events`: alarm records and maintenance events (writes and reads);
//! - `alarm_action`: a maintainer's action on an alarm as both backends judge and
//!   answer it;
//! - [`rejected`]: dead letters (refused messages, bounded; writes and reads);
//! - [`export`]: closed alarms' operations as a labelled training set;
//! - [`tokens`]: API tokens (hashed secrets);
//! - [`prune`]: retention (old operations and samples, in bounded steps);
//! - `queries`: the read pool and the queries;
//! - [`error`]: [`StoreError`], and [`BatchError`] for a failed group commit;
//! - `reads`: the [`Reads`] trait (the queries) and its SQLite implementation;
//! - [`pg`]: the PostgreSQL backend (the same schema versions, writes and queries).
//!
//! [`Store`]'s public methods and [`Reads`] (reached through `Store`) are the whole
//! interface the service uses (submit, close, `last_seq`, `commits`, and the queries).

mod alarm_action;
mod alarms;
mod book;
pub mod codec;
pub mod error;
mod events;
pub mod export;
pub mod fingerprint;
mod operation_row;
pub mod pg;
pub mod prune;
mod queries;
mod reads;
pub mod rejected;
pub mod schema;
pub mod tokens;
pub mod views;
mod write;
mod writer;

pub use book::PerDoor;
pub use codec::{Codec, StoredSamples};
pub use error::{BatchError, StoreError};
pub use fingerprint::fingerprint;
pub use reads::Reads;
pub use rejected::{NewRejected, RejectedRecord};
pub use schema::{MIGRATIONS, migrate};
pub use tokens::{TokenRecord, Tokens};
pub use views::{
    AlarmQuery, AlarmRecord, AlarmSeverity, Change, Counts, DoorSummary, EventRecord,
    LatestOperation, NewEvent, OperationDetail, OperationSummary, OpsQuery, Origin, SixParams,
    StoredLimits, StoredState, Totals, Written, train_of,
};
pub use writer::{Answer, Judgement, Reply};

use doorwatch::Operation;
use doorwatch::door::alarm::AlarmAction;
use error::sql;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// The default bound of the writer's queue ([`Store::open`]).
pub const DEFAULT_WRITER_QUEUE: usize = 1024;

/// Where the history is: a SQLite file, or a PostgreSQL database.
#[derive(Debug, Clone)]
pub enum DbTarget {
    /// A SQLite file.
    Sqlite(PathBuf),
    /// A PostgreSQL database (`postgres://…`).
    Postgres(Box<pg::PgTarget>),
}

impl DbTarget {
    /// `db` as given to `--db`: a `postgres://`/`postgresql://` URL (its password from
    /// `password_file`, else `PGPASSWORD`), or else a SQLite file's path.
    pub fn parse(db: &Path, password_file: Option<&Path>) -> Result<DbTarget, StoreError> {
        match db.to_str() {
            Some(url) if pg::is_postgres_url(url) => Ok(DbTarget::Postgres(Box::new(
                pg::PgTarget::parse(url, password_file)?,
            ))),
            _ => {
                if password_file.is_some() {
                    return Err(StoreError::DbUrl {
                        url: db.display().to_string(),
                        message: "--db-password-file goes with a postgres:// URL".into(),
                    });
                }
                Ok(DbTarget::Sqlite(db.to_path_buf()))
            }
        }
    }

    /// As shown in messages: the file, or the URL (never with a password).
    pub fn shown(&self) -> String {
        match self {
            DbTarget::Sqlite(p) => p.display().to_string(),
            DbTarget::Postgres(t) => t.shown().to_string(),
        }
    }
}

/// The history store: a writer thread (group commit) and the read side.
pub struct Store {
    path: PathBuf,
    keep_samples: bool,
    writer: writer::Writer,
    reads: Box<dyn Reads>,
}

impl std::ops::Deref for Store {
    type Target = dyn Reads;

    /// The queries ([`Reads`]) of the backend.
    fn deref(&self) -> &Self::Target {
        &*self.reads
    }
}

impl Store {
    /// Opens the database at `path` (created if missing), migrates it, and starts the
    /// writer thread. `keep_samples`: also store the raw samples of new operations.
    /// `max_batch`: the most operations one group commit takes. `per_door`: the model
    /// that judges [`Judgement::Estimated`] operations with their door's state.
    pub fn open(
        path: &Path,
        keep_samples: bool,
        max_batch: usize,
        per_door: Option<PerDoor>,
    ) -> Result<Store, StoreError> {
        Self::open_bounded(
            path,
            keep_samples,
            max_batch,
            per_door,
            DEFAULT_WRITER_QUEUE,
        )
    }

    /// [`Store::open`] with at most `queue` writes waiting for the writer; one more is
    /// answered [`StoreError::Busy`] at once. `path` may be a `postgres://` URL
    /// ([`DbTarget::parse`]).
    pub fn open_bounded(
        path: &Path,
        keep_samples: bool,
        max_batch: usize,
        per_door: Option<PerDoor>,
        queue: usize,
    ) -> Result<Store, StoreError> {
        let target = DbTarget::parse(path, None)?;
        Self::open_target(&target, keep_samples, max_batch, per_door, queue)
    }

    /// Opens the history `target` names (see [`Store::open_bounded`]).
    pub fn open_target(
        target: &DbTarget,
        keep_samples: bool,
        max_batch: usize,
        per_door: Option<PerDoor>,
        queue: usize,
    ) -> Result<Store, StoreError> {
        let path = match target {
            DbTarget::Sqlite(p) => p.as_path(),
            DbTarget::Postgres(t) => {
                let (writer, reads) = pg::open(t, max_batch, per_door, queue)?;
                return Ok(Store {
                    path: PathBuf::from(t.shown()),
                    keep_samples,
                    writer,
                    reads,
                });
            }
        };
        let mut conn = schema::open_writer(path)?;
        let last: i64 = conn
            .query_row("SELECT COALESCE(max(seq), 0) FROM operations", [], |r| {
                r.get(0)
            })
            .map_err(sql(path))?;
        let wpath = path.to_path_buf();
        let mut doors = book::DoorBook::new(path, per_door);
        let writer = writer::Writer::spawn(path, last, max_batch, queue, move |batch| {
            write::write_batch(&mut conn, &wpath, batch, &mut doors)
        })?;
        Ok(Store {
            path: path.to_path_buf(),
            keep_samples,
            writer,
            reads: Box::new(reads::SqliteReads::new(path.to_path_buf())),
        })
    }

    /// The database file, or the PostgreSQL URL (never with a password).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Every door with its latest verdict and counts, by door id.
    pub fn doors(&self) -> Result<Vec<DoorSummary>, StoreError> {
        self.reads.doors_page(None, usize::MAX)
    }

    /// One door's summary, if it has operations.
    pub fn door(&self, door_id: &str) -> Result<Option<DoorSummary>, StoreError> {
        Ok(self
            .reads
            .doors_page(None, usize::MAX)?
            .into_iter()
            .find(|d| d.door_id == door_id))
    }

    /// The `seq` of the newest committed operation (0 when empty): changes exactly when
    /// something new is stored. The dashboard polls it.
    pub fn last_seq(&self) -> i64 {
        self.writer.last_seq()
    }

    /// The number of group commits since the store was opened.
    pub fn commits(&self) -> i64 {
        self.writer.commits()
    }

    /// Queues one operation for the writer, diagnosed or estimated
    /// ([`Judgement`]). The receiver resolves after the transaction holding it has
    /// committed (or failed): only then may the sender be acknowledged.
    /// With `--keep-samples` the samples are encoded here, on the caller's thread; a
    /// caller on an async runtime encodes them first with [`Store::samples_of`] and calls
    /// [`Store::submit_encoded`].
    pub fn submit(&self, op: Arc<Operation>, judgement: Judgement, origin: Origin) -> Answer {
        let samples = self.samples_of(&op);
        self.submit_encoded(op, judgement, origin, samples)
    }

    /// The samples this store keeps of `op`, encoded ([`StoredSamples::encode`], about a
    /// millisecond for 25,000 samples): `None` unless it keeps samples.
    pub fn samples_of(&self, op: &Operation) -> Option<StoredSamples> {
        self.keep_samples
            .then(|| StoredSamples::encode(&op.strokes))
    }

    /// [`Store::submit`] with the samples already encoded ([`Store::samples_of`]).
    pub fn submit_encoded(
        &self,
        op: Arc<Operation>,
        judgement: Judgement,
        origin: Origin,
        samples: Option<StoredSamples>,
    ) -> Answer {
        let work = writer::OperationWork {
            op,
            judgement: Some(Box::new(judgement)),
            origin,
            samples,
        };
        self.writer.submit(writer::Work::Operation(work))
    }

    /// Queues a maintenance event (ordered with the operations).
    pub fn submit_event(&self, event: NewEvent) -> Answer {
        self.writer.submit(writer::Work::Event(event))
    }

    /// Queues a maintainer's action on an alarm (ordered with the operations).
    pub fn submit_alarm(
        &self,
        alarm_id: i64,
        action: AlarmAction,
        note: Option<String>,
        by: Option<String>,
    ) -> Answer {
        let work = writer::AlarmWork {
            alarm_id,
            action,
            note,
            by,
        };
        self.writer.submit(writer::Work::Alarm(work))
    }

    /// Queues one retention step (ordered with the writes); answers [`Reply::Pruned`].
    pub fn submit_prune(&self, p: prune::Prune) -> Answer {
        self.writer.submit(writer::Work::Prune(p))
    }

    /// Queues a dead letter (a refused message; see [`rejected`]). The receiver resolves
    /// after its commit: only then may the message be acknowledged.
    pub fn submit_rejected(&self, r: NewRejected) -> Answer {
        self.writer.submit(writer::Work::Rejected(r))
    }

    /// Stops accepting writes, lets the writer finish what is queued, and waits for it.
    pub fn close(&self) {
        self.writer.close();
    }
}

impl Drop for Store {
    fn drop(&mut self) {
        self.close();
    }
}

/// Fixtures of the store's unit tests.
#[cfg(test)]
pub(crate) mod testutil {
    use doorwatch::{Operation, Stroke, Strokes};
    use std::path::PathBuf;

    pub(crate) fn temp(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("doorwatch-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        p.join("t.sqlite")
    }

    pub(crate) fn op(id: &str) -> Operation {
        let n = 60;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * 0.05).collect();
        let a: Vec<f64> = t.iter().map(|x| x * x * x + x).collect();
        let s = Stroke {
            time_s: t.clone(),
            current_a: t.iter().map(|x| 1.0 + x).collect(),
            voltage_v: vec![24.0; n],
            angle_rad: a,
        };
        let mut close = s.clone();
        close.angle_rad.iter_mut().for_each(|v| *v = -*v);
        Operation {
            operation_id: id.into(),
            door_id: "T01-D1".into(),
            profile_s: 3.0,
            label: None,
            started_at: None,
            ambient_c: None,
            strokes: Strokes { open: s, close },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testutil::{op, temp};
    use super::*;
    use crate::fake::FakeDiagnoser;
    use doorwatch::diagnose::Diagnoser;
    use rusqlite::Connection;

    #[test]
    fn queued_writes_share_commits_and_each_is_answered_after_its_commit() {
        let path = temp("group");
        let store = Store::open(&path, true, 256, None).expect("open");
        let f = FakeDiagnoser::default();
        let jobs = 80;
        // Build everything first, then queue it in a tight loop: the writer's first
        // commit cannot finish before the rest are queued.
        let prepared: Vec<_> = (0..jobs)
            .map(|k| {
                let o = op(&k.to_string());
                let d = f.diagnose(&o);
                (Arc::new(o), d)
            })
            .collect();
        let rxs: Vec<_> = prepared
            .into_iter()
            .map(|(o, d)| store.submit(o, Judgement::Done(d), Origin::Http))
            .collect();
        let mut seqs = Vec::new();
        for rx in rxs {
            let Reply::Operation(w) = rx.blocking_recv().expect("answered").expect("stored") else {
                panic!("not an operation reply")
            };
            assert!(!w.duplicate);
            // Answered ⇒ committed: visible to a fresh connection.
            let c = Connection::open(&path).expect("reader");
            let n: i64 = c
                .query_row(
                    "SELECT count(*) FROM operations WHERE seq = ?1",
                    [w.seq],
                    |r| r.get(0),
                )
                .expect("count");
            assert_eq!(n, 1);
            seqs.push(w.seq);
        }
        assert!(
            seqs.windows(2).all(|w| w[0] < w[1]),
            "stored in submission order"
        );
        let commits = store.commits();
        assert!(
            commits >= 1 && commits < jobs,
            "{commits} commits for {jobs} queued writes"
        );
        assert_eq!(store.last_seq(), *seqs.last().expect("seq"));
        // A duplicate in the same queue is answered with the first copy.
        let o = op("0");
        let d = f.diagnose(&o);
        let Reply::Operation(w) = store
            .submit(Arc::new(o), Judgement::Done(d), Origin::Mqtt)
            .blocking_recv()
            .expect("answer")
            .expect("dup")
        else {
            panic!("not an operation reply")
        };
        assert!(w.duplicate);
        assert_eq!(w.seq, seqs[0]);
        assert_eq!(store.totals().expect("totals").operations, jobs);
    }
}
