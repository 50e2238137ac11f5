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
        started_at: None,
        ambient_c: None,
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

// =======================================================================================
// Fleet archives (dataset/archive.rs, dataset/parquet.rs): a folder of datasets as one
// source, the resumable work stream, and the Parquet layout.
// =======================================================================================

/// Writes operations `from..from + n` (ids `op-k`) as a dataset folder with truth and
/// the torque constant `kt`.
fn write_member(dir: &Path, from: usize, n: usize, kt: Option<f64>) -> Vec<Operation> {
    let mut w = DatasetWriter::create(dir).unwrap_or_else(|e| panic!("{e}"));
    if kt.is_some() {
        w.write_info(&DatasetInfo {
            torque_constant: kt,
            source: Some(format!("member {from}")),
        })
        .unwrap_or_else(|e| panic!("{e}"));
    }
    let ops: Vec<Operation> = (from..from + n)
        .map(|k| op(k, Operation::MIN_SAMPLES + 1))
        .collect();
    for o in &ops {
        w.write_operation(o, Some(&truth_of(o)), None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    ops
}

fn write_jsonl(path: &Path, ops: &[Operation]) {
    let mut w = JsonlWriter::create(path).unwrap_or_else(|e| panic!("{e}"));
    for o in ops {
        w.write(o).unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
}

/// An archive: `b-day/T01` (a nested folder), `a.jsonl`, `c` (a folder), a README and a
/// hidden file. Returns the operations in archive (name) order.
fn write_archive(root: &Path) -> Vec<Operation> {
    let t01 = write_member(&root.join("b-day/T01"), 0, 5, Some(0.12));
    let jl: Vec<Operation> = (100..104).map(|k| op(k, Operation::MIN_SAMPLES)).collect();
    write_jsonl(&root.join("a.jsonl"), &jl);
    let c = write_member(&root.join("c"), 200, 3, Some(0.12));
    std::fs::write(root.join("README.txt"), "not a dataset").unwrap_or_else(|e| panic!("{e}"));
    std::fs::write(root.join(".hidden"), "x").unwrap_or_else(|e| panic!("{e}"));
    std::fs::create_dir_all(root.join("empty")).unwrap_or_else(|e| panic!("{e}"));
    jl.into_iter().chain(t01).chain(c).collect()
}

/// Every operation of `src` from `start`, with the cursor after each unit of work.
fn stream_from(src: &Source, opts: &ReadOptions, start: Cursor) -> (Vec<Operation>, Vec<Cursor>) {
    let mut r = WorkReader::new(src, opts, start).unwrap_or_else(|e| panic!("{e}"));
    let parts = r.parts().to_vec();
    let mut s = WorkScratch::default();
    let (mut ops, mut cursors) = (Vec::new(), Vec::new());
    while let Some(w) = r.next_work() {
        let w = w.unwrap_or_else(|e| panic!("{e}"));
        read_work(&parts, &w, opts, &mut s, &mut |o| {
            ops.push(o.unwrap_or_else(|s| panic!("{}", s.error)).clone())
        })
        .unwrap_or_else(|e| panic!("{e}"));
        cursors.push(w.end);
    }
    (ops, cursors)
}

#[test]
fn archive_reads_its_members_in_name_order_and_lists_what_it_ignores() {
    let t = Tmp::new("archive");
    let want = write_archive(&t.0);
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(src.kind(), SourceKind::Archive);
    let a = src.as_archive().expect("archive");
    let names: Vec<&str> = a.members().iter().map(|m| m.name()).collect();
    assert_eq!(names, ["a.jsonl", "b-day/T01", "c"]);
    let ignored: Vec<String> = a
        .ignored()
        .iter()
        .map(|p| {
            p.file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default()
        })
        .collect();
    assert_eq!(
        ignored,
        [".hidden", "README.txt"],
        "the empty folder holds nothing"
    );
    // A JSON Lines member: progress in bytes, over every member.
    let SizeHint::Bytes(total) = src.size_hint() else {
        panic!("expected a byte count with a JSON Lines member")
    };
    let got = src
        .read_all(&ReadOptions::default())
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(got.skipped.is_empty());
    assert_eq!(got.operations.len(), want.len());
    for (a, b) in got.operations.iter().zip(&want) {
        assert_bits_eq(a, b);
    }
    // The work stream gives the same operations; progress grows to the total.
    let (ops, cursors) = stream_from(&src, &ReadOptions::default(), Cursor::default());
    assert_eq!(ops.len(), want.len());
    let progress: Vec<u64> = cursors.iter().map(|c| src.progress_at(c)).collect();
    assert!(progress.windows(2).all(|w| w[0] <= w[1]), "{progress:?}");
    assert_eq!(progress.last().copied(), Some(total));
    // Only folders: progress in operations.
    std::fs::remove_file(t.join("a.jsonl")).unwrap_or_else(|e| panic!("{e}"));
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(src.size_hint(), SizeHint::Operations(8));
    // Batches of the archive report their position in operations.
    let mut b = src
        .batches(&ReadOptions::default(), 3)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut seen = 0;
    while let Some(x) = b.next() {
        seen += x.unwrap_or_else(|e| panic!("{e}")).operations.len();
        assert_eq!(b.position(), seen as u64);
    }
    assert_eq!(seen, 8);
}

#[test]
fn a_work_stream_resumed_from_any_cursor_gives_exactly_the_rest() {
    let t = Tmp::new("resume");
    let want = write_archive(&t.0);
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let (all, cursors) = stream_from(&src, &ReadOptions::default(), Cursor::default());
    assert_eq!(all.len(), want.len());
    // One operation per unit here (no Parquet): after unit k come operations k+1...
    for (k, c) in cursors.iter().enumerate() {
        let (rest, _) = stream_from(&src, &ReadOptions::default(), *c);
        assert_eq!(rest.len(), all.len() - k - 1, "from cursor {c:?}");
        for (a, b) in rest.iter().zip(&all[k + 1..]) {
            assert_bits_eq(a, b);
        }
    }
    // A cursor that does not fit the source is refused, with what is wrong.
    let bad = Cursor {
        part: 9,
        ..Cursor::default()
    };
    let e = WorkReader::new(&src, &ReadOptions::default(), bad)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("cannot resume"), "{e}");
    let bad = Cursor {
        part: 1,
        pos: 99,
        ..Cursor::default()
    };
    let e = WorkReader::new(&src, &ReadOptions::default(), bad)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("beyond the end"), "{e}");
}

#[test]
fn bad_operations_in_an_archive_are_located_and_skipped_or_stop_the_run() {
    let t = Tmp::new("archive-bad");
    write_archive(&t.0);
    // Line 3 of the JSON Lines member is broken; a stroke file of `c` too.
    let jl = t.join("a.jsonl");
    let text = std::fs::read_to_string(&jl).unwrap_or_else(|e| panic!("{e}"));
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[2] = lines[2].replacen("\"door_id\"", "\"dor_id\"", 1);
    std::fs::write(&jl, lines.join("\n") + "\n").unwrap_or_else(|e| panic!("{e}"));
    let c = Dataset::open(t.join("c")).unwrap_or_else(|e| panic!("{e}"));
    set_stroke_line(&c.entries()[1].close, 7, "0.1,x,0,0");

    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let e = src
        .read_all(&ReadOptions::default())
        .expect_err("fail mode stops");
    assert_at(&e, "a.jsonl", 3, None, "dor_id");

    let skip = ReadOptions::skip();
    let src = Source::open(&t.0, &skip).unwrap_or_else(|e| panic!("{e}"));
    let got = src.read_all(&skip).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(got.operations.len(), 12 - 2);
    assert_eq!(got.skipped.len(), 2, "each bad operation reported once");
    assert_eq!(got.skipped[0].operation_id.as_deref(), Some("op-102"));
    assert_at(&got.skipped[0].error, "a.jsonl", 3, None, "dor_id");
    assert_eq!(got.skipped[1].operation_id.as_deref(), Some("op-201"));
    assert_at(&got.skipped[1].error, "op-201_close.csv", 7, Some(2), "");
}

#[test]
fn archive_settings_truth_and_emptiness_are_checked() {
    let t = Tmp::new("archive-info");
    write_member(&t.join("x"), 0, 2, Some(0.12));
    write_member(&t.join("y"), 10, 2, Some(0.12));
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let info = src.info().unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(info.torque_constant, Some(0.12));
    let truth = src
        .truth()
        .unwrap_or_else(|e| panic!("{e}"))
        .expect("truth");
    assert_eq!(truth.len(), 8, "the members' truth rows together");
    // Another torque constant: the archive has none, and says which members differ.
    write_member(&t.join("z"), 20, 1, Some(0.5));
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let e = src.info().expect_err("differ");
    assert!(
        e.to_string().contains("`x`") && e.to_string().contains("`z`"),
        "{e}"
    );
    // The same operation in two members: truth cannot be matched.
    write_member(&t.join("w"), 0, 1, Some(0.12));
    let src = Source::open(&t.0, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let e = src.truth().expect_err("ambiguous");
    assert!(e.to_string().contains("op-0"), "{e}");
    // A folder without datasets is neither a dataset nor an archive.
    let empty = Tmp::new("archive-empty");
    std::fs::write(empty.join("notes.txt"), "x").unwrap_or_else(|e| panic!("{e}"));
    let e = Source::open(&empty.0, &ReadOptions::default()).expect_err("empty");
    assert!(e.to_string().contains("no dataset inside"), "{e}");
    // A member that cannot be opened names itself.
    std::fs::write(t.join("y/manifest.csv"), "bad header\n").unwrap_or_else(|e| panic!("{e}"));
    let e = Source::open(&t.0, &ReadOptions::default()).expect_err("bad member");
    assert!(e.to_string().contains("manifest.csv"), "{e}");
}

#[cfg(not(feature = "parquet"))]
#[test]
fn parquet_without_the_feature_says_how_to_get_it() {
    let t = Tmp::new("pq-off");
    std::fs::write(t.join("a.parquet"), b"PAR1").unwrap_or_else(|e| panic!("{e}"));
    let e = Source::open(t.join("a.parquet"), &ReadOptions::default()).expect_err("off");
    assert!(e.to_string().contains("--features parquet"), "{e}");
}

#[cfg(feature = "parquet")]
pub(crate) mod parquet_archive {
    use super::*;
    use arrow_array::{ArrayRef, Float64Array, Int64Array, RecordBatch, StringArray};
    use arrow_schema::{DataType, Field, Schema};
    use std::sync::Arc;

    fn write_pq(path: &Path, ops: &[Operation], per_group: usize, info: Option<&DatasetInfo>) {
        let mut w = ParquetWriter::create(
            path,
            info,
            ParquetWriteOptions {
                operations_per_group: per_group,
            },
        )
        .unwrap_or_else(|e| panic!("{e}"));
        for o in ops {
            w.write(o).unwrap_or_else(|e| panic!("{e}"));
        }
        assert_eq!(w.operations(), ops.len());
        w.finish().unwrap_or_else(|e| panic!("{e}"));
    }

    #[test]
    fn parquet_round_trip_is_bit_exact_and_resumable_by_row_group() {
        let t = Tmp::new("pq");
        let ops: Vec<Operation> = (0..11).map(|k| op(k, Operation::MIN_SAMPLES + 5)).collect();
        let info = DatasetInfo {
            torque_constant: Some(0.2024),
            source: Some("tests".into()),
        };
        let path = t.join("fleet.parquet");
        write_pq(&path, &ops, 4, Some(&info));
        let src = Source::open(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(src.kind(), SourceKind::Parquet);
        assert_eq!(src.size_hint(), SizeHint::Operations(11));
        assert_eq!(src.info().unwrap_or_else(|e| panic!("{e}")), info);
        let got = src
            .read_all(&ReadOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got.operations.len(), ops.len());
        for (a, b) in got.operations.iter().zip(&ops) {
            assert_bits_eq(a, b);
        }
        // Row groups of 4 operations: 4 + 4 + 3; a resume from each boundary.
        let (all, cursors) = stream_from(&src, &ReadOptions::default(), Cursor::default());
        assert_eq!(cursors.len(), 3);
        let progress: Vec<u64> = cursors.iter().map(|c| src.progress_at(c)).collect();
        assert_eq!(progress, [4, 8, 11]);
        for (k, c) in cursors.iter().enumerate() {
            let (rest, _) = stream_from(&src, &ReadOptions::default(), *c);
            assert_eq!(rest.len(), all.len() - [4, 8, 11][k]);
        }
        // Parquet → folder → the same bits; and inside an archive.
        std::fs::create_dir_all(t.join("arch")).unwrap_or_else(|e| panic!("{e}"));
        std::fs::rename(&path, t.join("arch/b.parquet")).unwrap_or_else(|e| panic!("{e}"));
        write_jsonl(&t.join("arch/a.jsonl"), &[op(50, Operation::MIN_SAMPLES)]);
        let src =
            Source::open(t.join("arch"), &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let got = src
            .read_all(&ReadOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got.operations.len(), 12);
        for (a, b) in got.operations[1..].iter().zip(&ops) {
            assert_bits_eq(a, b);
        }
        let (_, cursors) = stream_from(&src, &ReadOptions::default(), Cursor::default());
        let SizeHint::Bytes(total) = src.size_hint() else {
            panic!("bytes with a JSON Lines member")
        };
        assert_eq!(src.progress_at(cursors.last().expect("cursor")), total);
    }

    /// A file written with plain Arrow (as another tool would), one column changed by
    /// `edit` (also used by tests/timed.rs).
    pub(crate) fn foreign(
        path: &Path,
        rows: &[(&str, &str, f64)],
        edit: impl Fn(&mut Vec<Field>, &mut Vec<ArrayRef>),
    ) {
        let n = rows.len();
        let s = tricky_stroke(7, Operation::MIN_SAMPLES);
        let list = |v: &Vec<f64>| -> ArrayRef {
            let mut b =
                arrow_array::builder::ListBuilder::new(arrow_array::builder::Float64Builder::new());
            for _ in 0..n {
                b.values().append_slice(v);
                b.append(true);
            }
            Arc::new(b.finish())
        };
        let mut fields = vec![
            Field::new("operation_id", DataType::Utf8, false),
            Field::new("door_id", DataType::Utf8, false),
            Field::new("direction", DataType::Utf8, false),
            Field::new("profile_s", DataType::Float64, false),
            Field::new("label", DataType::Utf8, true),
        ];
        let item = || DataType::List(Arc::new(Field::new("item", DataType::Float64, true)));
        for c in ["time_s", "current_a", "voltage_v", "angle_rad"] {
            fields.push(Field::new(c, item(), false));
        }
        let mut cols: Vec<ArrayRef> = vec![
            Arc::new(StringArray::from(
                rows.iter().map(|r| r.0).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(vec!["D1"; n])),
            Arc::new(StringArray::from(
                rows.iter().map(|r| r.1).collect::<Vec<_>>(),
            )),
            Arc::new(Float64Array::from(
                rows.iter().map(|r| r.2).collect::<Vec<_>>(),
            )),
            Arc::new(StringArray::from(vec![None::<&str>; n])),
            list(&s.time_s),
            list(&s.current_a),
            list(&s.voltage_v),
            list(&s.angle_rad),
        ];
        edit(&mut fields, &mut cols);
        let schema = Arc::new(Schema::new(fields));
        let batch = RecordBatch::try_new(schema.clone(), cols).unwrap_or_else(|e| panic!("{e}"));
        let f = std::fs::File::create(path).unwrap_or_else(|e| panic!("{e}"));
        let mut w =
            parquet::arrow::ArrowWriter::try_new(f, schema, None).unwrap_or_else(|e| panic!("{e}"));
        w.write(&batch).unwrap_or_else(|e| panic!("{e}"));
        w.close().unwrap_or_else(|e| panic!("{e}"));
    }

    #[test]
    fn foreign_parquet_files_are_read_or_refused_with_the_reason() {
        let t = Tmp::new("pq-foreign");
        let good = [
            ("1", "open", 3.0),
            ("1", "close", 3.0),
            ("2", "close", 2.5),
            ("2", "open", 2.5),
        ];
        // Written by plain Arrow with nullable list items, plus an extra column.
        let p = t.join("extra.parquet");
        foreign(&p, &good, |f, c| {
            f.push(Field::new("train", DataType::Int64, false));
            c.push(Arc::new(Int64Array::from(vec![7; 4])));
        });
        let src = Source::open(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let got = src
            .read_all(&ReadOptions::default())
            .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(got.operations.len(), 2, "either stroke order");
        assert_eq!(got.operations[1].operation_id, "2");
        let Source::Parquet(q) = &src else {
            panic!("parquet")
        };
        assert_eq!(q.ignored_columns(), ["train"]);

        // A missing column, a wrong type: refused at opening, naming the column.
        let p = t.join("missing.parquet");
        foreign(&p, &good, |f, c| {
            f.remove(3);
            c.remove(3);
        });
        let e = Source::open(&p, &ReadOptions::default()).expect_err("missing");
        assert!(e.to_string().contains("no column `profile_s`"), "{e}");
        let p = t.join("type.parquet");
        foreign(&p, &good, |f, c| {
            f[3] = Field::new("profile_s", DataType::Int64, false);
            c[3] = Arc::new(Int64Array::from(vec![3; 4]));
        });
        let e = Source::open(&p, &ReadOptions::default()).expect_err("type");
        assert!(
            e.to_string()
                .contains("`profile_s` is Int64, expected Float64"),
            "{e}"
        );

        // Rows that do not pair up: located by row, skipped or stopping the reading.
        let p = t.join("pairs.parquet");
        let rows = [
            ("1", "open", 3.0),
            ("2", "open", 3.0),
            ("2", "close", 3.0),
            ("3", "open", 3.0),
            ("3", "open", 3.0),
            ("4", "open", 3.0),
            ("4", "close", 2.5),
            ("5", "sideways", 3.0),
            ("5", "close", 3.0),
            ("6", "open", 4.0),
            ("6", "close", 4.0),
        ];
        foreign(&p, &rows, |_, _| {});
        let src = Source::open(&p, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
        let e = src
            .read_all(&ReadOptions::default())
            .expect_err("fail mode");
        assert!(e.to_string().contains("row 1 (operation `1`)"), "{e}");
        assert!(e.to_string().contains("no partner"), "{e}");
        let got = src
            .read_all(&ReadOptions::skip())
            .unwrap_or_else(|e| panic!("{e}"));
        let kept: Vec<&str> = got
            .operations
            .iter()
            .map(|o| o.operation_id.as_str())
            .collect();
        assert_eq!(kept, ["2", "6"]);
        let why: Vec<String> = got.skipped.iter().map(|s| s.error.to_string()).collect();
        let ids: Vec<Option<&str>> = got
            .skipped
            .iter()
            .map(|s| s.operation_id.as_deref())
            .collect();
        assert_eq!(
            ids,
            [Some("1"), Some("3"), Some("4"), Some("5")],
            "{why:#?}"
        );
        assert!(why[1].contains("both strokes are `open`"), "{}", why[1]);
        assert!(why[2].contains("`profile_s` differs"), "{}", why[2]);
        assert!(
            why[3].contains("row 8") && why[3].contains("`direction`"),
            "{}",
            why[3]
        );
    }
}
