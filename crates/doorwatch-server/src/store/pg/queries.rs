//! The PostgreSQL read side: [`Reads`] on a small pool of clients, answering with the
//! same [`crate::store::views`] types as the SQLite queries (`super::super::queries`).

use super::PgConn;
use super::alarms::{ALARM_COLUMNS, alarm_row};
use super::target::PgTarget;
use crate::store::codec::StoredSamples;
use crate::store::error::{StoreError, pg};
use crate::store::export::{Labelled, LabelledQuery, Row as LabelledRow, take};
use crate::store::reads::Reads;
use crate::store::rejected::RejectedRecord;
use crate::store::tokens::{COLUMNS as TOKEN_COLUMNS, TokenRecord, token_record};
use crate::store::views::{
    AlarmQuery, AlarmRecord, Counts, DoorSummary, EventRecord, LatestOperation, OperationDetail,
    OperationSummary, OpsQuery, SixParams, StoredLimits, StoredState, Totals, verdict_of,
};
use crate::time::format_rfc3339_ms;
use doorwatch::dataset::EventKind;
use doorwatch::door::DoorReport;
use doorwatch::door::alarm::AlarmState;
use postgres::Client;
use std::collections::BTreeSet;
use std::path::Path;
use std::sync::Mutex;

/// The most idle clients kept.
const POOL: usize = 8;

/// The read side of a PostgreSQL store.
pub(crate) struct PgReads {
    target: PgTarget,
    db: String,
    idle: Mutex<Vec<PgConn>>,
}

impl PgReads {
    pub(crate) fn new(target: PgTarget) -> Self {
        PgReads {
            db: target.shown().to_string(),
            target,
            idle: Mutex::new(Vec::new()),
        }
    }

    /// Every door's first `n` stored operations with parameters (see
    /// [`crate::store::export::door_rows_at`], whose SQLite twin this is).
    pub(crate) fn door_rows(
        &self,
        n: usize,
    ) -> Result<Vec<(String, Vec<crate::store::export::DoorRow>)>, StoreError> {
        let e = pg(&self.db);
        let limit = i64::try_from(n).unwrap_or(i64::MAX);
        self.read(|c| {
            let doors: Vec<String> = c
                .query("SELECT door_id FROM doors ORDER BY door_id", &[])
                .map_err(&e)?
                .iter()
                .map(|r| r.try_get(0))
                .collect::<Result<_, _>>()
                .map_err(&e)?;
            let st = c
                .prepare(
                    "SELECT profile_s, ambient_c, j_c, alpha_c, beta_c, j_o, alpha_o, beta_o
                     FROM operations WHERE door_id = $1 AND j_c IS NOT NULL
                     ORDER BY coalesce(started_ms, received_ms), seq LIMIT $2",
                )
                .map_err(&e)?;
            let mut out = Vec::with_capacity(doors.len());
            for door_id in doors {
                let rows = c
                    .query(&st, &[&door_id, &limit])
                    .map_err(&e)?
                    .iter()
                    .map(|r| -> Result<_, postgres::Error> {
                        let mut x = [0.0; 6];
                        for (k, v) in x.iter_mut().enumerate() {
                            *v = r.try_get(2 + k)?;
                        }
                        Ok((r.try_get(0)?, r.try_get(1)?, x))
                    })
                    .collect::<Result<_, _>>()
                    .map_err(&e)?;
                out.push((door_id, rows));
            }
            Ok(out)
        })
    }

    fn read<R>(
        &self,
        f: impl FnOnce(&mut Client) -> Result<R, StoreError>,
    ) -> Result<R, StoreError> {
        let idle = self.idle.lock().unwrap_or_else(|p| p.into_inner()).pop();
        let mut conn = match idle {
            Some(c) if !c.is_closed() => c,
            _ => PgConn::connect(&self.target)?,
        };
        let out = conn.with(f);
        if !conn.is_closed() {
            let mut pool = self.idle.lock().unwrap_or_else(|p| p.into_inner());
            if pool.len() < POOL {
                pool.push(conn);
            }
        }
        out
    }

    fn corrupt(&self, what: String) -> impl Fn(String) -> StoreError + '_ {
        move |message| StoreError::Corrupt {
            path: self.db.clone().into(),
            what: what.clone(),
            message,
        }
    }
}

const SUMMARY_COLUMNS: &str = "o.seq, o.door_id, o.operation_id, o.received_ms, o.source,
    o.profile_s, o.label, o.verdict, o.class, o.reason, o.spe, o.t2, o.phi,
    o.spe_limit, o.t2_limit, o.phi_limit,
    o.j_c, o.alpha_c, o.beta_c, o.j_o, o.alpha_o, o.beta_o, o.top_contributor,
    o.started_ms, o.late, o.alarm_id, o.door_report";

fn summary_row(r: &postgres::Row) -> Result<OperationSummary, String> {
    let g = |e: postgres::Error| e.to_string();
    let mut p = [None; 6];
    for (k, v) in p.iter_mut().enumerate() {
        *v = r.try_get::<_, Option<f64>>(16 + k).map_err(g)?;
    }
    let door: Option<String> = r.try_get(26).map_err(g)?;
    Ok(OperationSummary {
        seq: r.try_get(0).map_err(g)?,
        door_id: r.try_get(1).map_err(g)?,
        operation_id: r.try_get(2).map_err(g)?,
        received_at: format_rfc3339_ms(r.try_get(3).map_err(g)?),
        source: r.try_get(4).map_err(g)?,
        profile_s: r.try_get(5).map_err(g)?,
        label: r.try_get(6).map_err(g)?,
        verdict: verdict_of(r.try_get(7).map_err(g)?)?,
        class: r.try_get(8).map_err(g)?,
        reason: r.try_get(9).map_err(g)?,
        spe: r.try_get(10).map_err(g)?,
        t2: r.try_get(11).map_err(g)?,
        phi: r.try_get(12).map_err(g)?,
        limits: StoredLimits {
            spe: r.try_get(13).map_err(g)?,
            t2: r.try_get(14).map_err(g)?,
            phi: r.try_get(15).map_err(g)?,
        },
        params: SixParams::from_stored(p),
        top_contributor: r.try_get(22).map_err(g)?,
        started_at: r
            .try_get::<_, Option<i64>>(23)
            .map_err(g)?
            .map(format_rfc3339_ms),
        late: r.try_get(24).map_err(g)?,
        alarm_id: r.try_get(25).map_err(g)?,
        door: door
            .map(|t| serde_json::from_str::<DoorReport>(&t))
            .transpose()
            .map_err(|e| e.to_string())?,
    })
}

/// Every token, oldest first.
pub(crate) fn token_list(c: &mut Client, db: &str) -> Result<Vec<TokenRecord>, StoreError> {
    let rows = c
        .query(
            &format!("SELECT {TOKEN_COLUMNS} FROM tokens ORDER BY created_ms, token_id"),
            &[],
        )
        .map_err(pg(db))?;
    rows.iter().map(|r| token_of(db, r)).collect()
}

fn token_of(db: &str, r: &postgres::Row) -> Result<TokenRecord, StoreError> {
    let e = pg(db);
    token_record(
        Path::new(db),
        r.try_get(0).map_err(&e)?,
        r.try_get(1).map_err(&e)?,
        r.try_get(2).map_err(&e)?,
        r.try_get(3).map_err(&e)?,
        r.try_get(4).map_err(&e)?,
        r.try_get(5).map_err(&e)?,
    )
}

const LABELLED_ROW: &str = "SELECT o.seq, o.door_id, o.operation_id, o.profile_s, o.started_ms,
    o.ambient_c, s.open_n, s.close_n, s.data, s.codec
    FROM operations o LEFT JOIN samples s ON s.seq = o.seq AND s.received_ms = o.received_ms";

fn labelled_row(db: &str, r: &postgres::Row) -> Result<LabelledRow, StoreError> {
    let e = pg(db);
    let samples = StoredSamples::from_columns(
        r.try_get(6).map_err(&e)?,
        r.try_get(7).map_err(&e)?,
        r.try_get(8).map_err(&e)?,
        r.try_get(9).map_err(&e)?,
    );
    Ok(LabelledRow {
        seq: r.try_get(0).map_err(&e)?,
        door_id: r.try_get(1).map_err(&e)?,
        operation_id: r.try_get(2).map_err(&e)?,
        profile_s: r.try_get(3).map_err(&e)?,
        started_ms: r.try_get(4).map_err(&e)?,
        ambient_c: r.try_get(5).map_err(&e)?,
        samples,
    })
}

impl Reads for PgReads {
    fn totals(&self) -> Result<Totals, StoreError> {
        let e = pg(&self.db);
        self.read(|c| {
            let r = c
                .query_one(
                    "SELECT count(*), COALESCE(sum(operations), 0)::bigint,
                            (SELECT count(*) FROM samples) FROM doors",
                    &[],
                )
                .map_err(&e)?;
            Ok(Totals {
                doors: r.try_get(0).map_err(&e)?,
                operations: r.try_get(1).map_err(&e)?,
                with_samples: r.try_get(2).map_err(&e)?,
            })
        })
    }

    fn doors_page(
        &self,
        after: Option<&str>,
        limit: usize,
    ) -> Result<Vec<DoorSummary>, StoreError> {
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let e = pg(&self.db);
        let rows = self.read(|c| {
            c.query(
                "SELECT door_id, train, operations, healthy, fault, undetermined, last_seq,
                        last_operation_id, last_received_ms, last_verdict, last_class
                 FROM doors WHERE $1::text IS NULL OR door_id > $1 ORDER BY door_id LIMIT $2",
                &[&after, &limit],
            )
            .map_err(&e)
        })?;
        rows.iter()
            .map(|r| {
                let door_id: String = r.try_get(0).map_err(&e)?;
                let verdict: String = r.try_get(9).map_err(&e)?;
                Ok(DoorSummary {
                    train: r.try_get(1).map_err(&e)?,
                    counts: Counts {
                        operations: r.try_get(2).map_err(&e)?,
                        healthy: r.try_get(3).map_err(&e)?,
                        fault: r.try_get(4).map_err(&e)?,
                        undetermined: r.try_get(5).map_err(&e)?,
                    },
                    latest: LatestOperation {
                        seq: r.try_get(6).map_err(&e)?,
                        operation_id: r.try_get(7).map_err(&e)?,
                        received_at: format_rfc3339_ms(r.try_get(8).map_err(&e)?),
                        verdict: verdict_of(&verdict)
                            .map_err(self.corrupt(format!("door {door_id}")))?,
                        class: r.try_get(10).map_err(&e)?,
                    },
                    door_id,
                })
            })
            .collect()
    }

    fn has_door(&self, door_id: &str) -> Result<bool, StoreError> {
        let e = pg(&self.db);
        self.read(|c| {
            c.query_opt("SELECT 1 FROM doors WHERE door_id = $1", &[&door_id])
                .map(|r| r.is_some())
                .map_err(&e)
        })
    }

    fn door_operations(
        &self,
        door_id: &str,
        q: OpsQuery,
    ) -> Result<Vec<OperationSummary>, StoreError> {
        let e = pg(&self.db);
        let text = format!(
            "SELECT {SUMMARY_COLUMNS} FROM operations o
             WHERE door_id = $1 AND seq > $2 AND received_ms >= $3
             ORDER BY seq {} LIMIT $4",
            q.seq_order()
        );
        let limit = i64::try_from(q.limit).unwrap_or(i64::MAX);
        let rows = self.read(|c| {
            c.query(
                &text,
                &[
                    &door_id,
                    &q.after_seq.unwrap_or(i64::MIN),
                    &q.since_ms.unwrap_or(i64::MIN),
                    &limit,
                ],
            )
            .map_err(&e)
        })?;
        let out = rows
            .iter()
            .map(|r| summary_row(r).map_err(self.corrupt(format!("operations of {door_id}"))))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(q.oldest_first(out))
    }

    fn operation(
        &self,
        door_id: &str,
        operation_id: &str,
    ) -> Result<Option<OperationDetail>, StoreError> {
        let e = pg(&self.db);
        let text = format!(
            "SELECT {SUMMARY_COLUMNS}, o.diagnosis, s.open_n, s.close_n, s.data, s.codec
             FROM operation_keys k
             JOIN operations o ON o.seq = k.seq AND o.received_ms = k.received_ms
             LEFT JOIN samples s ON s.seq = o.seq AND s.received_ms = o.received_ms
             WHERE k.door_id = $1 AND k.operation_id = $2"
        );
        let Some(r) = self.read(|c| c.query_opt(&text, &[&door_id, &operation_id]).map_err(&e))?
        else {
            return Ok(None);
        };
        let corrupt = self.corrupt(format!("{door_id}/{operation_id}"));
        let summary = summary_row(&r).map_err(&corrupt)?;
        let diag: String = r.try_get(27).map_err(&e)?;
        let samples = StoredSamples::from_columns(
            r.try_get(28).map_err(&e)?,
            r.try_get(29).map_err(&e)?,
            r.try_get(30).map_err(&e)?,
            r.try_get(31).map_err(&e)?,
        );
        OperationDetail::from_stored(summary, &diag, samples)
            .map(Some)
            .map_err(corrupt)
    }

    fn latest_profile(&self, door_id: &str) -> Result<Option<f64>, StoreError> {
        let e = pg(&self.db);
        self.read(|c| {
            let r = c
                .query_opt(
                    "SELECT profile_s FROM operations WHERE door_id = $1
                     ORDER BY coalesce(started_ms, received_ms) DESC, seq DESC LIMIT 1",
                    &[&door_id],
                )
                .map_err(&e)?;
            r.map(|r| r.try_get(0)).transpose().map_err(&e)
        })
    }

    fn alarms(&self, q: &AlarmQuery) -> Result<Vec<AlarmRecord>, StoreError> {
        let text = format!(
            "SELECT {ALARM_COLUMNS} FROM alarms
             WHERE ($1::text IS NULL OR state = $1) AND ($2::text IS NULL OR door_id = $2)
               AND last_ms >= $3
             ORDER BY alarm_id DESC LIMIT $4"
        );
        let e = pg(&self.db);
        let limit = i64::try_from(q.limit).unwrap_or(i64::MAX);
        let rows = self.read(|c| {
            c.query(
                &text,
                &[
                    &q.state.map(AlarmState::as_str),
                    &q.door_id,
                    &q.since_ms.unwrap_or(i64::MIN),
                    &limit,
                ],
            )
            .map_err(&e)
        })?;
        rows.iter()
            .map(|r| alarm_row(r).map_err(self.corrupt("alarms".into())))
            .collect()
    }

    fn alarm(&self, alarm_id: i64) -> Result<Option<AlarmRecord>, StoreError> {
        let text = format!("SELECT {ALARM_COLUMNS} FROM alarms WHERE alarm_id = $1");
        let e = pg(&self.db);
        let r = self.read(|c| c.query_opt(&text, &[&alarm_id]).map_err(&e))?;
        r.map(|r| alarm_row(&r).map_err(self.corrupt(format!("alarm {alarm_id}"))))
            .transpose()
    }

    fn events(&self, door_id: &str) -> Result<Vec<EventRecord>, StoreError> {
        let e = pg(&self.db);
        let rows = self.read(|c| {
            c.query(
                "SELECT event_id, door_id, kind, at_ms, note, by, received_ms, recommissioned
                 FROM door_events WHERE door_id = $1 ORDER BY at_ms, event_id",
                &[&door_id],
            )
            .map_err(&e)
        })?;
        rows.iter()
            .map(|r| {
                let kind: String = r.try_get(2).map_err(&e)?;
                let kind = EventKind::ALL
                    .into_iter()
                    .find(|k| k.as_str() == kind)
                    .ok_or_else(|| {
                        self.corrupt(format!("events of {door_id}"))(format!(
                            "unknown event kind `{kind}`"
                        ))
                    })?;
                Ok(EventRecord {
                    event_id: r.try_get(0).map_err(&e)?,
                    door_id: r.try_get(1).map_err(&e)?,
                    kind,
                    at: format_rfc3339_ms(r.try_get(3).map_err(&e)?),
                    note: r.try_get(4).map_err(&e)?,
                    by: r.try_get(5).map_err(&e)?,
                    received_at: format_rfc3339_ms(r.try_get(6).map_err(&e)?),
                    recommissioned: r.try_get(7).map_err(&e)?,
                })
            })
            .collect()
    }

    fn door_state(&self, door_id: &str) -> Result<Option<StoredState>, StoreError> {
        let e = pg(&self.db);
        let row = self.read(|c| {
            c.query_opt(
                "SELECT state, report FROM door_state WHERE door_id = $1",
                &[&door_id],
            )
            .map_err(&e)
        })?;
        let Some(r) = row else {
            return Ok(None);
        };
        let state: &str = r.try_get(0).map_err(&e)?;
        let report: Option<&str> = r.try_get(1).map_err(&e)?;
        StoredState::from_stored(state, report)
            .map(Some)
            .map_err(self.corrupt(format!("door state {door_id}")))
    }

    fn rejected(
        &self,
        limit: usize,
        after: Option<i64>,
    ) -> Result<Vec<RejectedRecord>, StoreError> {
        let e = pg(&self.db);
        let limit = i64::try_from(limit).unwrap_or(i64::MAX);
        let rows = self.read(|c| {
            c.query(
                "SELECT rejected_id, received_ms, origin, topic, topic_door, door_id, code,
                        message, payload_bytes, payload_head
                 FROM rejected WHERE rejected_id < $1 ORDER BY rejected_id DESC LIMIT $2",
                &[&after.unwrap_or(i64::MAX), &limit],
            )
            .map_err(&e)
        })?;
        rows.iter()
            .map(|r| {
                let head: Vec<u8> = r.try_get(9).map_err(&e)?;
                Ok(RejectedRecord {
                    rejected_id: r.try_get(0).map_err(&e)?,
                    received_at: format_rfc3339_ms(r.try_get(1).map_err(&e)?),
                    origin: r.try_get(2).map_err(&e)?,
                    topic: r.try_get(3).map_err(&e)?,
                    topic_door: r.try_get(4).map_err(&e)?,
                    door_id: r.try_get(5).map_err(&e)?,
                    code: r.try_get(6).map_err(&e)?,
                    message: r.try_get(7).map_err(&e)?,
                    payload_bytes: r.try_get(8).map_err(&e)?,
                    payload_head: String::from_utf8_lossy(&head).into_owned(),
                })
            })
            .collect()
    }

    fn token(&self, token_id: &str) -> Result<Option<(TokenRecord, Vec<u8>)>, StoreError> {
        let e = pg(&self.db);
        let text = format!("SELECT {TOKEN_COLUMNS}, secret_hash FROM tokens WHERE token_id = $1");
        let row = self.read(|c| c.query_opt(&text, &[&token_id]).map_err(&e))?;
        match row {
            Some(r) => {
                let hash: Vec<u8> = r.try_get(6).map_err(&e)?;
                Ok(Some((token_of(&self.db, &r)?, hash)))
            }
            None => Ok(None),
        }
    }

    fn tokens(&self) -> Result<Vec<TokenRecord>, StoreError> {
        self.read(|c| token_list(c, &self.db))
    }

    fn labelled(&self, q: &LabelledQuery) -> Result<Labelled, StoreError> {
        let db = self.db.clone();
        self.read(|c| labelled_from(c, &db, q))
    }
}

/// The labelled set (see [`crate::store::export::labelled_from`], the SQLite twin).
fn labelled_from(c: &mut Client, db: &str, q: &LabelledQuery) -> Result<Labelled, StoreError> {
    let e = pg(db);
    let path = Path::new(db);
    let closed = c
        .query(
            "SELECT alarm_id, door_id, opened_seq, finding FROM alarms
             WHERE state = 'closed' AND finding IS NOT NULL AND closed_ms >= $1
             ORDER BY alarm_id",
            &[&q.since_ms.unwrap_or(i64::MIN)],
        )
        .map_err(&e)?;
    let faults = c
        .prepare(&format!(
            "{LABELLED_ROW} WHERE o.alarm_id = $1 ORDER BY o.seq"
        ))
        .map_err(&e)?;
    let healthy = c
        .prepare(&format!(
            "{LABELLED_ROW} WHERE o.door_id = $1 AND o.verdict = 'healthy' AND o.seq < $2
             ORDER BY o.seq DESC LIMIT $3"
        ))
        .map_err(&e)?;
    let mut out = Labelled::default();
    let mut seen = BTreeSet::new();
    let n = i64::try_from(q.healthy_per_alarm).unwrap_or(i64::MAX);
    for a in &closed {
        let alarm_id: i64 = a.try_get(0).map_err(&e)?;
        let door_id: String = a.try_get(1).map_err(&e)?;
        let opened_seq: i64 = a.try_get(2).map_err(&e)?;
        let finding: String = a.try_get(3).map_err(&e)?;
        let Some(label) = crate::store::export::training_label(path, alarm_id, &finding)? else {
            continue;
        };
        out.alarms += 1;
        let mut rows = Vec::new();
        for r in c.query(&faults, &[&alarm_id]).map_err(&e)? {
            rows.push((labelled_row(db, &r)?, label.clone()));
        }
        for r in c
            .query(&healthy, &[&door_id, &opened_seq, &n])
            .map_err(&e)?
        {
            rows.push((
                labelled_row(db, &r)?,
                doorwatch::diagnose::NORMAL.to_string(),
            ));
        }
        if take(&mut out, &mut seen, rows, q, path)? {
            return Ok(out);
        }
    }
    Ok(out)
}
