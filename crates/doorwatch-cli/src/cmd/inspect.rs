//! `doorwatch inspect`.

use crate::cmd::common::progress;
use anyhow::Result;
use doorwatch::dataset::{
    DatasetError, DatasetInfo, Direction, ReadOptions, SizeHint, Source, SourceKind,
};
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;

/// Output format of `doorwatch inspect`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum InspectFormat {
    /// Aligned text for people.
    Table,
    /// One JSON document (every problem listed, with file, line and column).
    Json,
}

const LONG_HELP: &str = "\
Reads every operation (in parallel) and checks every rule of the format (docs/format.md):
the exact headers; every value (finite numbers, strictly increasing time, at least 50
samples per stroke); the manifest's pairing of one opening and one closing stroke per
operation, agreeing on door_id, profile_s and label; stroke files that exist inside the
folder; truth.csv, answers.csv and dataset.toml.

Prints the operations read and skipped, the doors, a table of labels x profile settings,
the range of sample periods and stroke lengths, when the operations have them the time
span of `started_at`, the operations per door and the range of `ambient_c`, which
optional files are present, and
every problem with its location (file:line:column: message). Exits with status 1 if there
is any problem, so that it can gate an export pipeline.

Examples:
  doorwatch inspect data/rig-2024-05
  doorwatch inspect ops.jsonl --format json | jq .problems";

/// Arguments of `doorwatch inspect`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder (holding `manifest.csv`) or JSON Lines file (`.jsonl`, `.ndjson`).
    pub path: PathBuf,
    /// `table` for people, `json` for scripts.
    #[arg(long, value_enum, default_value_t = InspectFormat::Table)]
    pub format: InspectFormat,
    /// In the table, list at most this many problems (all are counted; `json` lists all).
    #[arg(long, default_value_t = 50, value_name = "N")]
    pub max_problems: usize,
}

/// One problem found, with its location when known.
#[derive(Debug, Serialize)]
struct Problem {
    operation_id: Option<String>,
    file: Option<String>,
    line: Option<usize>,
    column: Option<usize>,
    /// The full message, location included.
    message: String,
}

impl Problem {
    fn of(operation_id: Option<String>, e: &DatasetError) -> Self {
        Self {
            operation_id,
            file: e.file().map(|p| p.display().to_string()),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        }
    }
    fn text(message: String) -> Self {
        Self {
            operation_id: None,
            file: None,
            line: None,
            column: None,
            message,
        }
    }
}

#[derive(Debug, Serialize, Clone, Copy)]
struct Range {
    min: f64,
    max: f64,
}

impl Range {
    fn add(r: &mut Option<Range>, v: f64) {
        match r {
            Some(r) => {
                r.min = r.min.min(v);
                r.max = r.max.max(v);
            }
            None => *r = Some(Range { min: v, max: v }),
        }
    }
}

#[derive(Debug, Serialize)]
struct TimeSpan {
    /// The earliest `started_at`, RFC 3339 UTC.
    first: String,
    /// The latest `started_at`, RFC 3339 UTC.
    last: String,
    /// `last − first`, s.
    duration_s: f64,
    /// Operations read that have no `started_at`.
    operations_without_time: usize,
}

#[derive(Debug, Serialize)]
struct PerDoor {
    doors: usize,
    min: usize,
    /// The median of the doors' operation counts (the mean of the middle two for an even
    /// number of doors).
    median: f64,
    max: usize,
}

#[derive(Debug, Serialize)]
struct Ambient {
    min: f64,
    max: f64,
    /// Operations read whose `ambient_c` is unknown.
    unknown: usize,
}

/// What `started_at` and `ambient_c` of the operations read add to the summary.
#[derive(Default)]
struct Extras {
    first: Option<jiff::Timestamp>,
    last: Option<jiff::Timestamp>,
    timed: usize,
    ambient: Option<Range>,
    with_ambient: usize,
    per_door: HashMap<String, usize>,
}

impl Extras {
    fn add(&mut self, op: &doorwatch::Operation) {
        *self.per_door.entry(op.door_id.clone()).or_default() += 1;
        if let Some(t) = op.started_at {
            self.timed += 1;
            self.first = Some(self.first.map_or(t, |f| f.min(t)));
            self.last = Some(self.last.map_or(t, |l| l.max(t)));
        }
        if let Some(a) = op.ambient_c {
            self.with_ambient += 1;
            Range::add(&mut self.ambient, a);
        }
    }

    fn finish(self, s: &mut Summary) {
        if let (Some(first), Some(last)) = (self.first, self.last) {
            s.time_span = Some(TimeSpan {
                first: doorwatch::dataset::format_time(first),
                last: doorwatch::dataset::format_time(last),
                duration_s: last.duration_since(first).as_secs_f64(),
                operations_without_time: s.operations - self.timed,
            });
            let mut counts: Vec<usize> = self.per_door.into_values().collect();
            counts.sort_unstable();
            let n = counts.len();
            if n > 0 {
                let median = if n % 2 == 1 {
                    counts[n / 2] as f64
                } else {
                    (counts[n / 2 - 1] + counts[n / 2]) as f64 / 2.0
                };
                s.operations_per_door = Some(PerDoor {
                    doors: n,
                    min: counts[0],
                    median,
                    max: counts[n - 1],
                });
            }
        }
        if let Some(r) = self.ambient {
            s.ambient_c = Some(Ambient {
                min: r.min,
                max: r.max,
                unknown: s.operations - self.with_ambient,
            });
        }
    }
}

/// A duration for people: seconds, minutes, hours or days.
fn fmt_duration(secs: f64) -> String {
    if secs < 120.0 {
        format!("{secs:.0} s")
    } else if secs < 7200.0 {
        format!("{:.1} min", secs / 60.0)
    } else if secs < 172_800.0 {
        format!("{:.1} h", secs / 3600.0)
    } else {
        format!("{:.1} days", secs / 86_400.0)
    }
}

#[derive(Debug, Serialize)]
struct FileSummary {
    present: bool,
    rows: Option<usize>,
    /// Operations (read without problems) the file covers.
    operations_covered: Option<usize>,
}

#[derive(Debug, Serialize)]
struct Summary {
    path: String,
    kind: &'static str,
    ok: bool,
    /// Operations the manifest names (folders only).
    operations_named: Option<usize>,
    /// Operations read without problems.
    operations: usize,
    /// Operations (or manifest rows) left out because of a problem.
    skipped: usize,
    doors: usize,
    door_ids: Vec<String>,
    /// label → profile_s → operations (`(unknown)` for an empty label).
    labels: BTreeMap<String, BTreeMap<String, usize>>,
    profiles_s: Vec<f64>,
    /// Mean sample period of a stroke, min and max over strokes, s.
    sample_period_s: Option<Range>,
    /// Samples per stroke, min and max.
    stroke_samples: Option<Range>,
    /// Stroke duration, min and max, s.
    stroke_duration_s: Option<Range>,
    /// When the operations started (only when some operation has `started_at`).
    #[serde(skip_serializing_if = "Option::is_none")]
    time_span: Option<TimeSpan>,
    /// Operations per door (only when some operation has `started_at`).
    #[serde(skip_serializing_if = "Option::is_none")]
    operations_per_door: Option<PerDoor>,
    /// Ambient temperature, °C (only when some operation has `ambient_c`).
    #[serde(skip_serializing_if = "Option::is_none")]
    ambient_c: Option<Ambient>,
    truth: FileSummary,
    answers: FileSummary,
    info: Option<DatasetInfo>,
    problems: Vec<Problem>,
}

/// Runs `doorwatch inspect`.
pub fn run(args: Args) -> Result<()> {
    let s = summarise(&args);
    match args.format {
        InspectFormat::Json => println!("{}", serde_json::to_string_pretty(&s)?),
        InspectFormat::Table => print_table(&s, args.max_problems),
    }
    if s.ok {
        Ok(())
    } else {
        let n = s.problems.len();
        anyhow::bail!(
            "{n} problem{} found in {}",
            if n == 1 { "" } else { "s" },
            s.path
        )
    }
}

fn summarise(args: &Args) -> Summary {
    let opts = ReadOptions::skip();
    let mut s = Summary {
        path: args.path.display().to_string(),
        kind: "unknown",
        ok: false,
        operations_named: None,
        operations: 0,
        skipped: 0,
        doors: 0,
        door_ids: Vec::new(),
        labels: BTreeMap::new(),
        profiles_s: Vec::new(),
        sample_period_s: None,
        stroke_samples: None,
        stroke_duration_s: None,
        time_span: None,
        operations_per_door: None,
        ambient_c: None,
        truth: FileSummary {
            present: false,
            rows: None,
            operations_covered: None,
        },
        answers: FileSummary {
            present: false,
            rows: None,
            operations_covered: None,
        },
        info: None,
        problems: Vec::new(),
    };
    let src = match Source::open(&args.path, &opts) {
        Ok(src) => src,
        Err(e) => {
            s.problems.push(Problem::of(None, &e));
            return s;
        }
    };
    s.kind = src.kind().as_str();
    if let Some(d) = src.as_folder() {
        s.operations_named = Some(d.operations_named());
    }
    let len = match src.size_hint() {
        SizeHint::Operations(n) | SizeHint::Bytes(n) => n,
    };
    let pb = progress(len, "inspecting");
    let mut doors = BTreeSet::new();
    let mut profiles: Vec<f64> = Vec::new();
    let mut labels_of: HashMap<String, Option<String>> = HashMap::new();
    let mut extras = Extras::default();
    match src.batches(&opts, 256) {
        Err(e) => s.problems.push(Problem::of(None, &e)),
        Ok(mut batches) => {
            while let Some(b) = batches.next() {
                let b = match b {
                    Ok(b) => b,
                    Err(e) => {
                        s.problems.push(Problem::of(None, &e));
                        break;
                    }
                };
                for sk in &b.skipped {
                    s.problems
                        .push(Problem::of(sk.operation_id.clone(), &sk.error));
                }
                s.skipped += b.skipped.len();
                for op in &b.operations {
                    s.operations += 1;
                    extras.add(op);
                    doors.insert(op.door_id.clone());
                    if !profiles.contains(&op.profile_s) {
                        profiles.push(op.profile_s);
                    }
                    let label = op.label.clone().unwrap_or_else(|| "(unknown)".into());
                    *s.labels
                        .entry(label)
                        .or_default()
                        .entry(format!("{:?}", op.profile_s))
                        .or_default() += 1;
                    labels_of.insert(op.operation_id.clone(), op.label.clone());
                    for d in Direction::BOTH {
                        let st = op.strokes.get(d);
                        if let Some(p) = st.sample_period() {
                            Range::add(&mut s.sample_period_s, p);
                        }
                        Range::add(&mut s.stroke_samples, st.len() as f64);
                        if let (Some(a), Some(z)) = (st.time_s.first(), st.time_s.last()) {
                            Range::add(&mut s.stroke_duration_s, z - a);
                        }
                    }
                }
                pb.set_position(batches.position());
            }
        }
    }
    pb.finish_and_clear();
    extras.finish(&mut s);
    profiles.sort_by(f64::total_cmp);
    s.profiles_s = profiles;
    s.doors = doors.len();
    s.door_ids = doors.into_iter().collect();

    if src.kind() == SourceKind::Folder {
        match src.info() {
            Ok(i) => {
                if src.as_folder().is_some_and(|d| d.has_info()) {
                    s.info = Some(i);
                }
            }
            Err(e) => s.problems.push(Problem::of(None, &e)),
        }
        match src.truth() {
            Ok(Some(rows)) => {
                s.truth.present = true;
                s.truth.rows = Some(rows.len());
                let ids: BTreeSet<&str> = rows.iter().map(|t| t.operation_id.as_str()).collect();
                s.truth.operations_covered =
                    Some(ids.iter().filter(|id| labels_of.contains_key(**id)).count());
            }
            Ok(None) => {}
            Err(e) => {
                s.truth.present = true;
                s.problems.push(Problem::of(None, &e));
            }
        }
        match src.answers() {
            Ok(Some(rows)) => {
                s.answers.present = true;
                s.answers.rows = Some(rows.len());
                let mut covered = 0;
                for a in &rows {
                    if let Some(l) = labels_of.get(&a.operation_id) {
                        covered += 1;
                        if let Some(l) = l
                            && *l != a.label
                        {
                            s.problems.push(Problem::text(format!(
                                "answers.csv: operation `{}` is `{}` in answers.csv but `{l}` \
                                 in the manifest",
                                a.operation_id, a.label
                            )));
                        }
                    }
                }
                s.answers.operations_covered = Some(covered);
            }
            Ok(None) => {}
            Err(e) => {
                s.answers.present = true;
                s.problems.push(Problem::of(None, &e));
            }
        }
    }
    if s.operations == 0 && s.problems.is_empty() {
        s.problems
            .push(Problem::text(format!("{}: holds no operations", s.path)));
    }
    s.ok = s.problems.is_empty();
    s
}

fn fmt_range(r: Option<Range>, scale: f64, digits: usize, unit: &str) -> String {
    match r {
        None => "-".into(),
        Some(r) if r.min == r.max => format!("{:.digits$} {unit}", r.min * scale),
        Some(r) => format!(
            "{:.digits$} – {:.digits$} {unit}",
            r.min * scale,
            r.max * scale
        ),
    }
}

fn print_table(s: &Summary, max_problems: usize) {
    if s.kind == "unknown" {
        // Could not even be opened: only the problem is worth printing.
        println!("{:<16}{}", "source", s.path);
        for p in &s.problems {
            println!("\nproblem: {}", p.message);
        }
        return;
    }
    let mut out = String::new();
    let mut line = |k: &str, v: String| out.push_str(&format!("{k:<16}{v}\n"));
    line("source", format!("{} ({})", s.path, s.kind));
    let named = s
        .operations_named
        .map(|n| format!(" of {n} in the manifest"))
        .unwrap_or_default();
    line(
        "operations",
        format!("{} read{named}, {} skipped", s.operations, s.skipped),
    );
    let mut ids: Vec<&str> = s.door_ids.iter().take(8).map(String::as_str).collect();
    if s.door_ids.len() > 8 {
        ids.push("…");
    }
    if s.doors > 0 {
        line("doors", format!("{} ({})", s.doors, ids.join(", ")));
    } else {
        line("doors", "0".into());
    }
    line(
        "sample period",
        fmt_range(s.sample_period_s, 1e3, 4, "ms (mean per stroke)"),
    );
    line(
        "stroke samples",
        fmt_range(s.stroke_samples, 1.0, 0, "samples"),
    );
    line("stroke length", fmt_range(s.stroke_duration_s, 1.0, 3, "s"));
    if let Some(t) = &s.time_span {
        let without = match t.operations_without_time {
            0 => String::new(),
            n => format!("; {n} operation(s) without `started_at`"),
        };
        line(
            "time span",
            format!(
                "{} – {} ({}{without})",
                t.first,
                t.last,
                fmt_duration(t.duration_s)
            ),
        );
    }
    if let Some(p) = &s.operations_per_door {
        line(
            "ops per door",
            format!(
                "min {}, median {}, max {} ({} doors)",
                p.min, p.median, p.max, p.doors
            ),
        );
    }
    if let Some(a) = &s.ambient_c {
        let range = fmt_range(
            Some(Range {
                min: a.min,
                max: a.max,
            }),
            1.0,
            1,
            "°C",
        );
        line("ambient", format!("{range} ({} unknown)", a.unknown));
    }
    let file = |f: &FileSummary, name: &str| -> String {
        if !f.present {
            return "absent".into();
        }
        match (f.rows, f.operations_covered) {
            (Some(r), Some(c)) => format!("{r} rows, covering {c} of the operations read"),
            _ => format!("present but unreadable (see problems); {name}"),
        }
    };
    line("truth.csv", file(&s.truth, "truth"));
    line("answers.csv", file(&s.answers, "answers"));
    let info = match &s.info {
        None => "absent".into(),
        Some(i) => {
            let kt = i
                .torque_constant
                .map_or("torque_constant not set".into(), |k| {
                    format!("torque_constant = {k} N m/A")
                });
            match &i.source {
                Some(src) => format!("{kt}; source = {src:?}"),
                None => kt,
            }
        }
    };
    if s.kind == "folder" {
        line("dataset.toml", info);
    }
    if !s.labels.is_empty() {
        out.push_str("\noperations by label × profile_s (s):\n");
        let cols: Vec<String> = s.profiles_s.iter().map(|p| format!("{p:?}")).collect();
        let w0 = s
            .labels
            .keys()
            .map(|k| k.chars().count())
            .max()
            .unwrap_or(5)
            .max(5);
        let mut head = format!("  {:<w0$}", "label");
        for c in &cols {
            head.push_str(&format!(" {c:>7}"));
        }
        head.push_str(&format!(" {:>7}\n", "total"));
        out.push_str(&head);
        for (label, by) in &s.labels {
            let mut row = format!("  {label:<w0$}");
            let mut total = 0;
            for c in &cols {
                let n = by.get(c).copied().unwrap_or(0);
                total += n;
                row.push_str(&format!(" {n:>7}"));
            }
            row.push_str(&format!(" {total:>7}\n"));
            out.push_str(&row);
        }
    }
    if s.problems.is_empty() {
        out.push_str("\nno problems found\n");
    } else {
        out.push_str(&format!("\n{} problem(s):\n", s.problems.len()));
        for p in s.problems.iter().take(max_problems) {
            out.push_str(&format!("  {}\n", p.message));
        }
        if s.problems.len() > max_problems {
            out.push_str(&format!(
                "  … and {} more (--max-problems N, or --format json for all)\n",
                s.problems.len() - max_problems
            ));
        }
    }
    print!("{out}");
}
