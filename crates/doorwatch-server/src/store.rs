//! The SQLite history: schema and migrations, the group-commit writer, the queries.
//!
//! One file, WAL journal, `synchronous=FULL`: a transaction is on disk (the WAL fsynced)
//! when `COMMIT` returns, so an operation acknowledged after its commit survives a crash
//! of the process (`kill -9`) and of the machine. A single writer thread owns the write
//! connection; requests queue on a channel and the writer takes every request waiting
//! at that moment into one transaction (group commit: one fsync for the whole batch),
//! then answers each request. Readers use a small pool of read-only connections, which
//! WAL lets run beside the writer.

use crate::time::format_rfc3339_ms;
use doorwatch::diagnose::{Diagnosis, OperationParams, Verdict};
use doorwatch::{Operation, Stroke, Strokes};
use rusqlite::{Connection, OpenFlags, OptionalExtension, TransactionBehavior, params};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;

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
    /// The writer thread has stopped (the service is shutting down).
    #[error("the database writer has stopped")]
    WriterGone,
}

/// The schema, one migration per version. Version `k` (1-based) is
/// `MIGRATIONS[k - 1]`; a database at version `v` gets every later migration, each in
/// its own transaction together with the update of `schema_version`.
pub const MIGRATIONS: &[&str] = &[r#"
CREATE TABLE operations (
    seq             INTEGER PRIMARY KEY AUTOINCREMENT,
    door_id         TEXT    NOT NULL,
    operation_id    TEXT    NOT NULL,
    received_ms     INTEGER NOT NULL,
    source          TEXT    NOT NULL,
    profile_s       REAL    NOT NULL,
    label           TEXT,
    verdict         TEXT    NOT NULL CHECK (verdict IN ('healthy', 'fault', 'undetermined')),
    class           TEXT    NOT NULL,
    reason          TEXT,
    spe             REAL,
    t2              REAL,
    phi             REAL,
    spe_limit       REAL,
    t2_limit        REAL,
    phi_limit       REAL,
    j_c             REAL,
    alpha_c         REAL,
    beta_c          REAL,
    j_o             REAL,
    alpha_o         REAL,
    beta_o          REAL,
    top_contributor TEXT,
    fingerprint     INTEGER NOT NULL,
    diagnosis       TEXT    NOT NULL,
    UNIQUE (door_id, operation_id)
);
CREATE INDEX operations_by_door ON operations (door_id, seq);
CREATE INDEX operations_by_time ON operations (received_ms);
CREATE INDEX operations_faults ON operations (seq) WHERE verdict = 'fault';
CREATE TABLE samples (
    seq     INTEGER PRIMARY KEY REFERENCES operations (seq) ON DELETE CASCADE,
    open_n  INTEGER NOT NULL,
    close_n INTEGER NOT NULL,
    data    BLOB    NOT NULL
);
CREATE TABLE doors (
    door_id          TEXT PRIMARY KEY,
    train            TEXT    NOT NULL,
    operations       INTEGER NOT NULL,
    healthy          INTEGER NOT NULL,
    fault            INTEGER NOT NULL,
    undetermined     INTEGER NOT NULL,
    last_seq         INTEGER NOT NULL,
    last_operation_id TEXT   NOT NULL,
    last_received_ms INTEGER NOT NULL,
    last_verdict     TEXT    NOT NULL,
    last_class       TEXT    NOT NULL
);
"#];

/// Where an operation came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Origin {
    /// `POST /api/v1/operations`.
    Http,
    /// An MQTT message.
    Mqtt,
}

impl Origin {
    fn as_str(self) -> &'static str {
        match self {
            Origin::Http => "http",
            Origin::Mqtt => "mqtt",
        }
    }
}

/// The train of a door id: the part before the first `-` (`T01-D3` → `T01`), or the
/// whole id when it has no `-`.
pub fn train_of(door_id: &str) -> &str {
    door_id.split_once('-').map_or(door_id, |(t, _)| t)
}

/// A 64-bit FNV-1a fingerprint of an operation's content (ids, profile, label, every
/// sample's bits): equal operations, equal fingerprints. Tells an idempotent retry from
/// a different operation that reuses an id.
pub fn fingerprint(op: &Operation) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(op.operation_id.as_bytes());
    eat(&[0xff]);
    eat(op.door_id.as_bytes());
    eat(&[0xff]);
    eat(&op.profile_s.to_bits().to_le_bytes());
    match &op.label {
        None => eat(&[0]),
        Some(l) => {
            eat(&[1]);
            eat(l.as_bytes());
            eat(&[0xff]);
        }
    }
    for s in [&op.strokes.open, &op.strokes.close] {
        eat(&(s.len() as u64).to_le_bytes());
        for col in [&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad] {
            for v in col {
                eat(&v.to_bits().to_le_bytes());
            }
        }
    }
    h
}

/// Encodes both strokes as little-endian `f64` columns (open: time, current, voltage,
/// angle; then close), the `samples.data` blob.
pub fn encode_strokes(s: &Strokes) -> Vec<u8> {
    let n = 4 * (s.open.len() + s.close.len());
    let mut out = Vec::with_capacity(8 * n);
    for st in [&s.open, &s.close] {
        for col in [&st.time_s, &st.current_a, &st.voltage_v, &st.angle_rad] {
            for v in col {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    out
}

/// Decodes a `samples.data` blob of `open_n` + `close_n` samples.
pub fn decode_strokes(open_n: usize, close_n: usize, data: &[u8]) -> Result<Strokes, String> {
    let want = 8 * 4 * (open_n + close_n);
    if data.len() != want {
        return Err(format!(
            "samples blob has {} bytes, {want} expected for {open_n} + {close_n} samples",
            data.len()
        ));
    }
    let mut vals = data
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes([c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]]));
    let mut col = |n: usize| -> Vec<f64> { vals.by_ref().take(n).collect() };
    let mut stroke = |n: usize| Stroke {
        time_s: col(n),
        current_a: col(n),
        voltage_v: col(n),
        angle_rad: col(n),
    };
    let open = stroke(open_n);
    let close = stroke(close_n);
    Ok(Strokes { open, close })
}

/// The six parameters by their Table 2 names.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[allow(non_snake_case)]
pub struct SixParams {
    /// Closing stroke inertia.
    pub J_c: f64,
    /// Closing stroke viscous friction.
    pub alpha_c: f64,
    /// Closing stroke Coulomb friction.
    pub beta_c: f64,
    /// Opening stroke inertia.
    pub J_o: f64,
    /// Opening stroke viscous friction.
    pub alpha_o: f64,
    /// Opening stroke Coulomb friction.
    pub beta_o: f64,
}

impl From<OperationParams> for SixParams {
    fn from(p: OperationParams) -> Self {
        let [a, b, c, d, e, f] = p.to_array();
        SixParams {
            J_c: a,
            alpha_c: b,
            beta_c: c,
            J_o: d,
            alpha_o: e,
            beta_o: f,
        }
    }
}

impl SixParams {
    /// The values in Table 2 order.
    pub fn to_array(&self) -> [f64; 6] {
        [
            self.J_c,
            self.alpha_c,
            self.beta_c,
            self.J_o,
            self.alpha_o,
            self.beta_o,
        ]
    }
}

/// The stored limits (`null` where the model gave a non-finite value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StoredLimits {
    /// SPE limit.
    pub spe: Option<f64>,
    /// T² limit.
    pub t2: Option<f64>,
    /// φ limit.
    pub phi: Option<f64>,
}

/// One stored diagnosis, as listed by `GET /api/v1/doors/{door_id}/operations` and
/// `GET /api/v1/alarms`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperationSummary {
    /// Insertion number, increasing over the whole database (a paging cursor).
    pub seq: i64,
    /// The door.
    pub door_id: String,
    /// The operation.
    pub operation_id: String,
    /// When the service accepted it, RFC 3339 UTC.
    pub received_at: String,
    /// `http` or `mqtt`.
    pub source: String,
    /// EDCU open/close time setting, s.
    pub profile_s: f64,
    /// The label the sender gave, if any (known condition, for evaluation).
    pub label: Option<String>,
    /// `healthy`, `fault` or `undetermined`.
    pub verdict: Verdict,
    /// `normal`, a fault class, or `unknown`.
    pub class: String,
    /// Remarks (why undetermined).
    pub reason: Option<String>,
    /// SPE (Q) statistic.
    pub spe: Option<f64>,
    /// Hotelling T².
    pub t2: Option<f64>,
    /// Combined index φ.
    pub phi: Option<f64>,
    /// The limits in force.
    pub limits: StoredLimits,
    /// The six estimated parameters (Table 2 names), if estimated.
    pub params: Option<SixParams>,
    /// The variable contributing most.
    pub top_contributor: Option<String>,
}

/// A door with its latest verdict and counts (`GET /api/v1/doors`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DoorSummary {
    /// The door, e.g. `T01-D3`.
    pub door_id: String,
    /// Its train, e.g. `T01`.
    pub train: String,
    /// The latest operation received.
    pub latest: LatestOperation,
    /// Counts of stored operations by verdict.
    pub counts: Counts,
}

/// The latest operation of a door.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LatestOperation {
    /// Insertion number.
    pub seq: i64,
    /// The operation.
    pub operation_id: String,
    /// When it was received, RFC 3339 UTC.
    pub received_at: String,
    /// Its verdict.
    pub verdict: Verdict,
    /// Its class.
    pub class: String,
}

/// Counts of operations by verdict.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counts {
    /// All stored operations.
    pub operations: i64,
    /// Healthy ones.
    pub healthy: i64,
    /// Faults.
    pub fault: i64,
    /// Undetermined ones.
    pub undetermined: i64,
}

/// A stored operation in full (`GET /api/v1/operations/{door_id}/{operation_id}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperationDetail {
    /// The summary fields.
    #[serde(flatten)]
    pub summary: OperationSummary,
    /// The whole diagnosis as the model produced it.
    pub diagnosis: Diagnosis,
    /// The raw samples, if the service keeps them (`--keep-samples`).
    pub samples: Option<Strokes>,
}

/// The result of writing one operation.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Insertion number (of the earlier copy, for a duplicate).
    pub seq: i64,
    /// When it was (first) received, ms since the epoch.
    pub received_ms: i64,
    /// True when this exact operation was already stored: nothing was written.
    pub duplicate: bool,
    /// The stored diagnosis (for a duplicate: the first one).
    pub diagnosis: Diagnosis,
}

/// Totals for `/health`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Totals {
    /// Stored operations.
    pub operations: i64,
    /// Doors seen.
    pub doors: i64,
    /// Operations stored with raw samples.
    pub with_samples: i64,
}

/// Which of a door's operations to list.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OpsQuery {
    /// Only operations received at or after this time, ms since the epoch.
    pub since_ms: Option<i64>,
    /// Only operations with `seq` greater than this (paging cursor).
    pub after_seq: Option<i64>,
    /// At most this many rows.
    pub limit: usize,
    /// True: the most recent `limit` rows (still listed oldest first); false: the first
    /// `limit` rows after the cursor.
    pub latest: bool,
}

struct WriteJob {
    op: Arc<Operation>,
    diagnosis: Diagnosis,
    origin: Origin,
    reply: tokio::sync::oneshot::Sender<Result<Written, StoreError>>,
}

/// The history store: a writer thread (group commit) and a pool of readers.
pub struct Store {
    path: PathBuf,
    jobs: Mutex<Option<mpsc::Sender<WriteJob>>>,
    writer: Mutex<Option<JoinHandle<()>>>,
    readers: Mutex<Vec<Connection>>,
    last_seq: Arc<AtomicI64>,
    commits: Arc<AtomicI64>,
}

fn sql(path: &Path) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
    move |source| StoreError::Sqlite {
        path: path.to_path_buf(),
        source,
    }
}

/// Opens (creating if needed) the database and brings its schema up to date.
fn open_writer(path: &Path) -> Result<Connection, StoreError> {
    let e = sql(path);
    let conn = Connection::open(path).map_err(&e)?;
    conn.busy_timeout(std::time::Duration::from_secs(10))
        .map_err(&e)?;
    let mode: String = conn
        .query_row("PRAGMA journal_mode=WAL", [], |r| r.get(0))
        .map_err(&e)?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(StoreError::NotWal {
            path: path.to_path_buf(),
            mode,
        });
    }
    conn.execute_batch("PRAGMA synchronous=FULL; PRAGMA foreign_keys=ON;")
        .map_err(&e)?;
    migrate(&conn, path)?;
    Ok(conn)
}

/// Applies the migrations the database lacks. Returns the version it is at.
pub fn migrate(conn: &Connection, path: &Path) -> Result<i64, StoreError> {
    let e = sql(path);
    conn.execute_batch("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)")
        .map_err(&e)?;
    let known = MIGRATIONS.len() as i64;
    loop {
        let tx = conn.unchecked_transaction().map_err(&e)?;
        let found: Option<i64> = tx
            .query_row("SELECT max(version) FROM schema_version", [], |r| r.get(0))
            .map_err(&e)?;
        let found = found.unwrap_or(0);
        if found > known {
            return Err(StoreError::TooNew {
                path: path.to_path_buf(),
                found,
                known,
            });
        }
        if found == known {
            return Ok(found);
        }
        tx.execute_batch(MIGRATIONS[found as usize]).map_err(&e)?;
        tx.execute("DELETE FROM schema_version", []).map_err(&e)?;
        tx.execute(
            "INSERT INTO schema_version (version) VALUES (?1)",
            [found + 1],
        )
        .map_err(&e)?;
        tx.commit().map_err(&e)?;
        tracing::info!(path = %path.display(), version = found + 1, "schema migrated");
    }
}

impl Store {
    /// Opens the database at `path` (created if missing), migrates it, and starts the
    /// writer thread. `keep_samples`: also store the raw samples of new operations.
    /// `max_batch`: the most operations one group commit takes.
    pub fn open(path: &Path, keep_samples: bool, max_batch: usize) -> Result<Store, StoreError> {
        let conn = open_writer(path)?;
        let last: i64 = conn
            .query_row("SELECT COALESCE(max(seq), 0) FROM operations", [], |r| {
                r.get(0)
            })
            .map_err(sql(path))?;
        let last_seq = Arc::new(AtomicI64::new(last));
        let commits = Arc::new(AtomicI64::new(0));
        let (tx, rx) = mpsc::channel::<WriteJob>();
        let writer = {
            let wpath = path.to_path_buf();
            let last_seq = last_seq.clone();
            let commits = commits.clone();
            std::thread::Builder::new()
                .name("doorwatch-db-writer".into())
                .spawn(move || {
                    writer_loop(
                        conn,
                        &wpath,
                        rx,
                        keep_samples,
                        max_batch.max(1),
                        &last_seq,
                        &commits,
                    )
                })
                .map_err(|err| StoreError::Sqlite {
                    path: path.to_path_buf(),
                    source: rusqlite::Error::ToSqlConversionFailure(Box::new(err)),
                })?
        };
        Ok(Store {
            path: path.to_path_buf(),
            jobs: Mutex::new(Some(tx)),
            writer: Mutex::new(Some(writer)),
            readers: Mutex::new(Vec::new()),
            last_seq,
            commits,
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The `seq` of the newest committed operation (0 when empty): changes exactly when
    /// something new is stored. The dashboard polls it.
    pub fn last_seq(&self) -> i64 {
        self.last_seq.load(Ordering::Acquire)
    }

    /// The number of group commits since the store was opened.
    pub fn commits(&self) -> i64 {
        self.commits.load(Ordering::Relaxed)
    }

    /// Queues one diagnosed operation for the writer. The receiver resolves after the
    /// transaction holding it has committed (or failed): only then may the sender be
    /// acknowledged.
    pub fn submit(
        &self,
        op: Arc<Operation>,
        diagnosis: Diagnosis,
        origin: Origin,
    ) -> tokio::sync::oneshot::Receiver<Result<Written, StoreError>> {
        let (reply, rx) = tokio::sync::oneshot::channel();
        let job = WriteJob {
            op,
            diagnosis,
            origin,
            reply,
        };
        let guard = self.jobs.lock().unwrap_or_else(|p| p.into_inner());
        match guard.as_ref() {
            Some(tx) => {
                if let Err(mpsc::SendError(job)) = tx.send(job) {
                    let _ = job.reply.send(Err(StoreError::WriterGone));
                }
            }
            None => {
                let _ = job.reply.send(Err(StoreError::WriterGone));
            }
        }
        rx
    }

    /// Stops accepting writes, lets the writer finish what is queued, and waits for it.
    pub fn close(&self) {
        self.jobs.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(h) = self.writer.lock().unwrap_or_else(|p| p.into_inner()).take() {
            let _ = h.join();
        }
    }

    fn read<R>(&self, f: impl FnOnce(&Connection) -> rusqlite::Result<R>) -> Result<R, StoreError> {
        let e = sql(&self.path);
        let conn = self.readers.lock().unwrap_or_else(|p| p.into_inner()).pop();
        let conn = match conn {
            Some(c) => c,
            None => {
                let c = Connection::open_with_flags(
                    &self.path,
                    OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
                )
                .map_err(&e)?;
                c.busy_timeout(std::time::Duration::from_secs(10))
                    .map_err(&e)?;
                c
            }
        };
        let out = f(&conn).map_err(&e);
        let mut pool = self.readers.lock().unwrap_or_else(|p| p.into_inner());
        if pool.len() < 8 {
            pool.push(conn);
        }
        out
    }

    /// Totals for `/health`.
    pub fn totals(&self) -> Result<Totals, StoreError> {
        self.read(|c| {
            let (doors, operations) = c.query_row(
                "SELECT count(*), COALESCE(sum(operations), 0) FROM doors",
                [],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )?;
            let with_samples = c.query_row("SELECT count(*) FROM samples", [], |r| r.get(0))?;
            Ok(Totals {
                operations,
                doors,
                with_samples,
            })
        })
    }

    /// Every door with its latest verdict and counts, by door id.
    pub fn doors(&self) -> Result<Vec<DoorSummary>, StoreError> {
        self.read(|c| {
            let mut st = c.prepare_cached(
                "SELECT door_id, train, operations, healthy, fault, undetermined, last_seq,
                        last_operation_id, last_received_ms, last_verdict, last_class
                 FROM doors ORDER BY door_id",
            )?;
            let rows = st.query_map([], |r| {
                Ok(DoorSummary {
                    door_id: r.get(0)?,
                    train: r.get(1)?,
                    counts: Counts {
                        operations: r.get(2)?,
                        healthy: r.get(3)?,
                        fault: r.get(4)?,
                        undetermined: r.get(5)?,
                    },
                    latest: LatestOperation {
                        seq: r.get(6)?,
                        operation_id: r.get(7)?,
                        received_at: format_rfc3339_ms(r.get(8)?),
                        verdict: verdict_of(&r.get::<_, String>(9)?, 9)?,
                        class: r.get(10)?,
                    },
                })
            })?;
            rows.collect()
        })
    }

    /// One door's summary, if it has operations.
    pub fn door(&self, door_id: &str) -> Result<Option<DoorSummary>, StoreError> {
        Ok(self.doors()?.into_iter().find(|d| d.door_id == door_id))
    }

    /// Whether the door has any stored operation.
    pub fn has_door(&self, door_id: &str) -> Result<bool, StoreError> {
        self.read(|c| {
            c.query_row("SELECT 1 FROM doors WHERE door_id = ?1", [door_id], |_| {
                Ok(())
            })
            .optional()
            .map(|o| o.is_some())
        })
    }

    /// A door's operations, oldest first (see [`OpsQuery`]).
    pub fn door_operations(
        &self,
        door_id: &str,
        q: OpsQuery,
    ) -> Result<Vec<OperationSummary>, StoreError> {
        let order = if q.latest { "DESC" } else { "ASC" };
        let text = format!(
            "SELECT {SUMMARY_COLUMNS} FROM operations o
             WHERE door_id = ?1 AND seq > ?2 AND received_ms >= ?3
             ORDER BY seq {order} LIMIT ?4"
        );
        let mut rows = self.read(|c| {
            let mut st = c.prepare_cached(&text)?;
            let rows = st.query_map(
                params![
                    door_id,
                    q.after_seq.unwrap_or(i64::MIN),
                    q.since_ms.unwrap_or(i64::MIN),
                    q.limit as i64
                ],
                summary_row,
            )?;
            rows.collect::<rusqlite::Result<Vec<_>>>()
        })?;
        if q.latest {
            rows.reverse();
        }
        Ok(rows)
    }

    /// Fault verdicts, newest first: at most `limit`, received at or after `since_ms`,
    /// of one door if `door_id` is given.
    pub fn alarms(
        &self,
        since_ms: Option<i64>,
        door_id: Option<&str>,
        limit: usize,
    ) -> Result<Vec<OperationSummary>, StoreError> {
        let text = format!(
            "SELECT {SUMMARY_COLUMNS} FROM operations o
             WHERE verdict = 'fault' AND received_ms >= ?1 AND (?2 IS NULL OR door_id = ?2)
             ORDER BY seq DESC LIMIT ?3"
        );
        self.read(|c| {
            let mut st = c.prepare_cached(&text)?;
            let rows = st.query_map(
                params![since_ms.unwrap_or(i64::MIN), door_id, limit as i64],
                summary_row,
            )?;
            rows.collect()
        })
    }

    /// One operation in full, or `None` if it is not stored.
    pub fn operation(
        &self,
        door_id: &str,
        operation_id: &str,
    ) -> Result<Option<OperationDetail>, StoreError> {
        let text = format!(
            "SELECT {SUMMARY_COLUMNS}, o.diagnosis, s.open_n, s.close_n, s.data
             FROM operations o LEFT JOIN samples s ON s.seq = o.seq
             WHERE o.door_id = ?1 AND o.operation_id = ?2"
        );
        let row = self.read(|c| {
            let mut st = c.prepare_cached(&text)?;
            st.query_row(params![door_id, operation_id], |r| {
                Ok((
                    summary_row(r)?,
                    r.get::<_, String>(23)?,
                    r.get::<_, Option<i64>>(24)?,
                    r.get::<_, Option<i64>>(25)?,
                    r.get::<_, Option<Vec<u8>>>(26)?,
                ))
            })
            .optional()
        })?;
        let Some((summary, diag, open_n, close_n, data)) = row else {
            return Ok(None);
        };
        let corrupt = |message: String| StoreError::Corrupt {
            path: self.path.clone(),
            what: format!("{door_id}/{operation_id}"),
            message,
        };
        let diagnosis: Diagnosis =
            serde_json::from_str(&diag).map_err(|e| corrupt(format!("diagnosis: {e}")))?;
        let samples = match (open_n, close_n, data) {
            (Some(o), Some(c), Some(d)) => {
                Some(decode_strokes(o.max(0) as usize, c.max(0) as usize, &d).map_err(corrupt)?)
            }
            _ => None,
        };
        Ok(Some(OperationDetail {
            summary,
            diagnosis,
            samples,
        }))
    }
}

impl Drop for Store {
    fn drop(&mut self) {
        self.close();
    }
}

const SUMMARY_COLUMNS: &str = "o.seq, o.door_id, o.operation_id, o.received_ms, o.source,
    o.profile_s, o.label, o.verdict, o.class, o.reason, o.spe, o.t2, o.phi,
    o.spe_limit, o.t2_limit, o.phi_limit,
    o.j_c, o.alpha_c, o.beta_c, o.j_o, o.alpha_o, o.beta_o, o.top_contributor";

fn verdict_of(s: &str, col: usize) -> rusqlite::Result<Verdict> {
    match s {
        "healthy" => Ok(Verdict::Healthy),
        "fault" => Ok(Verdict::Fault),
        "undetermined" => Ok(Verdict::Undetermined),
        other => Err(rusqlite::Error::FromSqlConversionFailure(
            col,
            rusqlite::types::Type::Text,
            format!("unknown verdict `{other}`").into(),
        )),
    }
}

fn summary_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<OperationSummary> {
    let p: [Option<f64>; 6] = [
        r.get(16)?,
        r.get(17)?,
        r.get(18)?,
        r.get(19)?,
        r.get(20)?,
        r.get(21)?,
    ];
    let params = match p {
        [Some(a), Some(b), Some(c), Some(d), Some(e), Some(f)] => Some(SixParams {
            J_c: a,
            alpha_c: b,
            beta_c: c,
            J_o: d,
            alpha_o: e,
            beta_o: f,
        }),
        _ => None,
    };
    Ok(OperationSummary {
        seq: r.get(0)?,
        door_id: r.get(1)?,
        operation_id: r.get(2)?,
        received_at: format_rfc3339_ms(r.get(3)?),
        source: r.get(4)?,
        profile_s: r.get(5)?,
        label: r.get(6)?,
        verdict: verdict_of(&r.get::<_, String>(7)?, 7)?,
        class: r.get(8)?,
        reason: r.get(9)?,
        spe: r.get(10)?,
        t2: r.get(11)?,
        phi: r.get(12)?,
        limits: StoredLimits {
            spe: r.get(13)?,
            t2: r.get(14)?,
            phi: r.get(15)?,
        },
        params,
        top_contributor: r.get(22)?,
    })
}

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// The writer thread: takes every job waiting, writes them in one transaction, commits,
/// then answers each. A failed transaction is rolled back whole and every job in it is
/// answered with the error (nothing acknowledged, nothing half-written).
fn writer_loop(
    mut conn: Connection,
    path: &Path,
    rx: mpsc::Receiver<WriteJob>,
    keep_samples: bool,
    max_batch: usize,
    last_seq: &AtomicI64,
    commits: &AtomicI64,
) {
    while let Ok(first) = rx.recv() {
        let mut batch = vec![first];
        while batch.len() < max_batch {
            match rx.try_recv() {
                Ok(j) => batch.push(j),
                Err(_) => break,
            }
        }
        match write_batch(&mut conn, path, &batch, keep_samples) {
            Ok((results, newest)) => {
                commits.fetch_add(1, Ordering::Relaxed);
                if let Some(seq) = newest {
                    last_seq.fetch_max(seq, Ordering::AcqRel);
                }
                tracing::debug!(batch = batch.len(), "group commit");
                for (job, res) in batch.into_iter().zip(results) {
                    let _ = job.reply.send(res);
                }
            }
            Err(e) => {
                tracing::error!(error = %e, batch = batch.len(), "transaction failed; batch rolled back");
                let msg = e.to_string();
                for job in batch {
                    let _ = job.reply.send(Err(StoreError::Sqlite {
                        path: path.to_path_buf(),
                        source: rusqlite::Error::ToSqlConversionFailure(msg.clone().into()),
                    }));
                }
            }
        }
    }
}

type BatchResult = (Vec<Result<Written, StoreError>>, Option<i64>);

fn write_batch(
    conn: &mut Connection,
    path: &Path,
    batch: &[WriteJob],
    keep_samples: bool,
) -> Result<BatchResult, StoreError> {
    let e = sql(path);
    let tx = conn
        .transaction_with_behavior(TransactionBehavior::Immediate)
        .map_err(&e)?;
    let mut results = Vec::with_capacity(batch.len());
    let mut newest = None;
    let now = crate::time::now_ms();
    {
        let mut find = tx
            .prepare_cached(
                "SELECT seq, received_ms, fingerprint, diagnosis FROM operations
                 WHERE door_id = ?1 AND operation_id = ?2",
            )
            .map_err(&e)?;
        let mut insert = tx
            .prepare_cached(
                "INSERT INTO operations (door_id, operation_id, received_ms, source, profile_s,
                    label, verdict, class, reason, spe, t2, phi, spe_limit, t2_limit, phi_limit,
                    j_c, alpha_c, beta_c, j_o, alpha_o, beta_o, top_contributor, fingerprint,
                    diagnosis)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15,
                    ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24)",
            )
            .map_err(&e)?;
        let mut insert_samples = tx
            .prepare_cached(
                "INSERT INTO samples (seq, open_n, close_n, data) VALUES (?1, ?2, ?3, ?4)",
            )
            .map_err(&e)?;
        let mut door = tx
            .prepare_cached(
                "INSERT INTO doors (door_id, train, operations, healthy, fault, undetermined,
                    last_seq, last_operation_id, last_received_ms, last_verdict, last_class)
                 VALUES (?1, ?2, 1, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)
                 ON CONFLICT (door_id) DO UPDATE SET
                    operations = operations + 1,
                    healthy = healthy + excluded.healthy,
                    fault = fault + excluded.fault,
                    undetermined = undetermined + excluded.undetermined,
                    last_seq = excluded.last_seq,
                    last_operation_id = excluded.last_operation_id,
                    last_received_ms = excluded.last_received_ms,
                    last_verdict = excluded.last_verdict,
                    last_class = excluded.last_class",
            )
            .map_err(&e)?;
        for job in batch {
            let op = &job.op;
            let fp = fingerprint(op) as i64;
            let existing = find
                .query_row(params![op.door_id, op.operation_id], |r| {
                    Ok((
                        r.get::<_, i64>(0)?,
                        r.get::<_, i64>(1)?,
                        r.get::<_, i64>(2)?,
                        r.get::<_, String>(3)?,
                    ))
                })
                .optional()
                .map_err(&e)?;
            if let Some((seq, received_ms, stored_fp, diag)) = existing {
                if stored_fp != fp {
                    results.push(Err(StoreError::Conflict {
                        door_id: op.door_id.clone(),
                        operation_id: op.operation_id.clone(),
                        received_at: format_rfc3339_ms(received_ms),
                    }));
                    continue;
                }
                let diagnosis = serde_json::from_str(&diag).map_err(|err| StoreError::Corrupt {
                    path: path.to_path_buf(),
                    what: format!("{}/{}", op.door_id, op.operation_id),
                    message: format!("diagnosis: {err}"),
                })?;
                results.push(Ok(Written {
                    seq,
                    received_ms,
                    duplicate: true,
                    diagnosis,
                }));
                continue;
            }
            let d = &job.diagnosis;
            let json = serde_json::to_string(d).map_err(|err| StoreError::Corrupt {
                path: path.to_path_buf(),
                what: format!("{}/{}", op.door_id, op.operation_id),
                message: format!("diagnosis does not serialise: {err}"),
            })?;
            let p = d
                .params
                .map(|p| p.to_array().map(Some))
                .unwrap_or([None; 6]);
            let p = p.map(finite);
            insert
                .execute(params![
                    op.door_id,
                    op.operation_id,
                    now,
                    job.origin.as_str(),
                    op.profile_s,
                    op.label,
                    d.verdict.as_str(),
                    d.class,
                    d.reason,
                    finite(d.spe),
                    finite(d.t2),
                    finite(d.phi),
                    finite(Some(d.limits.spe)),
                    finite(Some(d.limits.t2)),
                    finite(Some(d.limits.phi)),
                    p[0],
                    p[1],
                    p[2],
                    p[3],
                    p[4],
                    p[5],
                    d.top_contributor,
                    fp,
                    json,
                ])
                .map_err(&e)?;
            let seq = tx.last_insert_rowid();
            if keep_samples {
                insert_samples
                    .execute(params![
                        seq,
                        op.strokes.open.len() as i64,
                        op.strokes.close.len() as i64,
                        encode_strokes(&op.strokes)
                    ])
                    .map_err(&e)?;
            }
            let v = d.verdict;
            door.execute(params![
                op.door_id,
                train_of(&op.door_id),
                (v == Verdict::Healthy) as i64,
                (v == Verdict::Fault) as i64,
                (v == Verdict::Undetermined) as i64,
                seq,
                op.operation_id,
                now,
                v.as_str(),
                d.class,
            ])
            .map_err(&e)?;
            newest = Some(seq);
            results.push(Ok(Written {
                seq,
                received_ms: now,
                duplicate: false,
                diagnosis: d.clone(),
            }));
        }
    }
    tx.commit().map_err(&e)?;
    Ok((results, newest))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fake::FakeDiagnoser;
    use doorwatch::diagnose::Diagnoser;

    fn temp(name: &str) -> PathBuf {
        let p = std::env::temp_dir().join(format!("doorwatch-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).expect("temp dir");
        p.join("t.sqlite")
    }

    fn op(id: &str) -> Operation {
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

    #[test]
    fn samples_round_trip_and_a_bad_blob_is_refused() {
        let o = op("1");
        let blob = encode_strokes(&o.strokes);
        assert_eq!(decode_strokes(60, 60, &blob), Ok(o.strokes.clone()));
        assert!(decode_strokes(60, 59, &blob).is_err());
    }

    #[test]
    fn fingerprints_tell_content_apart() {
        let a = op("1");
        let mut b = a.clone();
        assert_eq!(fingerprint(&a), fingerprint(&b));
        b.strokes.close.current_a[3] = f64::from_bits(b.strokes.close.current_a[3].to_bits() + 1);
        assert_ne!(fingerprint(&a), fingerprint(&b));
        let mut c = a.clone();
        c.label = Some(String::new());
        assert_ne!(fingerprint(&a), fingerprint(&c));
    }

    #[test]
    fn migrations_are_idempotent_and_a_newer_file_is_refused() {
        let path = temp("migrate");
        drop(open_writer(&path).expect("create"));
        let c = open_writer(&path).expect("reopen");
        assert_eq!(migrate(&c, &path).expect("again"), MIGRATIONS.len() as i64);
        let n: i64 = c
            .query_row("SELECT count(*) FROM schema_version", [], |r| r.get(0))
            .expect("n");
        assert_eq!(n, 1);
        c.execute("UPDATE schema_version SET version = 99", [])
            .expect("bump");
        drop(c);
        match open_writer(&path) {
            Err(StoreError::TooNew { found: 99, .. }) => {}
            other => panic!("expected TooNew, got {:?}", other.err()),
        }
    }

    #[test]
    fn queued_writes_share_commits_and_each_is_answered_after_its_commit() {
        let path = temp("group");
        let store = Store::open(&path, true, 256).expect("open");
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
            .map(|(o, d)| store.submit(o, d, Origin::Http))
            .collect();
        let mut seqs = Vec::new();
        for rx in rxs {
            let w = rx.blocking_recv().expect("answered").expect("stored");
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
        let w = store
            .submit(Arc::new(o), d, Origin::Mqtt)
            .blocking_recv()
            .expect("answer")
            .expect("dup");
        assert!(w.duplicate);
        assert_eq!(w.seq, seqs[0]);
        assert_eq!(store.totals().expect("totals").operations, jobs);
    }
}
