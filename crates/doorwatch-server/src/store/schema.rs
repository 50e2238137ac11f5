//! The schema: migrations as SQL files (`migrations/NNNN_name.sql`), opening the write
//! connection (WAL, `synchronous=FULL`) and bringing a database up to date.

use super::error::{StoreError, sql};
use rusqlite::Connection;
use std::path::Path;

/// The schema, one migration per version. Version `k` (1-based) is
/// `MIGRATIONS[k - 1]`; a database at version `v` gets every later migration, each in
/// its own transaction together with the update of `schema_version`.
pub const MIGRATIONS: &[&str] = &[
    include_str!("migrations/0001_init.sql"),
    include_str!("migrations/0002_door_state.sql"),
    include_str!("migrations/0003_tokens.sql"),
    include_str!("migrations/0004_rejected.sql"),
    include_str!("migrations/0005_samples_codec.sql"),
];

/// How long a connection waits for a lock before it gives up.
pub(crate) const BUSY_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(10);

/// Opens (creating if needed) the database and brings its schema up to date.
pub(crate) fn open_writer(path: &Path) -> Result<Connection, StoreError> {
    let e = sql(path);
    let conn = Connection::open(path).map_err(&e)?;
    conn.busy_timeout(BUSY_TIMEOUT).map_err(&e)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::testutil::temp;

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
    fn samples_kept_before_migration_5_still_read_as_codec_0() {
        use crate::store::codec::StoredSamples;
        let path = temp("migrate-codec");
        let c = Connection::open(&path).expect("create");
        c.execute_batch("CREATE TABLE schema_version (version INTEGER NOT NULL)")
            .expect("version table");
        for m in &MIGRATIONS[..4] {
            c.execute_batch(m).expect("old migration");
        }
        c.execute("INSERT INTO schema_version (version) VALUES (4)", [])
            .expect("v4");
        // A version-4 row: little-endian f64 columns, 32 bytes a sample (its operation's
        // row is beside the point).
        c.execute_batch("PRAGMA foreign_keys=OFF").expect("pragma");
        let s = crate::store::testutil::op("1").strokes;
        let mut raw = Vec::new();
        for st in [&s.open, &s.close] {
            for col in [&st.time_s, &st.current_a, &st.voltage_v, &st.angle_rad] {
                col.iter()
                    .for_each(|v| raw.extend_from_slice(&v.to_le_bytes()));
            }
        }
        c.execute(
            "INSERT INTO samples (seq, open_n, close_n, data) VALUES (1, ?1, ?2, ?3)",
            rusqlite::params![s.open.len() as i64, s.close.len() as i64, raw],
        )
        .expect("old samples");
        drop(c);
        let c = open_writer(&path).expect("migrate");
        let stored = c
            .query_row(
                "SELECT open_n, close_n, data, codec FROM samples WHERE seq = 1",
                [],
                |r| {
                    Ok(StoredSamples::from_columns(
                        r.get(0)?,
                        r.get(1)?,
                        r.get(2)?,
                        r.get(3)?,
                    ))
                },
            )
            .expect("read")
            .expect("samples");
        assert_eq!(stored.codec, 0);
        assert_eq!(stored.strokes().expect("decodes"), s);
    }
}
