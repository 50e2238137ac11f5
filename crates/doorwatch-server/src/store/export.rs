//! The maintainers' answers as training data: the operations of closed alarms, labelled
//! with their finding, and healthy operations of the same doors
//! (`GET /api/v1/export/labelled`, `doorwatch export`). Training needs the raw samples:
//! an operation stored without them (the service runs without `--keep-samples`) is
//! counted in [`Labelled::without_samples`] and left out, never silently.

use super::codec::StoredSamples;
use super::error::{StoreError, sql};
use super::reads::SqliteReads;
use doorwatch::door::alarm::Finding;
use doorwatch::{Operation, Strokes};
use rusqlite::{Connection, OpenFlags, params};
use std::collections::BTreeSet;
use std::path::Path;

/// Which answers to export.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelledQuery {
    /// Only alarms closed at or after this time, ms since the epoch.
    pub since_ms: Option<i64>,
    /// Healthy operations of the door taken per exported alarm: its latest healthy
    /// ones before the alarm opened.
    pub healthy_per_alarm: usize,
    /// At most this many operations in all.
    pub limit: usize,
}

impl Default for LabelledQuery {
    fn default() -> Self {
        LabelledQuery {
            since_ms: None,
            healthy_per_alarm: 20,
            limit: 100_000,
        }
    }
}

/// An exported training set.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Labelled {
    /// The operations, labelled (ids `DOOR__OPERATION`, unique over the set).
    pub operations: Vec<Operation>,
    /// Closed alarms exported (`no_fault_found` ones are not).
    pub alarms: usize,
    /// Operations left out because they were stored without samples.
    pub without_samples: usize,
    /// Whether `limit` cut the set short.
    pub truncated: bool,
}

/// An operation of the labelled set as read (either backend).
pub(crate) struct Row {
    pub(crate) seq: i64,
    pub(crate) door_id: String,
    pub(crate) operation_id: String,
    pub(crate) profile_s: f64,
    pub(crate) started_ms: Option<i64>,
    pub(crate) ambient_c: Option<f64>,
    pub(crate) samples: Option<StoredSamples>,
}

const ROW: &str = "SELECT o.seq, o.door_id, o.operation_id, o.profile_s, o.started_ms, o.ambient_c,
    s.open_n, s.close_n, s.data, s.codec FROM operations o LEFT JOIN samples s ON s.seq = o.seq";

fn row(r: &rusqlite::Row<'_>) -> rusqlite::Result<Row> {
    let samples = StoredSamples::from_columns(r.get(6)?, r.get(7)?, r.get(8)?, r.get(9)?);
    Ok(Row {
        seq: r.get(0)?,
        door_id: r.get(1)?,
        operation_id: r.get(2)?,
        profile_s: r.get(3)?,
        started_ms: r.get(4)?,
        ambient_c: r.get(5)?,
        samples,
    })
}

/// Reads the labelled set from an open connection.
pub fn labelled_from(
    c: &Connection,
    path: &Path,
    q: &LabelledQuery,
) -> Result<Labelled, StoreError> {
    let e = sql(path);
    let mut alarms = c
        .prepare(
            "SELECT alarm_id, door_id, opened_seq, finding FROM alarms
             WHERE state = 'closed' AND finding IS NOT NULL AND closed_ms >= ?1
             ORDER BY alarm_id",
        )
        .map_err(&e)?;
    let closed: Vec<(i64, String, i64, String)> = alarms
        .query_map([q.since_ms.unwrap_or(i64::MIN)], |r| {
            Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
        })
        .map_err(&e)?
        .collect::<rusqlite::Result<_>>()
        .map_err(&e)?;
    let mut faults = c
        .prepare(&format!("{ROW} WHERE o.alarm_id = ?1 ORDER BY o.seq"))
        .map_err(&e)?;
    let mut healthy = c
        .prepare(&format!(
            "{ROW} WHERE o.door_id = ?1 AND o.verdict = 'healthy' AND o.seq < ?2
             ORDER BY o.seq DESC LIMIT ?3"
        ))
        .map_err(&e)?;
    let mut out = Labelled::default();
    let mut seen = BTreeSet::new();
    for (alarm_id, door_id, opened_seq, finding) in closed {
        let Some(label) = training_label(path, alarm_id, &finding)? else {
            continue;
        };
        out.alarms += 1;
        let mut rows: Vec<(Row, String)> = faults
            .query_map([alarm_id], row)
            .map_err(&e)?
            .map(|r| r.map(|r| (r, label.clone())))
            .collect::<rusqlite::Result<_>>()
            .map_err(&e)?;
        let n = i64::try_from(q.healthy_per_alarm).unwrap_or(i64::MAX);
        let normal: Vec<(Row, String)> = healthy
            .query_map(params![door_id, opened_seq, n], row)
            .map_err(&e)?
            .map(|r| r.map(|r| (r, doorwatch::diagnose::NORMAL.to_string())))
            .collect::<rusqlite::Result<_>>()
            .map_err(&e)?;
        rows.extend(normal);
        if take(&mut out, &mut seen, rows, q, path)? {
            return Ok(out);
        }
    }
    Ok(out)
}

/// Adds `rows` (each with its label) to `out`, each operation once (`seen`), counting
/// those without samples. True when `q.limit` cut the set short.
pub(crate) fn take(
    out: &mut Labelled,
    seen: &mut BTreeSet<i64>,
    rows: Vec<(Row, String)>,
    q: &LabelledQuery,
    path: &Path,
) -> Result<bool, StoreError> {
    for (r, label) in rows {
        if !seen.insert(r.seq) {
            continue;
        }
        let Some(samples) = r.samples else {
            out.without_samples += 1;
            continue;
        };
        if out.operations.len() >= q.limit {
            out.truncated = true;
            return Ok(true);
        }
        let strokes: Strokes = samples.strokes().map_err(|m| StoreError::Corrupt {
            path: path.to_path_buf(),
            what: format!("samples of {}/{}", r.door_id, r.operation_id),
            message: m,
        })?;
        out.operations.push(Operation {
            operation_id: format!("{}__{}", r.door_id, r.operation_id),
            door_id: r.door_id,
            profile_s: r.profile_s,
            label: Some(label),
            started_at: r
                .started_ms
                .and_then(|ms| jiff::Timestamp::from_millisecond(ms).ok()),
            ambient_c: r.ambient_c,
            strokes,
        });
    }
    Ok(false)
}

/// Opens a database file read-only (the service may be running); with its schema
/// version.
fn open_read_only(path: &Path) -> Result<(Connection, i64), StoreError> {
    let e = sql(path);
    if !path.is_file() {
        return Err(StoreError::NotFound {
            what: format!("database {}", path.display()),
        });
    }
    let c = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY).map_err(&e)?;
    c.busy_timeout(super::schema::BUSY_TIMEOUT).map_err(&e)?;
    let version: Option<i64> = c
        .query_row("SELECT max(version) FROM schema_version", [], |r| r.get(0))
        .map_err(&e)?;
    Ok((c, version.unwrap_or(0)))
}

/// Reads the labelled set from a database file (read-only; the service may be
/// running).
pub fn labelled(path: &Path, q: &LabelledQuery) -> Result<Labelled, StoreError> {
    let (c, version) = open_read_only(path)?;
    if version < 2 {
        return Ok(Labelled::default());
    }
    labelled_from(&c, path, q)
}

/// The training label of a closed alarm's stored `finding` (`None`: not exported, as
/// `no_fault_found`); a finding that does not parse is a corrupt history.
pub(crate) fn training_label(
    path: &Path,
    alarm_id: i64,
    finding: &str,
) -> Result<Option<String>, StoreError> {
    let finding = Finding::parse(finding).map_err(|m| StoreError::Corrupt {
        path: path.to_path_buf(),
        what: format!("alarm {alarm_id}"),
        message: m,
    })?;
    Ok(finding.training_label().map(str::to_string))
}

/// Reads the labelled set from the history `target` names: a SQLite file (read-only, as
/// [`labelled`]) or a PostgreSQL database (the same query on its tables).
pub fn labelled_at(target: &super::DbTarget, q: &LabelledQuery) -> Result<Labelled, StoreError> {
    use super::Reads as _;
    match target {
        super::DbTarget::Sqlite(path) => labelled(path, q),
        super::DbTarget::Postgres(t) => super::pg::queries::PgReads::new((**t).clone()).labelled(q),
    }
}

impl SqliteReads {
    /// The labelled set (see [`labelled_from`]).
    pub fn labelled(&self, q: &LabelledQuery) -> Result<Labelled, StoreError> {
        let path = self.path.clone();
        let mut out = None;
        self.read(|c| {
            out = Some(labelled_from(c, &path, q));
            Ok(())
        })?;
        out.unwrap_or_else(|| Ok(Labelled::default()))
    }
}

/// One stored operation as a calibration sees it: setting, ambient temperature and the
/// six parameters (Table 2 order).
pub type DoorRow = (f64, Option<f64>, [f64; 6]);

/// Every door's first `n` stored operations with parameters, in start order (receive
/// order when unknown), doors by id: the raw rows of [`door_series`], from a SQLite file
/// (read-only) or a PostgreSQL database.
pub fn door_rows_at(
    target: &super::DbTarget,
    n: usize,
) -> Result<Vec<(String, Vec<DoorRow>)>, StoreError> {
    match target {
        super::DbTarget::Sqlite(path) => door_rows(path, n),
        super::DbTarget::Postgres(t) => {
            super::pg::queries::PgReads::new((**t).clone()).door_rows(n)
        }
    }
}

/// Every door's first `n` stored operations with parameters, as the rows of a fleet
/// calibration: log ratios of the stored parameters to `model`'s reference at their
/// setting, with their ambient temperature (`doorwatch calibrate --db`). Needs no
/// samples: the stored parameters suffice.
pub fn door_series(
    target: &super::DbTarget,
    model: &doorwatch::diagnose::DoorModel,
    n: usize,
) -> Result<Vec<doorwatch::diagnose::DoorSeries>, StoreError> {
    Ok(door_rows_at(target, n)?
        .into_iter()
        .map(|(door_id, rows)| {
            let rows = rows
                .into_iter()
                .filter_map(|(profile, t, x)| {
                    let r = model.reference_params(profile);
                    let z: [f64; 6] = std::array::from_fn(|k| (x[k] / r[k]).ln());
                    z.iter().all(|v| v.is_finite()).then_some((t, z))
                })
                .collect();
            doorwatch::diagnose::DoorSeries { door_id, rows }
        })
        .collect())
}

/// [`door_rows_at`] of a SQLite file.
fn door_rows(path: &Path, n: usize) -> Result<Vec<(String, Vec<DoorRow>)>, StoreError> {
    let e = sql(path);
    let (c, version) = open_read_only(path)?;
    let order = if version >= 2 {
        "coalesce(started_ms, received_ms), seq"
    } else {
        "seq"
    };
    let ambient = if version >= 2 { "ambient_c" } else { "NULL" };
    let doors: Vec<String> = c
        .prepare("SELECT door_id FROM doors ORDER BY door_id")
        .map_err(&e)?
        .query_map([], |r| r.get(0))
        .map_err(&e)?
        .collect::<rusqlite::Result<_>>()
        .map_err(&e)?;
    let mut st = c
        .prepare(&format!(
            "SELECT profile_s, {ambient}, j_c, alpha_c, beta_c, j_o, alpha_o, beta_o
             FROM operations WHERE door_id = ?1 AND j_c IS NOT NULL
             ORDER BY {order} LIMIT ?2"
        ))
        .map_err(&e)?;
    let mut out = Vec::with_capacity(doors.len());
    for door_id in doors {
        let rows: Vec<DoorRow> = st
            .query_map(
                params![door_id, i64::try_from(n).unwrap_or(i64::MAX)],
                |r| {
                    Ok((
                        r.get(0)?,
                        r.get(1)?,
                        [
                            r.get(2)?,
                            r.get(3)?,
                            r.get(4)?,
                            r.get(5)?,
                            r.get(6)?,
                            r.get(7)?,
                        ],
                    ))
                },
            )
            .map_err(&e)?
            .collect::<rusqlite::Result<_>>()
            .map_err(&e)?;
        out.push((door_id, rows));
    }
    Ok(out)
}
