//! CLI tests: dataset (`inspect`, `convert`).

use crate::util::{TempDir, doorwatch};
use doorwatch::dataset::{
    Answer, Dataset, DatasetInfo, DatasetWriter, Direction, Operation, ReadOptions, Source, Stroke,
    Strokes, Truth,
};
use std::path::Path;

fn stroke(seed: u64, n: usize, sign: f64) -> Stroke {
    let mut s = Stroke::default();
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    for k in 0..n {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        let r = (x >> 11) as f64 / (1u64 << 53) as f64;
        s.time_s.push(k as f64 * 256e-6);
        s.current_a.push(sign * (1.0 + r / 3.0));
        s.voltage_v.push(24.0 * r);
        s.angle_rad
            .push(sign * k as f64 * (std::f64::consts::TAU / 4096.0));
    }
    s
}

fn op(k: usize) -> Operation {
    Operation {
        operation_id: format!("{}", 100 + k),
        door_id: format!("T01-D{}", k % 2 + 1),
        profile_s: [2.5, 3.0][k % 2],
        label: Some(["normal", "roller", "nut"][k % 3].to_string()),
        started_at: None,
        ambient_c: None,
        strokes: Strokes {
            open: stroke(2 * k as u64, 60 + k, 1.0),
            close: stroke(2 * k as u64 + 1, 70 + k, -1.0),
        },
    }
}

/// Writes a dataset of `n` operations with truth, answers and dataset.toml.
fn dataset(dir: &Path, n: usize) -> Vec<Operation> {
    let mut w = DatasetWriter::create(dir).unwrap_or_else(|e| panic!("{e}"));
    w.write_info(&DatasetInfo {
        torque_constant: Some(0.2),
        source: Some("cli test".into()),
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let ops: Vec<Operation> = (0..n).map(op).collect();
    for o in &ops {
        let truth: Vec<Truth> = Direction::BOTH
            .iter()
            .map(|&d| Truth {
                operation_id: o.operation_id.clone(),
                direction: d,
                j: 0.01,
                alpha: 0.005,
                beta: 0.3,
                ke: 0.2,
            })
            .collect();
        let answer = Answer {
            operation_id: o.operation_id.clone(),
            label: o.label.clone().unwrap_or_default(),
            severity: 0.5,
        };
        w.write_operation(o, Some(&truth), Some(&answer))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    ops
}

pub(super) fn read(path: &Path) -> Vec<Operation> {
    Source::open(path, &ReadOptions::default())
        .and_then(|s| s.read_all(&ReadOptions::default()))
        .unwrap_or_else(|e| panic!("{e}"))
        .operations
}

fn same_bits(a: &[Operation], b: &[Operation]) -> bool {
    let bits = |o: &Operation| -> Vec<u64> {
        let mut v = vec![o.profile_s.to_bits()];
        for s in [&o.strokes.open, &o.strokes.close] {
            for c in [&s.time_s, &s.current_a, &s.voltage_v, &s.angle_rad] {
                v.extend(c.iter().map(|x| x.to_bits()));
            }
        }
        v
    };
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            x.operation_id == y.operation_id
                && x.door_id == y.door_id
                && x.label == y.label
                && bits(x) == bits(y)
        })
}

#[test]
fn inspect_summarises_a_good_folder() {
    let t = TempDir::new("cli-inspect-good");
    let ds = t.join("ds");
    dataset(&ds, 6);
    doorwatch(["inspect", ds.to_str().unwrap_or_default()])
        .success()
        .stdout_has("6 read of 6 in the manifest, 0 skipped")
        .stdout_has("doors           2 (T01-D1, T01-D2)")
        .stdout_has("0.2560 ms")
        .stdout_has("12 rows, covering 6")
        .stdout_has("torque_constant = 0.2 N m/A")
        .stdout_has("no problems found");
    let r = doorwatch([
        "inspect",
        ds.to_str().unwrap_or_default(),
        "--format",
        "json",
    ])
    .success();
    let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap_or_default();
    r.check(v["ok"] == true, "ok")
        .check(v["operations"] == 6, "operations")
        .check(v["labels"]["normal"]["2.5"] == 1, "normal at 2.5 s: op 0")
        .check(v["labels"]["normal"]["3.0"] == 1, "normal at 3 s: op 3")
        .check(v["labels"]["nut"]["3.0"] == 1, "nut at 3 s: op 5")
        .check(v["stroke_samples"]["min"] == 60.0, "shortest stroke")
        .check(v["stroke_samples"]["max"] == 75.0, "longest stroke")
        .check(v["answers"]["rows"] == 6, "answers");
}

#[test]
fn inspect_lists_every_problem_and_fails() {
    let t = TempDir::new("cli-inspect-bad");
    let ds = t.join("ds");
    dataset(&ds, 4);
    // A NaN on line 8 column 2 of one stroke; a bad direction on manifest line 7.
    let f = ds.join("strokes/101_open.csv");
    let text = std::fs::read_to_string(&f).unwrap_or_default();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let mut fields: Vec<&str> = lines[7].split(',').collect();
    fields[1] = "NaN";
    lines[7] = fields.join(",");
    std::fs::write(&f, lines.join("\n") + "\n").unwrap_or_default();
    let m = ds.join("manifest.csv");
    let text = std::fs::read_to_string(&m).unwrap_or_default();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    lines[6] = lines[6].replace(",close,", ",closed,");
    std::fs::write(&m, lines.join("\n") + "\n").unwrap_or_default();

    let r = doorwatch(["inspect", ds.to_str().unwrap_or_default()])
        .failure()
        .stdout_has("2 read of 4 in the manifest, 2 skipped")
        .stdout_has("101_open.csv:8:2: `current_a` is `NaN`, expected a finite number")
        .stdout_has("manifest.csv:7:3:")
        .stderr_has("2 problems found");
    let _ = r;
    let r = doorwatch([
        "inspect",
        ds.to_str().unwrap_or_default(),
        "--format",
        "json",
    ])
    .failure();
    let v: serde_json::Value = serde_json::from_str(&r.stdout()).unwrap_or_default();
    let p = &v["problems"];
    r.check(v["ok"] == false, "not ok")
        .check(p.as_array().map(Vec::len) == Some(2), "two problems")
        .check(
            p.as_array().is_some_and(|a| {
                a.iter()
                    .any(|x| x["line"] == 8 && x["column"] == 2 && x["operation_id"] == "101")
            }),
            "NaN located",
        );
    doorwatch(["inspect", t.join("nowhere").to_str().unwrap_or_default()])
        .failure()
        .stdout_has("no such");
}

#[test]
fn inspect_reads_json_lines() {
    let t = TempDir::new("cli-inspect-jsonl");
    let ds = t.join("ds");
    dataset(&ds, 3);
    let jl = t.join("x.jsonl");
    doorwatch([
        "convert",
        ds.to_str().unwrap_or_default(),
        "--to",
        jl.to_str().unwrap_or_default(),
    ])
    .success()
    .stdout_has("wrote 3 operations")
    .stderr_has("not carried: truth.csv, answers.csv, dataset.toml");
    doorwatch(["inspect", jl.to_str().unwrap_or_default()])
        .success()
        .stdout_has("(jsonl)")
        .stdout_has("3 read, 0 skipped");
    // A broken line is located.
    let mut text = std::fs::read_to_string(&jl).unwrap_or_default();
    text.push_str("{\"operation_id\": \"9\"}\n");
    std::fs::write(&jl, text).unwrap_or_default();
    doorwatch(["inspect", jl.to_str().unwrap_or_default()])
        .failure()
        .stdout_has("x.jsonl:4:")
        .stdout_has("missing field `door_id`");
}

#[test]
fn convert_round_trips_exactly() {
    let t = TempDir::new("cli-convert");
    let a = t.join("a");
    let ops = dataset(&a, 5);
    let jl = t.join("a.jsonl");
    let b = t.join("b");
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        jl.to_str().unwrap_or_default(),
    ])
    .success();
    doorwatch([
        "convert",
        jl.to_str().unwrap_or_default(),
        "--to",
        b.to_str().unwrap_or_default(),
    ])
    .success()
    .stdout_has("wrote 5 operations")
    .stdout_has("(dataset folder)");
    let back = read(&b);
    assert!(same_bits(&ops, &read(&jl)), "folder -> jsonl");
    assert!(same_bits(&ops, &back), "jsonl -> folder");
    // Folder -> folder carries truth, answers and dataset.toml.
    let c = t.join("c");
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        c.to_str().unwrap_or_default(),
    ])
    .success();
    for f in ["truth.csv", "answers.csv", "dataset.toml", "manifest.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).ok(),
            std::fs::read(c.join(f)).ok(),
            "{f} differs"
        );
    }
    // No partial output is left anywhere.
    let names: Vec<String> = std::fs::read_dir(t.path())
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    assert!(!names.iter().any(|n| n.contains("partial")), "{names:?}");
}

#[test]
fn convert_refuses_to_overwrite_and_reports_skips() {
    let t = TempDir::new("cli-convert-bad");
    let a = t.join("a");
    dataset(&a, 3);
    let jl = t.join("a.jsonl");
    std::fs::write(&jl, "keep me").unwrap_or_default();
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        jl.to_str().unwrap_or_default(),
    ])
    .failure()
    .stderr_has("already exists (use --force");
    assert_eq!(
        std::fs::read_to_string(&jl).ok().as_deref(),
        Some("keep me")
    );
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        a.to_str().unwrap_or_default(),
    ])
    .failure();
    // A short stroke: fail writes nothing, skip leaves the operation out and says so.
    let f = a.join("strokes/101_close.csv");
    let text = std::fs::read_to_string(&f).unwrap_or_default();
    let short: Vec<&str> = text.lines().take(10).collect();
    std::fs::write(&f, short.join("\n")).unwrap_or_default();
    let out = t.join("out");
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        out.to_str().unwrap_or_default(),
    ])
    .failure()
    .stderr_has("101_close.csv: 9 samples, at least 50 needed");
    assert!(!out.exists(), "a failed conversion left output behind");
    doorwatch([
        "convert",
        a.to_str().unwrap_or_default(),
        "--to",
        out.to_str().unwrap_or_default(),
        "--on-error",
        "skip",
    ])
    .success()
    .stderr_has("warning: skipped:")
    .stderr_has("101_close.csv")
    .stdout_has("wrote 2 operations")
    .stdout_has("skipped 1");
    let ds = Dataset::open(&out).unwrap_or_else(|e| panic!("{e}"));
    let ids: Vec<&str> = ds
        .entries()
        .iter()
        .map(|e| e.operation_id.as_str())
        .collect();
    assert_eq!(ids, ["100", "102"]);
    // Truth and answers of the skipped operation are not carried either.
    assert_eq!(ds.read_answers().ok().flatten().map(|a| a.len()), Some(2));
}
