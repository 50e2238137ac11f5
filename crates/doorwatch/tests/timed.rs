//! Format version 2: `started_at` and `ambient_c` through every reader and writer
//! (folder, JSON, JSON Lines, Parquet).

use doorwatch::dataset::*;
use std::path::PathBuf;

struct Tmp(PathBuf);

impl Tmp {
    fn new(name: &str) -> Self {
        let p = std::env::temp_dir().join(format!("doorwatch-timed-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&p);
        std::fs::create_dir_all(&p).unwrap_or_else(|e| panic!("{e}"));
        Self(p)
    }
    fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn stroke(sign: f64) -> Stroke {
    let n = Operation::MIN_SAMPLES;
    Stroke {
        time_s: (0..n).map(|k| k as f64 * 1e-3).collect(),
        current_a: (0..n)
            .map(|k| sign * (1.0 + 0.1 * (k % 5) as f64))
            .collect(),
        voltage_v: vec![24.0; n],
        angle_rad: (0..n).map(|k| sign * 0.01 * k as f64).collect(),
    }
}

fn ts(s: &str) -> jiff::Timestamp {
    s.parse().unwrap_or_else(|e| panic!("{e}"))
}

/// Operations with every combination of known and unknown time and temperature.
fn ops() -> Vec<Operation> {
    let times = [
        Some(ts("2026-01-05T07:31:12Z")),
        None,
        Some(ts("2026-01-05T08:31:12.123456789+01:00")),
        Some(ts("1999-12-31T23:59:59.5Z")),
    ];
    let temps = [Some(4.5), Some(-0.1), None, Some(35.25)];
    (0..4)
        .map(|k| Operation {
            operation_id: format!("op-{k}"),
            door_id: format!("D{}", k % 2),
            profile_s: 3.0,
            label: None,
            started_at: times[k],
            ambient_c: temps[k],
            strokes: Strokes {
                open: stroke(1.0),
                close: stroke(-1.0),
            },
        })
        .collect()
}

fn read(path: &std::path::Path) -> Vec<Operation> {
    Source::open(path, &ReadOptions::default())
        .and_then(|s| s.read_all(&ReadOptions::default()))
        .unwrap_or_else(|e| panic!("{e}"))
        .operations
}

#[test]
fn times_are_written_in_utc_and_read_back_as_the_same_instant() {
    assert_eq!(
        format_time(ts("2026-01-05T08:31:12+01:00")),
        "2026-01-05T07:31:12Z"
    );
    assert_eq!(
        format_time(ts("2026-01-05T07:31:12.250Z")),
        "2026-01-05T07:31:12.25Z"
    );
    let t = ts("2026-01-05T08:31:12.123456789+01:00");
    assert_eq!(format_time(t), "2026-01-05T07:31:12.123456789Z");
    assert_eq!(parse_time(&format_time(t)), Ok(t));
    let e = parse_time("2026-01-05").err().unwrap_or_default();
    assert!(e.contains("such as 2026-01-05T07:31:12Z"), "{e}");
}

#[test]
fn folder_round_trip_keeps_the_fields() {
    let t = Tmp::new("folder");
    let dir = t.join("ds");
    let mut w = DatasetWriter::create(&dir).unwrap_or_else(|e| panic!("{e}"));
    for o in ops() {
        w.write_operation(&o, None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let m = std::fs::read_to_string(dir.join("manifest.csv")).unwrap_or_default();
    let lines: Vec<&str> = m.lines().collect();
    assert_eq!(lines.len(), 9);
    assert!(lines[0].ends_with(",file,started_at,ambient_c"), "{m}");
    assert!(lines[3].ends_with("_open.csv,,-0.1"), "{m}");
    assert!(
        lines[5].ends_with("_open.csv,2026-01-05T07:31:12.123456789Z,"),
        "{m}"
    );
    assert_eq!(read(&dir), ops());
    // Only temperatures: only the `ambient_c` column.
    let dir = t.join("ds2");
    let mut w = DatasetWriter::create(&dir).unwrap_or_else(|e| panic!("{e}"));
    let mut only = ops();
    for o in &mut only {
        o.started_at = None;
        w.write_operation(o, None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let m = std::fs::read_to_string(dir.join("manifest.csv")).unwrap_or_default();
    assert!(m.starts_with("operation_id,door_id,direction,profile_s,label,file,ambient_c\n"));
    assert_eq!(read(&dir), only);
    // A non-finite temperature is refused by the writers.
    let mut bad = ops().remove(0);
    bad.ambient_c = Some(f64::NAN);
    let e = w_err(&t, &bad);
    assert!(e.contains("`ambient_c` is NaN"), "{e}");
}

fn w_err(t: &Tmp, op: &Operation) -> String {
    let mut w = JsonlWriter::new(Vec::new());
    let a = w.write(op).err().map(|e| e.to_string()).unwrap_or_default();
    let mut d = DatasetWriter::create(t.join("bad")).unwrap_or_else(|e| panic!("{e}"));
    let b = d
        .write_operation(op, None, None)
        .err()
        .map(|e| e.to_string())
        .unwrap_or_default();
    assert_eq!(a, b);
    a
}

#[test]
fn json_lines_round_trip_and_unchanged_bytes_without_the_fields() {
    let mut w = JsonlWriter::new(Vec::new());
    for o in ops() {
        w.write(&o).unwrap_or_else(|e| panic!("{e}"));
    }
    let bytes = w.finish().unwrap_or_else(|e| panic!("{e}"));
    let text = String::from_utf8_lossy(&bytes);
    let first = text.lines().next().unwrap_or_default();
    assert!(
        first.starts_with(
            r#"{"operation_id":"op-0","door_id":"D0","profile_s":3.0,"label":null,"started_at":"2026-01-05T07:31:12Z","ambient_c":4.5,"strokes":"#
        ),
        "{first}"
    );
    let back: Vec<Operation> = JsonlReader::new(&bytes[..], None)
        .collect::<Result<_, _>>()
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(back, ops());
    // Without them: the bytes of format version 1 (no key at all).
    let mut plain = ops().remove(0);
    (plain.started_at, plain.ambient_c) = (None, None);
    let j = operation_to_json(&plain);
    assert!(
        j.starts_with(
            r#"{"operation_id":"op-0","door_id":"D0","profile_s":3.0,"label":null,"strokes":"#
        ),
        "{j}"
    );
    assert_eq!(parse_operation_json(j.as_bytes()).ok(), Some(plain));
}

#[test]
fn json_accepts_offsets_and_nulls_and_names_a_bad_field() {
    let mut plain = ops().remove(1);
    (plain.started_at, plain.ambient_c) = (None, None);
    let base = operation_to_json(&plain);
    let with = |extra: &str| base.replacen("\"strokes\":", &format!("{extra},\"strokes\":"), 1);
    let op = parse_operation_json(
        with(r#""started_at":"2026-01-05T08:31:12+01:00","ambient_c":null"#).as_bytes(),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        (op.started_at, op.ambient_c),
        (Some(ts("2026-01-05T07:31:12Z")), None)
    );
    let op = parse_operation_json(with(r#""started_at":null"#).as_bytes())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(op.started_at, None);
    for (extra, what) in [
        (r#""started_at":"2026-01-05T07:31:12""#, "started_at:"),
        (r#""started_at":1767598272"#, "started_at:"),
        (r#""ambient_c":"4.5""#, "ambient_c:"),
        (r#""ambient":4.5"#, "unknown field `ambient`"),
    ] {
        let e = parse_operation_json(with(extra).as_bytes())
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(e.contains(what), "{extra}: {e}");
    }
}

#[cfg(feature = "parquet")]
mod parquet_archive {
    use super::*;
    use arrow_array::{Float64Array, TimestampMicrosecondArray};
    use arrow_schema::{DataType, Field, TimeUnit};
    use std::sync::Arc;

    #[test]
    fn parquet_round_trip_keeps_the_fields() {
        let t = Tmp::new("pq");
        let path = t.join("a.parquet");
        let mut w = ParquetWriter::create(&path, None, ParquetWriteOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        for o in ops() {
            w.write(&o).unwrap_or_else(|e| panic!("{e}"));
        }
        w.finish().unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(read(&path), ops());
        let Ok(Source::Parquet(q)) = Source::open(&path, &ReadOptions::default()) else {
            panic!("parquet")
        };
        assert!(q.ignored_columns().is_empty());
        // Outside a nanosecond timestamp's range: refused.
        let mut w =
            ParquetWriter::create(t.join("b.parquet"), None, ParquetWriteOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
        let mut o = ops().remove(0);
        o.started_at = Some(ts("2300-01-01T00:00:00Z"));
        let e = w.write(&o).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(e.contains("1677–2262"), "{e}");
    }

    /// A file as another tool writes it: microsecond times without a time zone.
    #[test]
    fn foreign_time_units_are_read_and_disagreeing_rows_refused() {
        let t = Tmp::new("pq-foreign");
        let p = t.join("f.parquet");
        let t0 = ts("2026-01-05T07:31:12Z").as_microsecond();
        let rows = [
            ("1", "open", 3.0),
            ("1", "close", 3.0),
            ("2", "open", 3.0),
            ("2", "close", 3.0),
        ];
        crate::dataset::parquet_archive::foreign(&p, &rows, |f, c| {
            f.push(Field::new(
                "started_at",
                DataType::Timestamp(TimeUnit::Microsecond, None),
                true,
            ));
            c.push(Arc::new(TimestampMicrosecondArray::from(vec![
                Some(t0),
                Some(t0),
                Some(t0),
                Some(t0 + 1),
            ])));
            f.push(Field::new("ambient_c", DataType::Float64, true));
            c.push(Arc::new(Float64Array::from(vec![
                Some(1.5),
                Some(1.5),
                None,
                None,
            ])));
        });
        let src = Source::open(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let got = src
            .read_all(&ReadOptions::skip())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got.operations.len(), 1);
        assert_eq!(
            got.operations[0].started_at,
            Some(ts("2026-01-05T07:31:12Z"))
        );
        assert_eq!(got.operations[0].ambient_c, Some(1.5));
        let why = got
            .skipped
            .first()
            .map(|s| s.error.to_string())
            .unwrap_or_default();
        assert!(
            why.contains("rows 3–4") && why.contains("`started_at` differs"),
            "{why}"
        );
    }
}
