//! Dead letters: messages refused for a reason other than the store, kept (bounded) so
//! that an operator sees what a device sent and why it was refused
//! (`GET /api/v1/rejected`). Written by the writer thread like everything else, so a
//! dead letter is acknowledged only after its commit.

use super::error::{BatchError, StoreError};
use super::reads::SqliteReads;
use super::views::Origin;
use super::write::step_err;
use super::writer::Reply;
use crate::logsafe::log_safe;
use crate::time::format_rfc3339_ms;
use rusqlite::{Transaction, params};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The most dead letters kept: writing one more deletes the oldest.
pub const MAX_REJECTED_ROWS: i64 = 10_000;

/// The most payload bytes kept of a dead letter.
pub const PAYLOAD_HEAD_BYTES: usize = 1024;

/// The most bytes kept of a dead letter's topic, door ids and message.
pub const TEXT_BYTES: usize = 1024;

/// A dead letter to store.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NewRejected {
    /// Where it came from.
    pub origin: Origin,
    /// The MQTT topic it arrived on.
    pub topic: Option<String>,
    /// The door id the topic names.
    pub topic_door: Option<String>,
    /// The payload's `door_id`, as given (if it could be read).
    pub door_id: Option<String>,
    /// Machine-readable reason (`bad_json`, `invalid`, `door_mismatch`, `conflict`, …).
    pub code: String,
    /// The reason, for people.
    pub message: String,
    /// The payload's size, bytes.
    pub payload_bytes: usize,
    /// Its first bytes (at most [`PAYLOAD_HEAD_BYTES`]).
    pub payload_head: Vec<u8>,
}

impl NewRejected {
    /// A dead letter of `payload`: every text escaped ([`log_safe`]) and bounded, the
    /// payload cut to its first [`PAYLOAD_HEAD_BYTES`].
    pub fn new(
        origin: Origin,
        topic: Option<&str>,
        topic_door: Option<&str>,
        door_id: Option<&str>,
        code: &str,
        message: &str,
        payload: &[u8],
    ) -> NewRejected {
        let text = |s: &str| bounded(&log_safe(s), TEXT_BYTES);
        NewRejected {
            origin,
            topic: topic.map(text),
            topic_door: topic_door.map(text),
            door_id: door_id.map(text),
            code: bounded(&log_safe(code), 64),
            message: text(message),
            payload_bytes: payload.len(),
            payload_head: payload[..payload.len().min(PAYLOAD_HEAD_BYTES)].to_vec(),
        }
    }
}

/// `s` cut to at most `max` bytes on a character boundary (`…` marks a cut).
fn bounded(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_string();
    }
    let mut end = max.saturating_sub(3);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &s[..end])
}

/// A stored dead letter (`GET /api/v1/rejected`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct RejectedRecord {
    /// Its number (increasing).
    pub rejected_id: i64,
    /// When it was refused, RFC 3339 UTC.
    pub received_at: String,
    /// `mqtt` (or `http`).
    pub origin: String,
    /// The MQTT topic, escaped.
    pub topic: Option<String>,
    /// The door id the topic names, escaped.
    pub topic_door: Option<String>,
    /// The payload's `door_id` as given, escaped (null when it could not be read).
    pub door_id: Option<String>,
    /// Machine-readable reason.
    pub code: String,
    /// The reason, for people.
    pub message: String,
    /// The payload's size, bytes.
    pub payload_bytes: i64,
    /// The payload's first bytes (at most 1 KiB) as text (invalid UTF-8 replaced).
    pub payload_head: String,
}

/// Stores `r` and deletes the dead letters beyond the newest [`MAX_REJECTED_ROWS`].
pub(crate) fn write_rejected(
    tx: &Transaction<'_>,
    path: &Path,
    r: &NewRejected,
    now: i64,
) -> Result<Result<Reply, StoreError>, BatchError> {
    let e = |step: &'static str| step_err(path, step);
    tx.prepare_cached(
        "INSERT INTO rejected (received_ms, origin, topic, topic_door, door_id, code, message,
                               payload_bytes, payload_head)
         VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
    )
    .map_err(e("prepare"))?
    .execute(params![
        now,
        r.origin.as_str(),
        r.topic,
        r.topic_door,
        r.door_id,
        r.code,
        r.message,
        i64::try_from(r.payload_bytes).unwrap_or(i64::MAX),
        r.payload_head,
    ])
    .map_err(e("insert rejected"))?;
    let id = tx.last_insert_rowid();
    tx.prepare_cached("DELETE FROM rejected WHERE rejected_id <= ?1")
        .map_err(e("prepare"))?
        .execute([id.saturating_sub(MAX_REJECTED_ROWS)])
        .map_err(e("trim rejected"))?;
    Ok(Ok(Reply::Rejected(id)))
}

impl SqliteReads {
    /// Dead letters, newest first: at most `limit`, and with `after`, only those listed
    /// after that one (older: `rejected_id < after`), for paging.
    pub fn rejected(
        &self,
        limit: usize,
        after: Option<i64>,
    ) -> Result<Vec<RejectedRecord>, StoreError> {
        self.read(|c| {
            let mut st = c.prepare_cached(
                "SELECT rejected_id, received_ms, origin, topic, topic_door, door_id, code,
                        message, payload_bytes, payload_head
                 FROM rejected WHERE rejected_id < ?1
                 ORDER BY rejected_id DESC LIMIT ?2",
            )?;
            let rows = st.query_map(
                params![
                    after.unwrap_or(i64::MAX),
                    i64::try_from(limit).unwrap_or(i64::MAX)
                ],
                |r| {
                    let head: Vec<u8> = r.get(9)?;
                    Ok(RejectedRecord {
                        rejected_id: r.get(0)?,
                        received_at: format_rfc3339_ms(r.get(1)?),
                        origin: r.get(2)?,
                        topic: r.get(3)?,
                        topic_door: r.get(4)?,
                        door_id: r.get(5)?,
                        code: r.get(6)?,
                        message: r.get(7)?,
                        payload_bytes: r.get(8)?,
                        payload_head: String::from_utf8_lossy(&head).into_owned(),
                    })
                },
            )?;
            rows.collect()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::Store;
    use crate::store::testutil::temp;

    #[test]
    fn dead_letters_are_escaped_bounded_and_listed_newest_first() {
        let path = temp("rejected");
        let store = Store::open(&path, false, 16, None).expect("open");
        let big = vec![b'x'; 5000];
        let r = NewRejected::new(
            Origin::Mqtt,
            Some("doorwatch/T01\nD1/operations"),
            Some("T01\nD1"),
            None,
            "bad_json",
            &"m".repeat(3000),
            &big,
        );
        assert_eq!(r.topic.as_deref(), Some("doorwatch/T01\\nD1/operations"));
        assert!(r.message.len() <= TEXT_BYTES, "{}", r.message.len());
        assert_eq!(r.payload_head.len(), PAYLOAD_HEAD_BYTES);
        assert_eq!(r.payload_bytes, 5000);
        for _ in 0..3 {
            let Reply::Rejected(_) = store
                .submit_rejected(r.clone())
                .blocking_recv()
                .expect("answer")
                .expect("stored")
            else {
                panic!("not a rejected reply")
            };
        }
        let all = store.rejected(10, None).expect("list");
        assert_eq!(all.len(), 3);
        assert!(all.windows(2).all(|w| w[0].rejected_id > w[1].rejected_id));
        assert_eq!(all[0].payload_head.len(), PAYLOAD_HEAD_BYTES);
        let page = store.rejected(10, Some(all[0].rejected_id)).expect("page");
        assert_eq!(page, all[1..].to_vec());
        assert_eq!(store.rejected(1, None).expect("one").len(), 1);
        assert_eq!(bounded("ééé", 5), "é…");
    }

    #[test]
    fn only_the_newest_dead_letters_are_kept() {
        let path = temp("rejected-bound");
        // A queue that holds every write at once (the default bound is 1024).
        let store = Store::open_bounded(&path, false, 256, None, 20_000).expect("open");
        let extra = 7;
        let total = MAX_REJECTED_ROWS + extra;
        let answers: Vec<_> = (0..total)
            .map(|k| {
                store.submit_rejected(NewRejected::new(
                    Origin::Mqtt,
                    Some("doorwatch/T01-D1/operations"),
                    Some("T01-D1"),
                    None,
                    "bad_json",
                    &format!("number {k}"),
                    b"{",
                ))
            })
            .collect();
        for a in answers {
            a.blocking_recv().expect("answer").expect("stored");
        }
        let c = rusqlite::Connection::open(&path).expect("reader");
        let (n, lo, hi): (i64, i64, i64) = c
            .query_row(
                "SELECT count(*), min(rejected_id), max(rejected_id) FROM rejected",
                [],
                |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
            )
            .expect("count");
        assert_eq!((n, lo, hi), (MAX_REJECTED_ROWS, extra + 1, total));
        let newest = store.rejected(1, None).expect("newest");
        assert_eq!(newest[0].message, format!("number {}", total - 1));
    }
}
