//! Integration tests: `dataset`.
//!
//! Round trips of both forms (bit-exact floats), every bad-input case with its expected
//! location, the skip mode, and property tests feeding arbitrary and mutated bytes to
//! every reader (an error, never a panic).

use doorwatch::dataset::*;
use proptest::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A fresh folder under the target directory, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(name: &str) -> Self {
        static N: AtomicUsize = AtomicUsize::new(0);
        let k = N.fetch_add(1, Ordering::Relaxed);
        let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join(format!("dataset-{name}-{}-{k}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
        Self(dir)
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

/// A small deterministic generator (SplitMix64), so that the test needs no seed plumbing.
struct Mix(u64);

impl Mix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// A finite double with arbitrary bits: subnormals, huge and tiny exponents, −0.
    fn any_finite(&mut self) -> f64 {
        loop {
            let v = f64::from_bits(self.next());
            if v.is_finite() {
                return v;
            }
        }
    }
}

/// A stroke of `n` samples whose values exercise float formatting: arbitrary bit
/// patterns, and time increasing by awkward steps.
fn tricky_stroke(seed: u64, n: usize) -> Stroke {
    let mut g = Mix(seed);
    let mut s = Stroke::default();
    let mut t = -1.0e-3;
    for k in 0..n {
        t += 1e-4 + (g.next() % 1000) as f64 * 1.1e-7;
        s.time_s.push(t);
        s.current_a.push(if k == 3 { -0.0 } else { g.any_finite() });
        s.voltage_v.push(g.any_finite() * 1e-300);
        s.angle_rad
            .push((g.next() % 100_000) as f64 * (std::f64::consts::TAU / 4096.0));
    }
    s
}

fn op(k: usize, n: usize) -> Operation {
    Operation {
        operation_id: format!("op-{k}"),
        door_id: format!("T0{}-D{}", k % 3, k % 8),
        profile_s: [2.5, 3.0, 3.5, 4.0][k % 4] + 0.1 * (k as f64 / 7.0),
        label: match k % 3 {
            0 => Some("normal".into()),
            1 => Some("roller".into()),
            _ => None,
        },
        strokes: Strokes {
            open: tricky_stroke(2 * k as u64 + 1, n + k),
            close: tricky_stroke(2 * k as u64 + 2, n + 2 * k),
        },
    }
}

fn assert_bits_eq(a: &Operation, b: &Operation) {
    assert_eq!(a.operation_id, b.operation_id);
    assert_eq!(a.door_id, b.door_id);
    assert_eq!(a.profile_s.to_bits(), b.profile_s.to_bits());
    assert_eq!(a.label, b.label);
    for d in Direction::BOTH {
        let (x, y) = (a.strokes.get(d), b.strokes.get(d));
        for (cx, cy) in [
            (&x.time_s, &y.time_s),
            (&x.current_a, &y.current_a),
            (&x.voltage_v, &y.voltage_v),
            (&x.angle_rad, &y.angle_rad),
        ] {
            assert_eq!(cx.len(), cy.len());
            for (u, v) in cx.iter().zip(cy) {
                assert_eq!(u.to_bits(), v.to_bits(), "{u:e} vs {v:e}");
            }
        }
    }
}

fn truth_of(o: &Operation) -> Vec<Truth> {
    Direction::BOTH
        .iter()
        .map(|&d| Truth {
            operation_id: o.operation_id.clone(),
            direction: d,
            j: 0.1 / 3.0,
            alpha: 1e-17,
            beta: -0.0,
            ke: 0.123_456_789_012_345_67,
        })
        .collect()
}

/// Writes `n` operations (with truth, answers and dataset.toml) into `dir`.
fn write_dataset(dir: &Path, n: usize) -> Vec<Operation> {
    let mut w = DatasetWriter::create(dir).unwrap_or_else(|e| panic!("{e}"));
    w.write_info(&DatasetInfo {
        torque_constant: Some(0.12),
        source: Some("tests".into()),
    })
    .unwrap_or_else(|e| panic!("{e}"));
    let ops: Vec<Operation> = (0..n).map(|k| op(k, Operation::MIN_SAMPLES + 3)).collect();
    for (k, o) in ops.iter().enumerate() {
        let answer = Answer {
            operation_id: o.operation_id.clone(),
            label: o.label.clone().unwrap_or_else(|| "nut".into()),
            severity: k as f64 / n as f64,
        };
        w.write_operation(o, Some(&truth_of(o)), Some(&answer))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    ops
}

fn open_err(dir: &Path) -> DatasetError {
    match Dataset::open(dir).and_then(|d| d.read_all(&ReadOptions::default())) {
        Ok(_) => panic!("expected an error reading {}", dir.display()),
        Err(e) => e,
    }
}

/// Asserts that `e` is located at `file` (its name), `line`, `column` and mentions `what`.
#[track_caller]
fn assert_at(e: &DatasetError, file: &str, line: usize, column: Option<usize>, what: &str) {
    let f = e.file().unwrap_or_else(|| panic!("no file in {e}"));
    assert!(f.ends_with(file), "file {} is not {file}: {e}", f.display());
    assert_eq!(e.line(), Some(line), "line: {e}");
    if let Some(c) = column {
        assert_eq!(e.column(), Some(c), "column: {e}");
    }
    assert!(
        e.to_string().contains(what),
        "`{e}` does not mention `{what}`"
    );
}

fn manifest_lines(dir: &Path) -> Vec<String> {
    std::fs::read_to_string(dir.join("manifest.csv"))
        .unwrap_or_else(|e| panic!("{e}"))
        .lines()
        .map(str::to_string)
        .collect()
}

fn write_manifest(dir: &Path, lines: &[String]) {
    std::fs::write(dir.join("manifest.csv"), lines.join("\n") + "\n")
        .unwrap_or_else(|e| panic!("{e}"));
}

/// The `line`-th line (1-based) of a stroke file, split into fields.
fn stroke_line(path: &Path, line: usize) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{e}"))
        .lines()
        .nth(line - 1)
        .unwrap_or_else(|| panic!("no line {line}"))
        .split(',')
        .map(str::to_string)
        .collect()
}

fn set_stroke_line(path: &Path, line: usize, text: &str) {
    let s = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{e}"));
    let mut lines: Vec<&str> = s.lines().collect();
    lines[line - 1] = text;
    std::fs::write(path, lines.join("\n") + "\n").unwrap_or_else(|e| panic!("{e}"));
}

// ---------------------------------------------------------------------------------------
// Round trips

#[test]
fn folder_round_trip_is_bit_exact() {
    let t = Tmp::new("rt-folder");
    let dir = t.join("ds");
    let ops = write_dataset(&dir, 6);
    let ds = Dataset::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ds.entries().len(), 6);
    let loaded = ds
        .read_all(&ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(loaded.skipped.is_empty());
    assert_eq!(loaded.operations.len(), ops.len());
    for (a, b) in ops.iter().zip(&loaded.operations) {
        assert_bits_eq(a, b);
    }
    let truth = ds
        .read_truth()
        .unwrap_or_else(|e| panic!("{e}"))
        .unwrap_or_default();
    let want: Vec<Truth> = ops.iter().flat_map(truth_of).collect();
    assert_eq!(truth.len(), want.len());
    for (a, b) in truth.iter().zip(&want) {
        assert_eq!(a.operation_id, b.operation_id);
        assert_eq!(
            [a.j, a.alpha, a.beta, a.ke].map(f64::to_bits),
            [b.j, b.alpha, b.beta, b.ke].map(f64::to_bits)
        );
    }
    let answers = ds
        .read_answers()
        .unwrap_or_else(|e| panic!("{e}"))
        .unwrap_or_default();
    assert_eq!(answers.len(), 6);
    assert_eq!(answers[2].label, "nut");
    assert_eq!(answers[3].severity.to_bits(), (3.0f64 / 6.0).to_bits());
    let info = ds.read_info().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(info.torque_constant, Some(0.12));
    // Streaming in small batches gives the same operations in the same order.
    let mut streamed = Vec::new();
    for b in ds.batches(&ReadOptions::default(), 4) {
        streamed.extend(b.unwrap_or_else(|e| panic!("{e}")).operations);
    }
    assert_eq!(streamed, loaded.operations);
    // And `load_into` reusing one operation's buffers gives the same too.
    let mut scratch = ReadScratch::default();
    let mut o = Operation::default();
    for (e, want) in ds.entries().iter().zip(&ops).rev() {
        ds.load_into(e, &mut scratch, &mut o)
            .unwrap_or_else(|e| panic!("{e}"));
        assert_bits_eq(&o, want);
    }
}

#[test]
fn jsonl_round_trip_is_bit_exact() {
    let t = Tmp::new("rt-jsonl");
    let path = t.join("ops.jsonl");
    let ops: Vec<Operation> = (0..5).map(|k| op(k, 60)).collect();
    let mut w = JsonlWriter::create(&path).unwrap_or_else(|e| panic!("{e}"));
    for o in &ops {
        w.write(o).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let back: Vec<Operation> = JsonlReader::open(&path)
        .unwrap_or_else(|e| panic!("{e}"))
        .map(|r| r.unwrap_or_else(|e| panic!("{e}")))
        .collect();
    assert_eq!(back.len(), ops.len());
    for (a, b) in ops.iter().zip(&back) {
        assert_bits_eq(a, b);
        let again =
            parse_operation_json(operation_to_json(a).as_bytes()).unwrap_or_else(|e| panic!("{e}"));
        assert_bits_eq(a, &again);
    }
    // Through `Source`, in parallel batches.
    let src = Source::open(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(src.kind(), SourceKind::Jsonl);
    let all = src
        .read_all(&ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(all.operations, back);
}

#[test]
fn folder_to_jsonl_to_folder_is_exact() {
    let t = Tmp::new("rt-both");
    let ops = write_dataset(&t.join("a"), 4);
    let src = Source::open(t.join("a"), &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let jl = t.join("a.jsonl");
    let mut w = JsonlWriter::create(&jl).unwrap_or_else(|e| panic!("{e}"));
    for o in src
        .read_all(&ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"))
        .operations
    {
        w.write(&o).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let mut fw = DatasetWriter::create(t.join("b")).unwrap_or_else(|e| panic!("{e}"));
    for o in JsonlReader::open(&jl).unwrap_or_else(|e| panic!("{e}")) {
        fw.write_operation(&o.unwrap_or_else(|e| panic!("{e}")), None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    fw.finish().unwrap_or_else(|e| panic!("{e}"));
    let back = Dataset::open(t.join("b"))
        .and_then(|d| d.read_all(&ReadOptions::default()))
        .unwrap_or_else(|e| panic!("{e}"));
    for (a, b) in ops.iter().zip(&back.operations) {
        assert_bits_eq(a, b);
    }
    // The stroke files themselves are byte-identical.
    for f in ["strokes/op-1_open.csv", "strokes/op-3_close.csv"] {
        assert_eq!(
            std::fs::read(t.join("a").join(f)).ok(),
            std::fs::read(t.join("b").join(f)).ok(),
            "{f}"
        );
    }
}

#[test]
fn crlf_bom_and_missing_final_newline_are_accepted() {
    let t = Tmp::new("crlf");
    let dir = t.join("ds");
    let ops = write_dataset(&dir, 2);
    for f in [
        "manifest.csv",
        "strokes/op-0_open.csv",
        "truth.csv",
        "answers.csv",
    ] {
        let p = dir.join(f);
        let s = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{e}"));
        let s = format!("\u{feff}{}", s.replace('\n', "\r\n").trim_end());
        std::fs::write(&p, s).unwrap_or_else(|e| panic!("{e}"));
    }
    let ds = Dataset::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    let l = ds
        .read_all(&ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_bits_eq(&l.operations[0], &ops[0]);
    assert_eq!(ds.read_truth().ok().flatten().map(|t| t.len()), Some(4));
    assert_eq!(ds.read_answers().ok().flatten().map(|t| t.len()), Some(2));
}

#[test]
fn manifest_rows_may_come_in_any_order() {
    let t = Tmp::new("order");
    let dir = t.join("ds");
    let ops = write_dataset(&dir, 3);
    let lines = manifest_lines(&dir);
    // All opening rows first, then the closing ones.
    let mut re = vec![lines[0].clone()];
    re.extend(lines[1..].iter().step_by(2).cloned());
    re.extend(lines[2..].iter().step_by(2).cloned());
    write_manifest(&dir, &re);
    let l = Dataset::open(&dir)
        .and_then(|d| d.read_all(&ReadOptions::default()))
        .unwrap_or_else(|e| panic!("{e}"));
    for (a, b) in ops.iter().zip(&l.operations) {
        assert_bits_eq(a, b);
    }
}

// ---------------------------------------------------------------------------------------
// Stroke files: bad values, located exactly

#[test]
fn stroke_errors_name_file_line_and_column() {
    let t = Tmp::new("stroke-bad");
    let dir = t.join("ds");
    write_dataset(&dir, 2);
    let file = dir.join("strokes/op-1_close.csv");
    let pristine = std::fs::read(&file).unwrap_or_else(|e| panic!("{e}"));
    let cases: Vec<(usize, usize, &str, usize, &str)> = vec![
        // (line, field to replace (0-based) , replacement, expected column, message)
        (7, 1, "NaN", 2, "finite"),
        (9, 2, "inf", 3, "finite"),
        (12, 3, "-infinity", 4, "finite"),
        (5, 2, "12,5", 5, "5 fields"),
        (6, 3, "1.0x", 4, "`angle_rad`"),
        (8, 1, "", 2, "empty"),
        (10, 0, " 0.5", 1, "spaces"),
        (11, 2, "\"3.5\"", 3, "quoted"),
    ];
    for (line, field, repl, col, what) in cases {
        std::fs::write(&file, &pristine).unwrap_or_else(|e| panic!("{e}"));
        let mut f = stroke_line(&file, line);
        f[field] = repl.to_string();
        set_stroke_line(&file, line, &f.join(","));
        let e = open_err(&dir);
        assert_at(&e, "op-1_close.csv", line, Some(col), what);
    }
    // A row with three fields.
    std::fs::write(&file, &pristine).unwrap_or_else(|e| panic!("{e}"));
    let f = stroke_line(&file, 4);
    set_stroke_line(&file, 4, &f[..3].join(","));
    assert_at(&open_err(&dir), "op-1_close.csv", 4, Some(4), "3 fields");
    // Time that goes back, and time that repeats.
    for (k, back) in [(20usize, true), (30, false)] {
        std::fs::write(&file, &pristine).unwrap_or_else(|e| panic!("{e}"));
        let prev = stroke_line(&file, k - 1);
        let mut f = stroke_line(&file, k);
        f[0] = if back {
            format!("{}", prev[0].parse::<f64>().unwrap_or(0.0) - 1e-6)
        } else {
            prev[0].clone()
        };
        set_stroke_line(&file, k, &f.join(","));
        assert_at(&open_err(&dir), "op-1_close.csv", k, Some(1), "increase");
    }
    // An empty line in the middle and at the end.
    std::fs::write(&file, &pristine).unwrap_or_else(|e| panic!("{e}"));
    set_stroke_line(&file, 15, "");
    assert_at(&open_err(&dir), "op-1_close.csv", 15, Some(1), "empty line");
    let mut extra = pristine.clone();
    extra.extend_from_slice(b"\n");
    std::fs::write(&file, &extra).unwrap_or_else(|e| panic!("{e}"));
    let n = String::from_utf8_lossy(&pristine).lines().count();
    assert_at(
        &open_err(&dir),
        "op-1_close.csv",
        n + 1,
        Some(1),
        "empty line",
    );
    // A lone carriage return.
    std::fs::write(&file, &pristine).unwrap_or_else(|e| panic!("{e}"));
    let f = stroke_line(&file, 6);
    set_stroke_line(&file, 6, &format!("{},{}\r{},{}", f[0], f[1], f[2], f[3]));
    assert_at(
        &open_err(&dir),
        "op-1_close.csv",
        6,
        None,
        "carriage return",
    );
}

#[test]
fn stroke_header_must_match_exactly() {
    let t = Tmp::new("stroke-header");
    let dir = t.join("ds");
    write_dataset(&dir, 1);
    let file = dir.join("strokes/op-0_open.csv");
    let pristine = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{e}"));
    for (header, col, what) in [
        ("time_s,current_a,voltage_v", 4, "`angle_rad` is missing"),
        (
            "time_s,current_a,voltage_v,angle_rad,extra",
            5,
            "extra column",
        ),
        (
            "time_s,current,voltage_v,angle_rad",
            2,
            "expected `current_a`",
        ),
        (
            "time_s,current_a,angle_rad,voltage_v",
            3,
            "expected `voltage_v`",
        ),
        ("Time_s,current_a,voltage_v,angle_rad", 1, "case-sensitive"),
        ("time_s, current_a,voltage_v,angle_rad", 2, "stray spaces"),
    ] {
        let body = pristine.split_once('\n').map_or("", |x| x.1);
        std::fs::write(&file, format!("{header}\n{body}")).unwrap_or_else(|e| panic!("{e}"));
        assert_at(&open_err(&dir), "op-0_open.csv", 1, Some(col), what);
    }
}

#[test]
fn stroke_with_too_few_samples_is_rejected() {
    let t = Tmp::new("short");
    let dir = t.join("ds");
    write_dataset(&dir, 1);
    let file = dir.join("strokes/op-0_open.csv");
    let s = std::fs::read_to_string(&file).unwrap_or_else(|e| panic!("{e}"));
    let keep: Vec<&str> = s.lines().take(Operation::MIN_SAMPLES).collect(); // header + 49
    std::fs::write(&file, keep.join("\n")).unwrap_or_else(|e| panic!("{e}"));
    let e = open_err(&dir);
    let text = e.to_string();
    assert!(text.contains("op-0_open.csv"), "{text}");
    assert!(
        text.contains(&format!("{} samples", Operation::MIN_SAMPLES - 1)),
        "{text}"
    );
}

// ---------------------------------------------------------------------------------------
// The manifest

#[test]
fn manifest_errors_are_located() {
    let t = Tmp::new("manifest-bad");
    let dir = t.join("ds");
    write_dataset(&dir, 3);
    let pristine = manifest_lines(&dir);
    let set = |line: usize, field: usize, value: &str| {
        let mut lines = pristine.clone();
        let mut f: Vec<String> = lines[line - 1].split(',').map(str::to_string).collect();
        f[field - 1] = value.to_string();
        lines[line - 1] = f.join(",");
        write_manifest(&dir, &lines);
    };
    let cases: Vec<(usize, usize, &str, usize, &str)> = vec![
        (3, 3, "opening", 3, "expected `open` or `close`"),
        (2, 3, "Open", 3, "expected `open` or `close`"),
        (4, 4, "0", 4, "positive"),
        (5, 4, "-3", 4, "positive"),
        (6, 4, "three", 4, "expected a number"),
        (7, 4, "nan", 4, "finite"),
        (4, 2, "", 2, "`door_id` is empty"),
        (5, 2, " T01-D1", 2, "white space"),
        (3, 5, "nut", 5, "`label` is `nut` here"),
        (3, 2, "T09-D9", 2, "`door_id` is `T09-D9` here"),
        (5, 4, "9.5", 4, "`profile_s` is `9.5` here"),
        (2, 6, "../outside.csv", 6, "leaves the dataset folder"),
        (2, 6, "/etc/passwd", 6, "absolute"),
        (2, 6, "strokes\\op-0_open.csv", 6, "backslash"),
        (2, 6, "strokes/missing.csv", 6, "does not exist"),
        (2, 6, "", 6, "`file` is empty"),
        (
            4,
            6,
            "strokes/op-0_open.csv",
            6,
            "already used by operation `op-0`",
        ),
    ];
    for (line, field, value, col, what) in cases {
        set(line, field, value);
        assert_at(&open_err(&dir), "manifest.csv", line, Some(col), what);
    }
    // A second `open` row of operation op-0 (line 3 becomes `open`).
    set(3, 3, "open");
    assert_at(
        &open_err(&dir),
        "manifest.csv",
        3,
        Some(3),
        "second `open` row",
    );
    // An operation missing its closing stroke.
    let mut lines = pristine.clone();
    lines.remove(4); // line 5: op-1 close
    write_manifest(&dir, &lines);
    assert_at(
        &open_err(&dir),
        "manifest.csv",
        4,
        Some(3),
        "no `close` stroke",
    );
    // Too many / too few fields, a quote.
    for (text, col, what) in [
        (format!("{},extra", pristine[1]), 7, "7 fields"),
        ("op-0,T00-D0,open".to_string(), 4, "`profile_s` is missing"),
        (pristine[1].replacen("op-0", "\"op-0\"", 1), 1, "quoting"),
    ] {
        let mut lines = pristine.clone();
        lines[1] = text;
        write_manifest(&dir, &lines);
        assert_at(&open_err(&dir), "manifest.csv", 2, Some(col), what);
    }
    // Header.
    let mut lines = pristine.clone();
    lines[0] = "operation_id,door_id,direction,profile,label,file".into();
    write_manifest(&dir, &lines);
    assert_at(
        &open_err(&dir),
        "manifest.csv",
        1,
        Some(4),
        "expected `profile_s`",
    );
    // An empty manifest file, and a missing one.
    std::fs::write(dir.join("manifest.csv"), "").unwrap_or_else(|e| panic!("{e}"));
    assert_at(&open_err(&dir), "manifest.csv", 1, Some(1), "empty file");
    std::fs::remove_file(dir.join("manifest.csv")).unwrap_or_else(|e| panic!("{e}"));
    assert!(open_err(&dir).to_string().contains("no `manifest.csv`"));
}

#[test]
fn fail_mode_reports_the_earliest_problem() {
    let t = Tmp::new("earliest");
    let dir = t.join("ds");
    write_dataset(&dir, 3);
    let mut lines = manifest_lines(&dir);
    lines[5] = lines[5].replace(",close,", ",shut,"); // line 6
    lines[2] = lines[2].replace(",close,", ",sideways,"); // line 3
    write_manifest(&dir, &lines);
    assert_at(&open_err(&dir), "manifest.csv", 3, Some(3), "sideways");
}

#[test]
fn skip_mode_reports_each_bad_operation_and_keeps_the_rest() {
    let t = Tmp::new("skip");
    let dir = t.join("ds");
    let ops = write_dataset(&dir, 6);
    // op-1: a NaN in a stroke; op-3: a bad direction; op-4: a missing stroke file.
    let f = dir.join("strokes/op-1_open.csv");
    let mut row = stroke_line(&f, 9);
    row[2] = "nan".into();
    set_stroke_line(&f, 9, &row.join(","));
    let mut lines = manifest_lines(&dir);
    lines[7] = lines[7].replace(",open,", ",upward,"); // op-3 open, line 8
    write_manifest(&dir, &lines);
    std::fs::remove_file(dir.join("strokes/op-4_close.csv")).unwrap_or_else(|e| panic!("{e}"));

    // Fail mode stops.
    assert!(Dataset::open(&dir).is_err());
    let ds = Dataset::open_with(&dir, &ReadOptions::skip()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(ds.operations_named(), 6);
    assert_eq!(ds.entries().len(), 4);
    // Reading with Fail after opening with Skip still fails, on the first problem.
    assert!(ds.read_all(&ReadOptions::default()).is_err());
    let l = ds
        .read_all(&ReadOptions::skip())
        .unwrap_or_else(|e| panic!("{e}"));
    let ids: Vec<&str> = l
        .operations
        .iter()
        .map(|o| o.operation_id.as_str())
        .collect();
    assert_eq!(ids, ["op-0", "op-2", "op-5"]);
    for o in &l.operations {
        let k: usize = o.operation_id[3..].parse().unwrap_or(99);
        assert_bits_eq(o, &ops[k]);
    }
    let mut skipped: Vec<(String, String)> = l
        .skipped
        .iter()
        .map(|s| {
            (
                s.operation_id.clone().unwrap_or_default(),
                s.error.to_string(),
            )
        })
        .collect();
    skipped.sort();
    assert_eq!(skipped.len(), 3, "{skipped:?}");
    assert_eq!(skipped[0].0, "op-1");
    assert!(
        skipped[0].1.contains("op-1_open.csv:9:3"),
        "{}",
        skipped[0].1
    );
    assert_eq!(skipped[1].0, "op-3");
    assert!(
        skipped[1].1.contains("manifest.csv:8:3"),
        "{}",
        skipped[1].1
    );
    assert_eq!(skipped[2].0, "op-4");
    assert!(skipped[2].1.contains("does not exist"), "{}", skipped[2].1);
    // Nothing lost: read + skipped = named.
    assert_eq!(l.operations.len() + l.skipped.len(), ds.operations_named());
}

// ---------------------------------------------------------------------------------------
// truth.csv, answers.csv, dataset.toml

#[test]
fn optional_files_are_checked() {
    let t = Tmp::new("tables");
    let dir = t.join("ds");
    write_dataset(&dir, 2);
    let ds = Dataset::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    let truth = dir.join("truth.csv");
    let pristine = std::fs::read_to_string(&truth).unwrap_or_else(|e| panic!("{e}"));
    let lines: Vec<&str> = pristine.lines().collect();
    let bad = |text: String| {
        std::fs::write(&truth, text).unwrap_or_else(|e| panic!("{e}"));
        match ds.read_truth() {
            Err(e) => e,
            Ok(_) => panic!("truth accepted"),
        }
    };
    let e = bad(pristine.replacen("op-1,open", "op-9,open", 1));
    assert_at(&e, "truth.csv", 4, Some(1), "not in manifest.csv");
    let e = bad(format!("{pristine}{}\n", lines[2]));
    assert_at(&e, "truth.csv", 6, Some(2), "second row");
    let e = bad(pristine.replacen("op-0,close,", "op-0,close,x", 1));
    assert_at(&e, "truth.csv", 3, Some(3), "expected a number");
    let e = bad(pristine.replacen("Ke", "Kt", 1));
    assert_at(&e, "truth.csv", 1, Some(6), "expected `Ke`");
    std::fs::write(&truth, &pristine).unwrap_or_else(|e| panic!("{e}"));

    let answers = dir.join("answers.csv");
    let pristine = std::fs::read_to_string(&answers).unwrap_or_else(|e| panic!("{e}"));
    let bad = |text: String| {
        std::fs::write(&answers, text).unwrap_or_else(|e| panic!("{e}"));
        match ds.read_answers() {
            Err(e) => e,
            Ok(_) => panic!("answers accepted"),
        }
    };
    let e = bad(format!("{pristine}op-0,nut,1.5\n"));
    assert_at(&e, "answers.csv", 4, Some(3), "[0, 1]");
    let e = bad(format!("{pristine}op-0,nut,0.5\n"));
    assert_at(&e, "answers.csv", 4, Some(1), "second row");
    let e = bad(format!("{pristine}op-7,nut,0.5\n"));
    assert_at(&e, "answers.csv", 4, Some(1), "not in manifest");
    let e = bad(format!("{pristine}op-7,,0.5\n"));
    assert_at(&e, "answers.csv", 4, Some(2), "`label` is empty");

    let info = dir.join("dataset.toml");
    std::fs::write(&info, "torque_constnat = 0.1\n").unwrap_or_else(|e| panic!("{e}"));
    let e = ds
        .read_info()
        .err()
        .unwrap_or_else(|| panic!("typo accepted"));
    assert_at(&e, "dataset.toml", 1, Some(1), "torque_constnat");
    std::fs::write(&info, "source = \"x\"\ntorque_constant = -1.0\n")
        .unwrap_or_else(|e| panic!("{e}"));
    let e = ds
        .read_info()
        .err()
        .unwrap_or_else(|| panic!("negative accepted"));
    assert_at(&e, "dataset.toml", 2, None, "positive");
}

// ---------------------------------------------------------------------------------------
// JSON

fn json_of(o: &Operation) -> serde_json::Value {
    serde_json::from_str(&operation_to_json(o)).unwrap_or_else(|e| panic!("{e}"))
}

fn json_err(v: &str) -> DatasetError {
    match parse_operation_json(v.as_bytes()) {
        Ok(_) => panic!("accepted: {}", &v[..v.len().min(200)]),
        Err(e) => e,
    }
}

#[test]
fn json_errors_name_the_problem() {
    let o = op(1, 60);
    let good = json_of(&o);
    let text = |v: &serde_json::Value| v.to_string();

    // Bad JSON: line and column.
    let e = json_err("{\"operation_id\": \"1\",\n  \"door_id\": ]");
    assert_eq!((e.line(), e.column()), (Some(2), Some(14)), "{e}");

    let mut v = good.clone();
    v["strokes"].as_object_mut().map(|m| m.remove("close"));
    let e = json_err(&text(&v));
    assert!(
        e.to_string().contains("strokes: missing field `close`"),
        "{e}"
    );

    let mut v = good.clone();
    v["strokes"]["open"]["current_a"][17] = serde_json::json!("1.5");
    let e = json_err(&text(&v));
    assert!(
        e.to_string()
            .contains("strokes.open.current_a[17]: invalid type: string"),
        "{e}"
    );
    assert!(e.column().is_some(), "{e}");

    let mut v = good.clone();
    v["strokes"]["close"]["angle_rad"][3] = serde_json::Value::Null;
    let e = json_err(&text(&v));
    assert!(
        e.to_string()
            .contains("strokes.close.angle_rad[3]: invalid type: null"),
        "{e}"
    );

    let mut v = good.clone();
    v["strokes"]["close"]["voltage_v"]
        .as_array_mut()
        .map(|a| a.pop());
    let e = json_err(&text(&v));
    assert!(
        e.to_string()
            .contains("close stroke: column `voltage_v` has"),
        "{e}"
    );

    let short = op(2, 10);
    let e = json_err(&operation_to_json(&short));
    assert!(
        e.to_string()
            .contains("open stroke: 12 samples, at least 50"),
        "{e}"
    );

    let mut v = good.clone();
    v["lable"] = serde_json::json!("nut");
    let e = json_err(&text(&v));
    assert!(e.to_string().contains("unknown field `lable`"), "{e}");

    let mut v = good.clone();
    v["strokes"]["open"]["curent_a"] = serde_json::json!([]);
    let e = json_err(&text(&v));
    assert!(
        e.to_string()
            .contains("strokes.open.curent_a: unknown field `curent_a`"),
        "{e}"
    );

    let mut v = good.clone();
    v["operation_id"] = serde_json::json!(17);
    let e = json_err(&text(&v));
    assert!(
        e.to_string()
            .contains("operation_id: invalid type: integer"),
        "{e}"
    );

    let mut v = good.clone();
    v["profile_s"] = serde_json::json!(0.0);
    let e = json_err(&text(&v));
    assert!(e.to_string().contains("profile_s"), "{e}");

    let mut v = good.clone();
    v["strokes"]["open"]["time_s"][5] = v["strokes"]["open"]["time_s"][4].clone();
    let e = json_err(&text(&v));
    assert!(e.to_string().contains("open stroke: sample 5: time"), "{e}");

    let e = json_err(&format!("{} {{}}", text(&good)));
    assert!(e.to_string().contains("trailing characters"), "{e}");
    let e = json_err("");
    assert!(e.to_string().contains("EOF"), "{e}");
    let e = json_err("[1, 2]");
    assert!(e.to_string().contains("expected a JSON object"), "{e}");
    let huge = text(&good).replacen("\"current_a\":[", "\"current_a\":[1e999,", 1);
    let e = json_err(&huge);
    assert!(
        e.to_string().contains("current_a[0]: number out of range"),
        "{e}"
    );

    // A label of "" is unknown, like null; a missing label too.
    let mut v = good.clone();
    v["label"] = serde_json::json!("");
    assert_eq!(
        parse_operation_json(text(&v).as_bytes())
            .ok()
            .and_then(|o| o.label),
        None
    );
    v.as_object_mut().map(|m| m.remove("label"));
    assert!(parse_operation_json(text(&v).as_bytes()).is_ok());
}

#[test]
fn jsonl_errors_carry_file_lines() {
    let t = Tmp::new("jsonl-bad");
    let path = t.join("x.jsonl");
    let a = operation_to_json(&op(0, 60));
    let b = operation_to_json(&op(1, 60));
    let c = operation_to_json(&op(2, 60));
    let bad = b.replacen("\"door_id\"", "\"door\"", 1);
    // BOM on line 1, CRLF, an empty line, a bad line, a duplicate, no final newline.
    let text = format!("\u{feff}{a}\r\n\n{bad}\n{c}\n{a}\n{b}");
    std::fs::write(&path, text).unwrap_or_else(|e| panic!("{e}"));
    let got: Vec<Result<Operation, DatasetError>> = JsonlReader::open(&path)
        .unwrap_or_else(|e| panic!("{e}"))
        .collect();
    assert_eq!(got.len(), 6);
    assert!(got[0].is_ok());
    let e = got[1]
        .as_ref()
        .err()
        .unwrap_or_else(|| panic!("empty line accepted"));
    assert_at(e, "x.jsonl", 2, None, "empty line");
    let e = got[2]
        .as_ref()
        .err()
        .unwrap_or_else(|| panic!("bad line accepted"));
    assert_at(e, "x.jsonl", 3, None, "unknown field `door`");
    assert!(got[3].is_ok());
    let e = got[4]
        .as_ref()
        .err()
        .unwrap_or_else(|| panic!("duplicate accepted"));
    assert_at(e, "x.jsonl", 5, None, "appears twice (first on line 1)");
    assert!(got[5].is_ok());

    let src = Source::open(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let e = src
        .read_all(&ReadOptions::default())
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert_at(&e, "x.jsonl", 2, None, "empty line");
    let l = src
        .read_all(&ReadOptions::skip())
        .unwrap_or_else(|e| panic!("{e}"));
    let ids: Vec<&str> = l
        .operations
        .iter()
        .map(|o| o.operation_id.as_str())
        .collect();
    assert_eq!(ids, ["op-0", "op-2", "op-1"]);
    let lines: Vec<Option<usize>> = l.skipped.iter().map(|s| s.error.line()).collect();
    assert_eq!(lines, [Some(2), Some(3), Some(5)]);
    assert_eq!(l.skipped[1].operation_id.as_deref(), Some("op-1"));
    assert_eq!(l.skipped[2].operation_id.as_deref(), Some("op-0"));
}

// ---------------------------------------------------------------------------------------
// Writers and Source

#[test]
fn writers_refuse_what_readers_would_reject() {
    let t = Tmp::new("writer");
    let mut w = DatasetWriter::create(t.join("ds")).unwrap_or_else(|e| panic!("{e}"));
    let mut a = op(0, 60);
    a.operation_id = "a/b".into();
    let mut b = op(1, 60);
    b.operation_id = "a_b".into();
    let mut c = op(2, 60);
    c.operation_id = "A_B".into();
    for o in [&a, &b, &c] {
        w.write_operation(o, None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    assert!(w.write_operation(&a, None, None).is_err(), "duplicate id");
    let mut bad = op(3, 60);
    bad.strokes.open.current_a[4] = f64::NAN;
    assert!(w.write_operation(&bad, None, None).is_err(), "NaN written");
    let mut bad = op(4, 60);
    bad.label = Some("nut,roller".into());
    assert!(
        w.write_operation(&bad, None, None).is_err(),
        "comma in label"
    );
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    // Colliding file stems get distinct files; all three read back.
    let l = Dataset::open(t.join("ds"))
        .and_then(|d| d.read_all(&ReadOptions::default()))
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(l.operations.len(), 3);
    for (x, y) in [&a, &b, &c].into_iter().zip(&l.operations) {
        assert_bits_eq(x, y);
    }
    let mut jw = JsonlWriter::new(Vec::new());
    jw.write(&a).unwrap_or_else(|e| panic!("{e}"));
    assert!(jw.write(&a).is_err(), "duplicate id in JSON Lines");
    let mut bad = op(5, 60);
    bad.strokes.close.time_s[9] = bad.strokes.close.time_s[8];
    assert!(jw.write(&bad).is_err(), "non-increasing time written");
}

#[test]
fn source_opens_either_form_and_says_what_it_expects() {
    let t = Tmp::new("source");
    write_dataset(&t.join("ds"), 1);
    let s = Source::open(t.join("ds"), &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.kind(), SourceKind::Folder);
    assert_eq!(s.size_hint(), SizeHint::Operations(1));
    let s = Source::open(t.join("ds/manifest.csv"), &ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.kind(), SourceKind::Folder);
    std::fs::write(t.join("x.txt"), "hello").unwrap_or_else(|e| panic!("{e}"));
    let e = Source::open(t.join("x.txt"), &ReadOptions::default()).err();
    assert!(e.is_some_and(|e| e.to_string().contains("JSON Lines")));
    let e = Source::open(t.join("nothing"), &ReadOptions::default()).err();
    assert!(e.is_some_and(|e| e.to_string().contains("no such")));
}

// ---------------------------------------------------------------------------------------
// Property tests: arbitrary and mutated bytes give an error or a valid result, never a
// panic; and whatever is accepted satisfies the format's rules.

fn valid_stroke_bytes() -> Vec<u8> {
    let mut v = Vec::new();
    write_stroke_csv(&mut v, &tricky_stroke(7, 55)).unwrap_or_else(|e| panic!("{e}"));
    v
}

fn valid_manifest_bytes() -> Vec<u8> {
    let mut s = String::from("operation_id,door_id,direction,profile_s,label,file\n");
    for k in 0..4 {
        for d in ["open", "close"] {
            s.push_str(&format!(
                "{k},T01-D{k},{d},3.0,normal,strokes/{k}_{d}.csv\n"
            ));
        }
    }
    s.into_bytes()
}

#[derive(Debug, Clone)]
enum Edit {
    Flip(usize, u8),
    Insert(usize, u8),
    Delete(usize),
    Truncate(usize),
}

fn edits() -> impl Strategy<Value = Vec<Edit>> {
    let sep = prop_oneof![
        Just(b','),
        Just(b'\n'),
        Just(b'\r'),
        Just(b'"'),
        Just(b'-'),
        Just(b'e'),
        Just(b'.'),
        Just(b'{'),
        Just(b'}'),
        Just(b'['),
        any::<u8>()
    ];
    let one = prop_oneof![
        (any::<usize>(), sep.clone()).prop_map(|(p, b)| Edit::Flip(p, b)),
        (any::<usize>(), sep).prop_map(|(p, b)| Edit::Insert(p, b)),
        any::<usize>().prop_map(Edit::Delete),
        any::<usize>().prop_map(Edit::Truncate),
    ];
    proptest::collection::vec(one, 1..6)
}

fn apply(mut v: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = v.len().max(1);
        match *e {
            Edit::Flip(p, b) if !v.is_empty() => v[p % n] = b,
            Edit::Insert(p, b) => v.insert(p % (v.len() + 1), b),
            Edit::Delete(p) if !v.is_empty() => {
                v.remove(p % n);
            }
            Edit::Truncate(p) => v.truncate(p % (v.len() + 1)),
            _ => {}
        }
    }
    v
}

fn check_stroke(bytes: &[u8]) {
    let mut s = Stroke::default();
    if parse_stroke_csv(bytes, Path::new("p.csv"), &mut s).is_ok() {
        assert_eq!(s.validate(Operation::MIN_SAMPLES), Ok(()));
    }
}

fn check_manifest(bytes: &[u8]) {
    for opts in [ReadOptions::default(), ReadOptions::skip()] {
        if let Ok(m) = parse_manifest(bytes, Path::new("manifest.csv"), Path::new("ds"), &opts) {
            for e in &m.entries {
                assert!(!e.operation_id.is_empty() && !e.door_id.is_empty());
                assert!(e.profile_s > 0.0 && e.profile_s.is_finite());
                assert!(e.open.starts_with("ds") && e.close.starts_with("ds"));
                assert_ne!(e.open, e.close);
            }
        }
    }
}

fn check_json(bytes: &[u8]) {
    if let Ok(o) = parse_operation_json(bytes) {
        assert_eq!(o.validate(), Ok(()));
    }
    let r = JsonlReader::new(bytes, None);
    for o in r.take(64).flatten() {
        assert_eq!(o.validate(), Ok(()));
    }
}

fn check_tables(bytes: &[u8]) {
    let _ = parse_truth_csv(bytes, Path::new("truth.csv"), None);
    let _ = parse_answers_csv(bytes, Path::new("answers.csv"), None);
    let _ = parse_info_toml(bytes, Path::new("dataset.toml"));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        check_stroke(&bytes);
        check_manifest(&bytes);
        check_json(&bytes);
        check_tables(&bytes);
        let mut with_header = b"time_s,current_a,voltage_v,angle_rad\n".to_vec();
        with_header.extend_from_slice(&bytes);
        check_stroke(&with_header);
    }

    #[test]
    fn mutated_stroke_files_never_panic(e in edits()) {
        check_stroke(&apply(valid_stroke_bytes(), &e));
    }

    #[test]
    fn mutated_manifests_never_panic(e in edits()) {
        check_manifest(&apply(valid_manifest_bytes(), &e));
    }

    #[test]
    fn mutated_json_never_panics(e in edits()) {
        let v = operation_to_json(&op(3, 52)).into_bytes();
        check_json(&apply(v, &e));
    }

    #[test]
    fn stroke_csv_round_trips_any_finite_values(
        seed in any::<u64>(),
        n in Operation::MIN_SAMPLES..120,
    ) {
        let s = tricky_stroke(seed, n);
        let mut bytes = Vec::new();
        write_stroke_csv(&mut bytes, &s).unwrap_or_else(|e| panic!("{e}"));
        let mut back = Stroke::default();
        parse_stroke_csv(&bytes, Path::new("p.csv"), &mut back).unwrap_or_else(|e| panic!("{e}"));
        prop_assert_eq!(s.time_s.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        back.time_s.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(s.current_a.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        back.current_a.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
        prop_assert_eq!(s.voltage_v.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                        back.voltage_v.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
    }
}
