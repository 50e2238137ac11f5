//! The read side: a small pool of read-only connections (WAL lets them run beside the
//! writer) and the queries of the API and the dashboard, each answering with
//! [`super::views`] types.

use super::codec::StoredSamples;
use super::error::{StoreError, sql};
use super::reads::SqliteReads;
use super::schema::BUSY_TIMEOUT;
use super::views::{
    Counts, DoorSummary, LatestOperation, OperationDetail, OperationSummary, OpsQuery, SixParams,
    StoredLimits, Totals,
};
use crate::time::format_rfc3339_ms;
use doorwatch::diagnose::Verdict;
use rusqlite::{Connection, OpenFlags, OptionalExtension, params};
use std::sync::Mutex;

/// Idle read-only connections kept for reuse (at most [`POOL`]).
#[derive(Default)]
pub(crate) struct Readers(pub(super) Mutex<Vec<Connection>>);

/// The most idle read connections kept.
const POOL: usize = 8;

impl SqliteReads {
    pub(super) fn read<R>(
        &self,
        f: impl FnOnce(&Connection) -> rusqlite::Result<R>,
    ) -> Result<R, StoreError> {
        let e = sql(&self.path);
        let conn = self
            .readers
            .0
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .pop();
        let conn = match conn {
            Some(c) => c,
            None => {
                let c = Connection::open_with_flags(
                    &self.path,
                    OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
                )
                .map_err(&e)?;
                c.busy_timeout(BUSY_TIMEOUT).map_err(&e)?;
                c
            }
        };
        let out = f(&conn).map_err(&e);
        let mut pool = self.readers.0.lock().unwrap_or_else(|p| p.into_inner());
        if pool.len() < POOL {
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

    /// At most `limit` doors with ids after `after`, by door id (a paging cursor: pass
    /// the last id seen).
    pub fn doors_page(
        &self,
        after: Option<&str>,
        limit: usize,
    ) -> Result<Vec<DoorSummary>, StoreError> {
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        self.read(|c| {
            let mut st = c.prepare_cached(
                "SELECT door_id, train, operations, healthy, fault, undetermined, last_seq,
                        last_operation_id, last_received_ms, last_verdict, last_class
                 FROM doors WHERE ?1 IS NULL OR door_id > ?1 ORDER BY door_id LIMIT ?2",
            )?;
            let rows = st.query_map(params![after, limit], |r| {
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
        let text = format!(
            "SELECT {SUMMARY_COLUMNS} FROM operations o
             WHERE door_id = ?1 AND seq > ?2 AND received_ms >= ?3
             ORDER BY seq {} LIMIT ?4",
            q.seq_order()
        );
        let rows = self.read(|c| {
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
        Ok(q.oldest_first(rows))
    }

    /// One operation in full, or `None` if it is not stored.
    pub fn operation(
        &self,
        door_id: &str,
        operation_id: &str,
    ) -> Result<Option<OperationDetail>, StoreError> {
        let text = format!(
            "SELECT {SUMMARY_COLUMNS}, o.diagnosis, s.open_n, s.close_n, s.data, s.codec
             FROM operations o LEFT JOIN samples s ON s.seq = o.seq
             WHERE o.door_id = ?1 AND o.operation_id = ?2"
        );
        let row = self.read(|c| {
            let mut st = c.prepare_cached(&text)?;
            st.query_row(params![door_id, operation_id], |r| {
                Ok((
                    summary_row(r)?,
                    r.get::<_, String>(27)?,
                    r.get::<_, Option<i64>>(28)?,
                    r.get::<_, Option<i64>>(29)?,
                    r.get::<_, Option<Vec<u8>>>(30)?,
                    r.get::<_, Option<i64>>(31)?,
                ))
            })
            .optional()
        })?;
        let Some((summary, diag, open_n, close_n, data, codec)) = row else {
            return Ok(None);
        };
        let corrupt = |message: String| StoreError::Corrupt {
            path: self.path.clone(),
            what: format!("{door_id}/{operation_id}"),
            message,
        };
        let samples = StoredSamples::from_columns(open_n, close_n, data, codec);
        OperationDetail::from_stored(summary, &diag, samples)
            .map(Some)
            .map_err(corrupt)
    }
}

const SUMMARY_COLUMNS: &str = "o.seq, o.door_id, o.operation_id, o.received_ms, o.source,
    o.profile_s, o.label, o.verdict, o.class, o.reason, o.spe, o.t2, o.phi,
    o.spe_limit, o.t2_limit, o.phi_limit,
    o.j_c, o.alpha_c, o.beta_c, o.j_o, o.alpha_o, o.beta_o, o.top_contributor,
    o.started_ms, o.late, o.alarm_id, o.door_report";

/// The stored verdict in column `col` ([`super::views::verdict_of`]).
fn verdict_of(s: &str, col: usize) -> rusqlite::Result<Verdict> {
    super::views::verdict_of(s).map_err(|message| {
        rusqlite::Error::FromSqlConversionFailure(col, rusqlite::types::Type::Text, message.into())
    })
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
        params: SixParams::from_stored(p),
        top_contributor: r.get(22)?,
        started_at: r.get::<_, Option<i64>>(23)?.map(format_rfc3339_ms),
        late: r.get(24)?,
        alarm_id: r.get(25)?,
        door: match r.get::<_, Option<String>>(26)? {
            Some(t) => Some(serde_json::from_str(&t).map_err(|e| {
                rusqlite::Error::FromSqlConversionFailure(26, rusqlite::types::Type::Text, e.into())
            })?),
            None => None,
        },
    })
}

impl SqliteReads {
    /// The setting of the door's latest operation (by start time), if it has any.
    pub fn latest_profile(&self, door_id: &str) -> Result<Option<f64>, StoreError> {
        self.read(|c| {
            c.prepare_cached(
                "SELECT profile_s FROM operations WHERE door_id = ?1
                 ORDER BY coalesce(started_ms, received_ms) DESC, seq DESC LIMIT 1",
            )?
            .query_row([door_id], |r| r.get(0))
            .optional()
        })
    }
}
