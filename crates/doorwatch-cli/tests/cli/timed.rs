//! CLI tests: format version 2 — `started_at` and `ambient_c` in manifests, JSON Lines,
//! `inspect` and `convert`.

use super::dataset::read;
use crate::util::{TempDir, doorwatch};
use doorwatch::dataset::{DatasetWriter, Operation, Stroke, Strokes};
use std::path::Path;

fn stroke(n: usize, sign: f64) -> Stroke {
    let mut s = Stroke::default();
    for k in 0..n {
        s.time_s.push(k as f64 * 1e-3);
        s.current_a.push(sign * (1.0 + (k % 7) as f64 / 10.0));
        s.voltage_v.push(24.0);
        s.angle_rad.push(sign * k as f64 * 0.01);
    }
    s
}

/// Operation `k` of door `T01-D{k % 3 + 1}`, started `k` hours after 2026-01-05 07:00
/// UTC; `ambient_c` unknown for every fourth.
fn op(k: usize) -> Operation {
    let t0: jiff::Timestamp = "2026-01-05T07:00:00Z"
        .parse()
        .unwrap_or_else(|e| panic!("{e}"));
    Operation {
        operation_id: format!("{k}"),
        door_id: format!("T01-D{}", k % 3 + 1),
        profile_s: 3.0,
        label: None,
        started_at: Some(t0 + jiff::SignedDuration::from_hours(k as i64)),
        ambient_c: (k % 4 != 3).then(|| -2.5 + k as f64),
        strokes: Strokes {
            open: stroke(60, 1.0),
            close: stroke(60, -1.0),
        },
    }
}

/// A dataset of 7 timed operations (doors with 3, 2 and 2 operations).
fn dataset(dir: &Path) -> Vec<Operation> {
    let mut w = DatasetWriter::create(dir).unwrap_or_else(|e| panic!("{e}"));
    let ops: Vec<Operation> = (0..7).map(op).collect();
    for o in &ops {
        w.write_operation(o, None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    ops
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap_or_default()
}

#[test]
fn writer_adds_the_columns_and_inspect_reports_them() {
    let t = TempDir::new("cli-timed-inspect");
    let ds = t.join("ds");
    let ops = dataset(&ds);
    let manifest = std::fs::read_to_string(ds.join("manifest.csv")).unwrap_or_default();
    let lines: Vec<&str> = manifest.lines().collect();
    assert_eq!(
        lines[0],
        "operation_id,door_id,direction,profile_s,label,file,started_at,ambient_c"
    );
    assert_eq!(
        lines[1],
        "0,T01-D1,open,3.0,,strokes/0_open.csv,2026-01-05T07:00:00Z,-2.5"
    );
    assert_eq!(
        lines[8],
        "3,T01-D1,close,3.0,,strokes/3_close.csv,2026-01-05T10:00:00Z,"
    );
    assert_eq!(read(&ds), ops);
    doorwatch(["inspect", s(&ds)])
        .success()
        .stdout_has("time span       2026-01-05T07:00:00Z – 2026-01-05T13:00:00Z (6.0 h)")
        .stdout_has("ops per door    min 2, median 2, max 3 (3 doors)")
        .stdout_has("ambient         -2.5 – 3.5 °C (1 unknown)");
    let r = doorwatch(["inspect", s(&ds), "--format", "json"]).success();
    let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap_or_default();
    r.check(v["time_span"]["first"] == "2026-01-05T07:00:00Z", "first")
        .check(v["time_span"]["last"] == "2026-01-05T13:00:00Z", "last")
        .check(v["time_span"]["duration_s"] == 21600.0, "duration")
        .check(v["time_span"]["operations_without_time"] == 0, "untimed")
        .check(v["operations_per_door"]["doors"] == 3, "doors")
        .check(v["operations_per_door"]["min"] == 2, "min")
        .check(v["operations_per_door"]["median"] == 2.0, "median")
        .check(v["operations_per_door"]["max"] == 3, "max")
        .check(v["ambient_c"]["min"] == -2.5, "ambient min")
        .check(v["ambient_c"]["max"] == 3.5, "ambient max")
        .check(v["ambient_c"]["unknown"] == 1, "ambient unknown");
}

#[test]
fn inspect_of_a_dataset_without_times_is_unchanged() {
    let t = TempDir::new("cli-timed-plain");
    let ds = t.join("ds");
    let mut w = DatasetWriter::create(&ds).unwrap_or_else(|e| panic!("{e}"));
    let mut o = op(0);
    (o.started_at, o.ambient_c) = (None, None);
    w.write_operation(&o, None, None)
        .unwrap_or_else(|e| panic!("{e}"));
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let manifest = std::fs::read_to_string(ds.join("manifest.csv")).unwrap_or_default();
    assert!(
        manifest.starts_with("operation_id,door_id,direction,profile_s,label,file\n0,"),
        "{manifest}"
    );
    let r = doorwatch(["inspect", s(&ds)]).success();
    let out = r.stdout();
    r.check(!out.contains("time span"), "no time span")
        .check(!out.contains("per door"), "no per-door line")
        .check(!out.contains("ambient"), "no ambient line");
    let r = doorwatch(["inspect", s(&ds), "--format", "json"]).success();
    let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap_or_default();
    r.check(v.get("time_span").is_none(), "no time_span key")
        .check(v.get("operations_per_door").is_none(), "no per-door key")
        .check(v.get("ambient_c").is_none(), "no ambient_c key");
}

/// Rewrites the manifest of `ds` (whose strokes are `strokes/{0,1}_{open,close}.csv`)
/// with `header` and the rows `id,door,direction,3.0,,file` + `extra[row]`.
fn manifest(ds: &Path, header: &str, extra: [&str; 4]) {
    let mut text = format!("operation_id,door_id,direction,profile_s,label,file{header}\n");
    for (k, (id, d)) in [("0", "open"), ("0", "close"), ("1", "open"), ("1", "close")]
        .into_iter()
        .enumerate()
    {
        let door = if id == "0" { "T01-D1" } else { "T01-D2" };
        text.push_str(&format!(
            "{id},{door},{d},3.0,,strokes/{id}_{d}.csv{}\n",
            extra[k]
        ));
    }
    std::fs::write(ds.join("manifest.csv"), text).unwrap_or_else(|e| panic!("{e}"));
}

#[test]
fn hand_written_manifests_in_both_orders_and_their_errors() {
    let t = TempDir::new("cli-timed-manifest");
    let ds = t.join("ds");
    let mut w = DatasetWriter::create(&ds).unwrap_or_else(|e| panic!("{e}"));
    for k in 0..2 {
        w.write_operation(&op(k), None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let want = |ops: &[Operation]| {
        assert_eq!(
            ops.iter()
                .map(|o| (o.started_at.map(|t| t.to_string()), o.ambient_c))
                .collect::<Vec<_>>(),
            [
                (Some("2026-01-05T07:31:12Z".to_string()), Some(4.5)),
                (Some("2026-01-05T08:00:00.5Z".to_string()), None)
            ]
        );
    };
    manifest(
        &ds,
        ",started_at,ambient_c",
        [
            ",2026-01-05T07:31:12Z,4.5",
            ",2026-01-05T08:31:12+01:00,4.5",
            ",2026-01-05T08:00:00.5Z,",
            ",2026-01-05T03:00:00.500-05:00,",
        ],
    );
    want(&read(&ds));
    doorwatch(["inspect", s(&ds)])
        .success()
        .stdout_has("time span       2026-01-05T07:31:12Z – 2026-01-05T08:00:00.5Z (28.8 min)");
    manifest(
        &ds,
        ",ambient_c,started_at",
        [
            ",4.5,2026-01-05T07:31:12Z",
            ",4.50,2026-01-05T07:31:12Z",
            ",,2026-01-05T08:00:00.5Z",
            ",,2026-01-05T08:00:00.5Z",
        ],
    );
    want(&read(&ds));
    // A bad time.
    manifest(
        &ds,
        ",started_at",
        [
            ",2026-01-05T07:31:12Z",
            ",2026-01-05T07:31:12Z",
            ",05/01/2026 08:00",
            ",",
        ],
    );
    doorwatch(["inspect", s(&ds)])
        .failure()
        .stdout_has("manifest.csv:4:7: `started_at` is `05/01/2026 08:00`")
        .stdout_has("such as 2026-01-05T07:31:12Z");
    // Rows that disagree.
    manifest(
        &ds,
        ",started_at,ambient_c",
        [
            ",2026-01-05T07:31:12Z,4.5",
            ",2026-01-05T07:31:12Z,5",
            ",2026-01-05T08:00:00Z,",
            ",2026-01-05T08:00:01Z,",
        ],
    );
    doorwatch(["inspect", s(&ds)])
        .failure()
        .stdout_has("manifest.csv:3:8: operation `0`: `ambient_c` is `5` here but `4.5` on line 2")
        .stdout_has(
            "manifest.csv:5:7: operation `1`: `started_at` is `2026-01-05T08:00:01Z` here but \
             `2026-01-05T08:00:00Z` on line 4",
        )
        .stdout_has("2 problem(s)");
    // An unknown extra column stops the reading, naming it.
    manifest(&ds, ",temp_c", [",1", ",1", ",1", ",1"]);
    doorwatch(["inspect", s(&ds)])
        .failure()
        .stdout_has("manifest.csv:1:7: bad header: unknown column 7 `temp_c`");
}

#[test]
fn folder_to_json_lines_to_folder_keeps_the_fields() {
    let t = TempDir::new("cli-timed-convert");
    let a = t.join("a");
    let ops = dataset(&a);
    let jl = t.join("a.jsonl");
    let b = t.join("b");
    doorwatch(["convert", s(&a), "--to", s(&jl)]).success();
    let text = std::fs::read_to_string(&jl).unwrap_or_default();
    assert!(
        text.lines().next().unwrap_or_default().contains(
            r#""label":null,"started_at":"2026-01-05T07:00:00Z","ambient_c":-2.5,"strokes""#
        ),
        "{}",
        &text[..text.len().min(200)]
    );
    assert!(
        !text
            .lines()
            .nth(3)
            .unwrap_or_default()
            .contains("ambient_c")
    );
    assert_eq!(read(&jl), ops);
    doorwatch(["convert", s(&jl), "--to", s(&b)]).success();
    assert_eq!(read(&b), ops);
    assert_eq!(
        std::fs::read(a.join("manifest.csv")).ok(),
        std::fs::read(b.join("manifest.csv")).ok()
    );
}
