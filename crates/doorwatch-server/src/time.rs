//! Wall-clock timestamps: milliseconds since the Unix epoch, written and read as
//! RFC 3339 UTC (`2026-05-01T12:34:56.789Z`). Hand-rolled (Howard Hinnant's
//! days-from-civil algorithm) to keep the dependency set small.

use std::time::{SystemTime, UNIX_EPOCH};

/// Milliseconds since 1970-01-01T00:00:00Z, now.
pub fn now_ms() -> i64 {
    match SystemTime::now().duration_since(UNIX_EPOCH) {
        Ok(d) => d.as_millis() as i64,
        Err(e) => -(e.duration().as_millis() as i64),
    }
}

/// Days since 1970-01-01 of the proleptic Gregorian date `y-m-d`.
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The date `(y, m, d)` of a day count since 1970-01-01.
fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// Formats milliseconds since the epoch as RFC 3339 UTC with milliseconds.
pub fn format_rfc3339_ms(ms: i64) -> String {
    let days = ms.div_euclid(86_400_000);
    let rem = ms.rem_euclid(86_400_000);
    let (y, m, d) = civil_from_days(days);
    let (h, mi, s, frac) = (
        rem / 3_600_000,
        rem / 60_000 % 60,
        rem / 1000 % 60,
        rem % 1000,
    );
    format!("{y:04}-{m:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{frac:03}Z")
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
    let bad = |what: &str| {
        format!("`{s}`: {what}; expected RFC 3339 such as 2026-05-01T12:00:00Z, or Unix seconds")
    };
    let b = s.as_bytes();
    let num = |from: usize, len: usize| -> Result<i64, String> {
        let part = s.get(from..from + len).ok_or_else(|| bad("too short"))?;
        if !part.bytes().all(|c| c.is_ascii_digit()) {
            return Err(bad(&format!("`{part}` is not a number")));
        }
        part.parse::<i64>().map_err(|_| bad("bad number"))
    };
    if b.len() < 10 || b[4] != b'-' || b[7] != b'-' {
        return Err(bad("the date must be YYYY-MM-DD"));
    }
    let (y, mo, d) = (num(0, 4)?, num(5, 2)?, num(8, 2)?);
    if !(1..=12).contains(&mo) || d < 1 || d > days_in_month(y, mo) {
        return Err(bad("no such date"));
    }
    let mut ms = days_from_civil(y, mo, d) * 86_400_000;
    if b.len() == 10 {
        return Ok(ms);
    }
    if !matches!(b[10], b'T' | b't' | b' ') || b.len() < 19 || b[13] != b':' || b[16] != b':' {
        return Err(bad("the time must be THH:MM:SS"));
    }
    let (h, mi, sec) = (num(11, 2)?, num(14, 2)?, num(17, 2)?);
    if h > 23 || mi > 59 || sec > 60 {
        return Err(bad("no such time of day"));
    }
    ms += (h * 3600 + mi * 60 + sec) * 1000;
    let mut i = 19;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        if i == start {
            return Err(bad("a fraction needs digits"));
        }
        let digits = &s[start..i.min(start + 3)];
        let scale = 10_i64.pow(3 - digits.len() as u32);
        ms += digits.parse::<i64>().map_err(|_| bad("bad fraction"))? * scale;
    }
    match &s[i..] {
        "Z" | "z" => Ok(ms),
        off if off.len() == 6
            && (off.starts_with('+') || off.starts_with('-'))
            && off.as_bytes()[3] == b':' =>
        {
            let oh = num(i + 1, 2)?;
            let om = num(i + 4, 2)?;
            if oh > 23 || om > 59 {
                return Err(bad("bad UTC offset"));
            }
            let sign = if off.starts_with('+') { 1 } else { -1 };
            Ok(ms - sign * (oh * 3600 + om * 60) * 1000)
        }
        "" => Err(bad("the UTC offset is missing (add Z for UTC)")),
        _ => Err(bad("bad UTC offset")),
    }
}

fn days_in_month(y: i64, m: i64) -> i64 {
    match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        _ if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        _ => 28,
    }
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
