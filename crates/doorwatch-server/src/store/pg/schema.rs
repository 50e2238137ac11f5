//! The PostgreSQL schema: the migrations (`migrations/postgres/NNNN_name.sql`, the same
//! version numbers as the SQLite file's), applied under an advisory lock so that
//! several instances starting at once migrate once, and the day partitions of
//! `operations` and `samples`.

use crate::store::error::{StoreError, pg};

/// The PostgreSQL schema, one migration per version (as [`crate::store::MIGRATIONS`]).
pub const PG_MIGRATIONS: &[&str] = &[
    include_str!("../migrations/postgres/0001_init.sql"),
    include_str!("../migrations/postgres/0002_door_state.sql"),
    include_str!("../migrations/postgres/0003_tokens.sql"),
    include_str!("../migrations/postgres/0004_rejected.sql"),
    include_str!("../migrations/postgres/0005_samples_codec.sql"),
];

/// The advisory lock key held while migrating (`doorwatch` in ASCII).
const MIGRATION_LOCK: i64 = 0x646f_6f72_7761_7463;

/// One UTC day, ms.
pub const DAY_MS: i64 = 86_400_000;

/// Day partitions made ahead of today.
pub const DAYS_AHEAD: i64 = 2;

/// Applies the migrations the database lacks; refuses a newer one. Returns the version.
pub fn migrate(c: &mut postgres::Client, db: &str) -> Result<i64, StoreError> {
    let e = pg(db);
    let known = PG_MIGRATIONS.len() as i64;
    loop {
        let mut tx = c.transaction().map_err(&e)?;
        tx.execute("SELECT pg_advisory_xact_lock($1)", &[&MIGRATION_LOCK])
            .map_err(&e)?;
        tx.batch_execute("CREATE TABLE IF NOT EXISTS schema_version (version BIGINT NOT NULL)")
            .map_err(&e)?;
        let found: Option<i64> = tx
            .query_one("SELECT max(version) FROM schema_version", &[])
            .map_err(&e)?
            .get(0);
        let found = found.unwrap_or(0);
        if found > known {
            return Err(StoreError::TooNew {
                path: db.into(),
                found,
                known,
            });
        }
        if found == known {
            tx.commit().map_err(&e)?;
            return Ok(found);
        }
        tx.batch_execute(PG_MIGRATIONS[found as usize])
            .map_err(&e)?;
        tx.execute("DELETE FROM schema_version", &[]).map_err(&e)?;
        tx.execute(
            "INSERT INTO schema_version (version) VALUES ($1)",
            &[&(found + 1)],
        )
        .map_err(&e)?;
        tx.commit().map_err(&e)?;
        tracing::info!(db = %db, version = found + 1, "schema migrated");
    }
}

/// The partition suffix of the UTC day holding `ms` (`p20261222`).
pub fn day_name(day: i64) -> String {
    match jiff::Timestamp::from_millisecond(day.saturating_mul(DAY_MS)) {
        Ok(t) => t.strftime("p%Y%m%d").to_string(),
        Err(_) => format!("d{day}"),
    }
}

/// The day number (days since the epoch) of a partition suffix, if it is one.
pub fn day_of(suffix: &str) -> Option<i64> {
    let digits = suffix.strip_prefix('p')?;
    if digits.len() != 8 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let date: jiff::civil::Date = format!("{}-{}-{}", &digits[..4], &digits[4..6], &digits[6..])
        .parse()
        .ok()?;
    let t = date.to_zoned(jiff::tz::TimeZone::UTC).ok()?.timestamp();
    Some(t.as_millisecond().div_euclid(DAY_MS))
}

/// Makes the day partitions of `operations` and `samples` from `first_day` to
/// `last_day` (days since the epoch) that are missing. Each in its own statement; one
/// that fails (another instance made it meanwhile, or the DEFAULT partition holds rows
/// of that day) is logged and left: its rows stay in the DEFAULT partition.
pub fn ensure_days(c: &mut postgres::Client, db: &str, first_day: i64, last_day: i64) {
    for day in first_day..=last_day {
        let (lo, hi) = (day * DAY_MS, (day + 1) * DAY_MS);
        let suffix = day_name(day);
        for table in ["operations", "samples"] {
            let text = format!(
                "CREATE TABLE IF NOT EXISTS {table}_{suffix} PARTITION OF {table}
                 FOR VALUES FROM ({lo}) TO ({hi})"
            );
            if let Err(err) = c.batch_execute(&text) {
                tracing::warn!(db = %db, table, day = %suffix, error = %err,
                    "day partition not made; its rows go to the DEFAULT partition");
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn day_names_round_trip() {
        let day = 1_766_361_600_000_i64 / DAY_MS; // 2025-12-22
        assert_eq!(day_name(day), "p20251222");
        assert_eq!(day_of("p20251222"), Some(day));
        assert_eq!(day_of("default"), None);
        assert_eq!(day_of("p2025122x"), None);
    }
}
