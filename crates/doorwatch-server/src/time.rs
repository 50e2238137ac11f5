//! Wall-clock timestamps: milliseconds since the Unix epoch, written and read as
//! RFC 3339 UTC (`2026-05-01T12:34:56.789Z`) with `jiff`.

use jiff::Timestamp;
use jiff::civil::Date;
use jiff::tz::Offset;
use std::time::{SystemTime, UNIX_EPOCH};

/// Milliseconds since 1970-01-01T00:00:00Z, now.
pub fn now_ms() -> i64 {
    match SystemTime::now().duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_millis() as i64,
        Err(e) => -(e.duration().as_millis() as i64),
    }
}

/// Formats milliseconds since the epoch as RFC 3339 UTC with milliseconds
/// (`2026-05-01T12:34:56.789Z`). Instants outside jiff's range (years −9999 to 9999)
/// are written as its first or last millisecond.
pub fn format_rfc3339_ms(ms: i64) -> String {
    let ts = Timestamp::from_millisecond(ms).unwrap_or(if ms < 0 {
        Timestamp::MIN
    } else {
        Timestamp::MAX
    });
    format!("{ts:.3}")
}

/// Parses a time given as RFC 3339 (`2026-05-01T12:00:00Z`, `…T12:00:00.5+02:00`; a
/// space may stand for the `T`; a bare date `2026-05-01` means its midnight UTC) or as
/// Unix seconds (`1777636800`, `1777636800.25`). Returns milliseconds since the epoch
/// (fractions below a millisecond are truncated).
pub fn parse_time_ms(s: &str) -> Result<i64, String> {
    let s = s.trim();
    if s.is_empty() {
        return Err("empty time".into());
    }
    if s.bytes()
        .all(|b| b.is_ascii_digit() || b == b'.' || b == b'-')
        && !s[1..].contains('-')
    {
        let secs: f64 = s
            .parse()
            .map_err(|_| format!("`{s}` is neither RFC 3339 nor Unix seconds"))?;
        if !secs.is_finite() || secs.abs() > 1e13 {
            return Err(format!("`{s}`: Unix seconds out of range"));
        }
        return Ok((secs * 1000.0).floor() as i64);
    }
    let bad = |what: &dyn std::fmt::Display| {
        format!("`{s}`: {what}; expected RFC 3339 such as 2026-05-01T12:00:00Z, or Unix seconds")
    };
    let ts = if s.len() == 10 {
        let date: Date = s.parse().map_err(|e| bad(&e))?;
        Offset::UTC
            .to_timestamp(date.to_datetime(jiff::civil::Time::midnight()))
            .map_err(|e| bad(&e))?
    } else {
        s.parse::<Timestamp>().map_err(|e| bad(&e))?
    };
    i64::try_from(ts.as_nanosecond().div_euclid(1_000_000)).map_err(|e| bad(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    // Reference values: Python `datetime(..., tzinfo=timezone.utc).timestamp()`.
    const KNOWN: [(&str, i64); 5] = [
        ("1970-01-01T00:00:00.000Z", 0),
        ("2000-02-29T23:59:59.999Z", 951_868_799_999),
        ("2026-05-01T12:34:56.789Z", 1_777_638_896_789),
        ("1969-12-31T23:59:59.000Z", -1000),
        ("2100-03-01T00:00:00.000Z", 4_107_542_400_000),
    ];

    #[test]
    fn formats_and_parses_known_instants() {
        for (text, ms) in KNOWN {
            assert_eq!(format_rfc3339_ms(ms), text);
            assert_eq!(parse_time_ms(text), Ok(ms), "{text}");
        }
    }

    #[test]
    fn round_trips_over_many_days() {
        for k in -400_000..400_000_i64 {
            let ms = k * 86_400_017 + 123;
            assert_eq!(parse_time_ms(&format_rfc3339_ms(ms)), Ok(ms));
        }
    }

    #[test]
    fn accepts_offsets_unix_seconds_and_dates() {
        assert_eq!(
            parse_time_ms("2026-05-01T14:34:56.789+02:00"),
            Ok(1_777_638_896_789)
        );
        assert_eq!(parse_time_ms("2026-05-01 12:34:56Z"), Ok(1_777_638_896_000));
        assert_eq!(parse_time_ms("1777638896.5"), Ok(1_777_638_896_500));
        assert_eq!(parse_time_ms("2026-05-01"), Ok(1_777_593_600_000));
    }

    #[test]
    fn truncates_below_a_millisecond_towards_the_past_and_takes_lower_case() {
        assert_eq!(parse_time_ms("1970-01-01T00:00:00.0019Z"), Ok(1));
        assert_eq!(parse_time_ms("1969-12-31T23:59:59.9999Z"), Ok(-1));
        assert_eq!(
            parse_time_ms("2026-05-01t12:34:56.789z"),
            Ok(1_777_638_896_789)
        );
        assert_eq!(
            parse_time_ms("2026-05-01T10:04:56.789-02:30"),
            Ok(1_777_638_896_789)
        );
    }

    #[test]
    fn rejects_nonsense_with_a_message() {
        for bad in [
            "",
            "yesterday",
            "2026-13-01T00:00:00Z",
            "2026-02-30",
            "2026-05-01T12:00:00",
            "2026-05-01T25:00:00Z",
            "2026-05-01T12:00:00.Z",
        ] {
            let e = parse_time_ms(bad).expect_err(bad);
            assert!(!e.is_empty());
        }
    }
}
