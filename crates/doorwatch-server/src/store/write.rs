//! One group commit in SQLite: every queued operation of a batch in one `IMMEDIATE`
//! transaction — the operation row, its samples (`--keep-samples`) and the door's state
//! row — committed once. A retried operation (same ids, same fingerprint) is answered with
//! the stored copy; a different one under a stored id is a conflict. Any other failure
//! fails the whole batch: the transaction is dropped, so it is rolled back.

use super::codec::encode_strokes;
use super::error::{BatchError, StoreError};
use super::fingerprint::fingerprint;
use super::views::{Written, train_of};
use super::writer::WriteJob;
use crate::time::format_rfc3339_ms;
use doorwatch::diagnose::Verdict;
use rusqlite::{Connection, OptionalExtension, TransactionBehavior, params};
use std::path::Path;

/// The answer for each job of a batch (in order), and the newest `seq` written.
pub(crate) type BatchResult = (Vec<Result<Written, StoreError>>, Option<i64>);

fn finite(v: Option<f64>) -> Option<f64> {
    v.filter(|x| x.is_finite())
}

/// Writes `batch` in one transaction and commits it.
pub(crate) fn write_batch(
    conn: &mut Connection,
    path: &Path,
    batch: &[WriteJob],
    keep_samples: bool,
) -> Result<BatchResult, BatchError> {
    let e = |step: &'static str| {
        move |source| BatchError::Sqlite {
            path: path.to_path_buf(),
            step,
            source,
        }
    };
    let tx = conn
        .transaction_with_behavior(TransactionBehavior::Immediate)
        .map_err(e("begin"))?;
    let mut results = Vec::with_capacity(batch.len());
    let mut newest = None;
    let now = crate::time::now_ms();
    {
        let mut find = tx
            .prepare_cached(
                "SELECT seq, received_ms, fingerprint, diagnosis FROM operations
                 WHERE door_id = ?1 AND operation_id = ?2",
            )
            .map_err(e("prepare"))?;
        let mut insert = tx
            .prepare_cached(
                "INSERT INTO operations (door_id, operation_id, received_ms, source, profile_s,
                    label, verdict, class, reason, spe, t2, phi, spe_limit, t2_limit, phi_limit,
                    j_c, alpha_c, beta_c, j_o, alpha_o, beta_o, top_contributor, fingerprint,
                    diagnosis)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12, ?13, ?14, ?15,
                    ?16, ?17, ?18, ?19, ?20, ?21, ?22, ?23, ?24)",
            )
            .map_err(e("prepare"))?;
        let mut insert_samples = tx
            .prepare_cached(
                "INSERT INTO samples (seq, open_n, close_n, data) VALUES (?1, ?2, ?3, ?4)",
            )
            .map_err(e("prepare"))?;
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
            .map_err(e("prepare"))?;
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
                .map_err(e("find operation"))?;
            if let Some((seq, received_ms, stored_fp, diag)) = existing {
                if stored_fp != fp {
                    results.push(Err(StoreError::Conflict {
                        door_id: op.door_id.clone(),
                        operation_id: op.operation_id.clone(),
                        received_at: format_rfc3339_ms(received_ms),
                    }));
                    continue;
                }
                let diagnosis = serde_json::from_str(&diag).map_err(|err| BatchError::Corrupt {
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
            let json = serde_json::to_string(d).map_err(|err| BatchError::Corrupt {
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
                .map_err(e("insert operation"))?;
            let seq = tx.last_insert_rowid();
            if keep_samples {
                insert_samples
                    .execute(params![
                        seq,
                        op.strokes.open.len() as i64,
                        op.strokes.close.len() as i64,
                        encode_strokes(&op.strokes)
                    ])
                    .map_err(e("insert samples"))?;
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
            .map_err(e("update door"))?;
            newest = Some(seq);
            results.push(Ok(Written {
                seq,
                received_ms: now,
                duplicate: false,
                diagnosis: d.clone(),
            }));
        }
    }
    tx.commit().map_err(e("commit"))?;
    Ok((results, newest))
}
