//! `doorwatch diagnose`: one diagnosis per operation with a trained model.

use super::common::{
    Format, check_streaming, csv_field, describe_skip, load_model, note_unread, num, open_source,
    parse_method, report_skipped, with_threads,
};
use crate::fleet::{self, Rows, Tally};
use anyhow::bail;
use doorwatch::Operation;
use doorwatch::batch::{Event, Job, Sink};
use doorwatch::dataset::{ReadOptions, Source, SourceKind, Work};
use doorwatch::diagnose::{Diagnosis, DoorModel, Method, Scratch, Verdict};
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;

const LONG_HELP: &str = "\
Each operation (an opening and a closing stroke) goes through the model's three stages: \
J, α, β of both strokes (LIF + least squares, the model's estimation settings and \
torque constant), the six relative offsets against the healthy reference of the \
operation's open/close setting (Table 2 order J_c, alpha_c, beta_c, J_o, alpha_o, \
beta_o), PCA monitoring (SPE, T², φ against the model's limits), and — only when the \
PCA raises an alarm — fault identification by the model's method (`signature` by \
default; `--method` picks another trained one).

verdict: `healthy` (class `normal`), `fault` (class `roller`, `nut`, another trained \
class, or `unknown` when no trained class explains it), or `undetermined` (a stroke \
that cannot be estimated or whose window does not identify the parameters; `reason` \
says why). Every operation gets a row; operations that cannot even be read stop the \
run, or with --skip-bad are reported on stderr and counted.

CSV columns: operation_id, door_id, profile_s, verdict, class, method, the six \
parameters, the six offsets (R_…), spe, t2, phi, spe_limit, t2_limit, phi_limit, \
top_contributor (largest reconstruction-based contribution), rules (matched rules or \
class distances, ` | `-separated), reason. `--format jsonl` writes the full diagnosis \
objects the service answers (with the contributions).

A fleet archive (a folder of dataset folders, or a Parquet archive, docs/format.md) or \
--out FILE streams: bounded memory, all cores, a progress bar with rate and ETA, rows in \
input order (archives: with a leading `dataset` column), and a journal (FILE.journal) so \
that an interrupted --out run goes on with --resume without redoing finished work. \
Streaming writes csv or jsonl.

A history — a dataset folder whose every operation has `started_at` (--history auto) — \
is diagnosed door by door in time order with per-door state: each door's first \
--commissioning-ops operations make its own healthy reference (`door_state = \
commissioning`, verdicts from the fleet model and the spread between doors), then it \
is judged against itself, temperature compensated (`ambient_c`), its reference \
following slow healthy drift at a bounded rate, with a health index, its trend and a \
prognosis. Maintenance events (--events FILE, default the dataset's events.csv) \
re-commission a door. A model without a fleet calibration is calibrated from the \
history's commissioning operations first (--calibrate auto; `doorwatch calibrate` \
keeps one). Extra CSV columns: started_at, door_state, operations_in_reference, \
health_index, trend (per operation), ops_to_limit, days_to_limit, days_lo, days_hi \
(90 % interval). --history off judges every operation on its own.

The method is described in docs/pipeline.md.

  doorwatch diagnose rig/ --model model.json > diagnoses.csv
  doorwatch diagnose fleet-archive/ --model model.json --out diagnoses.csv   # Ctrl-C, then:
  doorwatch diagnose fleet-archive/ --model model.json --out diagnoses.csv --resume
  doorwatch diagnose rig/ --model model.json --format table
  doorwatch diagnose ops.jsonl --model model.json --method paper --format jsonl";

/// Arguments of `doorwatch diagnose`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder or JSON Lines file.
    pub dataset: PathBuf,
    /// The trained model (`doorwatch train ... --out MODEL.json`).
    #[arg(long)]
    pub model: PathBuf,
    /// Identification method for `class`: best (= signature), signature, paper or
    /// centroid. Default: the model's.
    #[arg(long, value_parser = parse_method)]
    pub method: Option<Method>,
    /// Output format: csv, table, jsonl or json.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
    /// Skip (and report on stderr) operations that cannot be read, instead of stopping.
    #[arg(long)]
    pub skip_bad: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the rows to FILE (csv or jsonl), streaming with bounded memory and a
    /// journal (FILE.journal) so that an interrupted run can be resumed with --resume.
    /// Archives (folders of datasets, Parquet files) always stream.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Go on with an interrupted `--out FILE` run: keep the rows it finished, do the rest.
    #[arg(long, requires = "out")]
    pub resume: bool,
    /// Replace an existing --out FILE (or discard an interrupted run of it).
    #[arg(long, requires = "out", conflicts_with = "resume")]
    pub force: bool,
    /// Seconds between checkpoints of the --out journal (0: after every round).
    #[arg(long, value_name = "SECONDS", default_value_t = 2.0)]
    pub checkpoint: f64,
    /// Per-door state on a history (see docs/pipeline.md, "Doors in a fleet").
    #[command(flatten)]
    pub history: super::history::HistoryArgs,
}

/// `doorwatch diagnose`'s job: the diagnosis of one operation.
pub(crate) struct DiagnoseJob<'a> {
    pub model: &'a DoorModel,
}

impl Job for DiagnoseJob<'_> {
    type Scratch = Scratch;
    type Output = Diagnosis;

    fn scratch(&self) -> Scratch {
        Scratch::new()
    }

    fn process(&self, op: &Operation, scratch: &mut Scratch) -> Diagnosis {
        self.model.diagnose_with(op, scratch)
    }
}

/// The CSV header of `doorwatch diagnose`.
pub(crate) fn csv_header() -> String {
    doorwatch::diagnose::Diagnosis::csv_columns().join(",")
}

/// One CSV row of `doorwatch diagnose`.
pub(crate) fn csv_row(d: &Diagnosis) -> String {
    let mut f = vec![
        csv_field(&d.operation_id),
        csv_field(&d.door_id),
        num(Some(d.profile_s)),
        d.verdict.as_str().to_string(),
        csv_field(&d.class),
        csv_field(&d.method),
    ];
    let p = d.params.map(|p| p.to_array());
    for k in 0..6 {
        f.push(num(p.map(|a| a[k])));
    }
    for k in 0..6 {
        f.push(num(d.offsets.map(|a| a[k])));
    }
    f.push(num(d.spe));
    f.push(num(d.t2));
    f.push(num(d.phi));
    f.push(num(Some(d.limits.spe)));
    f.push(num(Some(d.limits.t2)));
    f.push(num(Some(d.limits.phi)));
    f.push(csv_field(d.top_contributor.as_deref().unwrap_or("")));
    f.push(csv_field(&d.rules.join(" | ")));
    f.push(csv_field(d.reason.as_deref().unwrap_or("")));
    f.join(",")
}

fn table_header() -> String {
    format!(
        "{:<12} {:<10} {:>5}  {:<12} {:<10} {:>10} {:>10} {:<9}  {}",
        "operation", "door", "O/C s", "verdict", "class", "SPE/lim", "T²/lim", "top", "remark"
    )
}

fn table_row(d: &Diagnosis) -> String {
    let ratio = |v: Option<f64>, l: f64| v.map_or("-".to_string(), |v| format!("{:.2}", v / l));
    let remark = d
        .reason
        .clone()
        .or_else(|| d.rules.first().cloned())
        .unwrap_or_default();
    format!(
        "{:<12} {:<10} {:>5}  {:<12} {:<10} {:>10} {:>10} {:<9}  {}",
        d.operation_id,
        d.door_id,
        d.profile_s,
        d.verdict.as_str(),
        d.class,
        ratio(d.spe, d.limits.spe),
        ratio(d.t2, d.limits.t2),
        d.top_contributor.as_deref().unwrap_or("-"),
        remark
    )
}

/// Runs `doorwatch diagnose`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.threads;
    with_threads(threads, move || run_inner(args))
}

/// The rows of a streaming `doorwatch diagnose` (csv or jsonl): one per operation.
struct DiagnoseRows<'a> {
    model: &'a DoorModel,
    format: Format,
    /// A digest of the model file's content, for `--resume`.
    model_digest: u64,
}

impl Rows<Diagnosis> for DiagnoseRows<'_> {
    fn header(&self, with_dataset: bool) -> String {
        match self.format {
            Format::Csv => format!(
                "{}{}\n",
                if with_dataset { "dataset," } else { "" },
                csv_header()
            ),
            _ => String::new(),
        }
    }

    fn write(&self, d: &Diagnosis, dataset: Option<&str>, out: &mut Vec<u8>) -> Tally {
        if self.format == Format::Csv {
            if let Some(ds) = dataset {
                out.extend_from_slice(csv_field(ds).as_bytes());
                out.push(b',');
            }
            out.extend_from_slice(csv_row(d).as_bytes());
        } else {
            let mut v = serde_json::to_value(d).unwrap_or_default();
            if let (Some(ds), Some(m)) = (dataset, v.as_object_mut()) {
                m.insert("dataset".into(), serde_json::json!(ds));
            }
            out.extend_from_slice(v.to_string().as_bytes());
        }
        out.push(b'\n');
        Tally {
            rows: 1,
            failed: u64::from(d.verdict == Verdict::Undetermined),
            ..Tally::default()
        }
    }

    fn fingerprint(&self) -> String {
        format!(
            "doorwatch {} diagnose; format {:?}; method {}; model digest {:016x}",
            env!("CARGO_PKG_VERSION"),
            self.format,
            self.model.method(),
            self.model_digest
        )
    }
}

/// `diagnose` over an archive, a Parquet file, or with `--out`: the fleet runner.
fn run_streaming(
    args: &Args,
    source: &Source,
    opts: &ReadOptions,
    model: &DoorModel,
) -> anyhow::Result<()> {
    check_streaming(args.format, args.checkpoint)?;
    note_unread(source);
    // The model's own serialisation (settings, references, limits, rules) and the
    // method chosen: a resumed run must use the same model.
    let model_digest = {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        model.to_json().hash(&mut h);
        h.finish()
    };
    let rows = DiagnoseRows {
        model,
        format: args.format,
        model_digest,
    };
    let output = fleet::Output {
        path: args.out.clone(),
        resume: args.resume,
        force: args.force,
        checkpoint: std::time::Duration::from_secs_f64(args.checkpoint),
    };
    let summary = fleet::run(
        source,
        opts,
        &DiagnoseJob { model },
        &rows,
        &output,
        "diagnose",
    )?;
    fleet::report(&summary, &output, "diagnose");
    if summary.tally.rows == 0 {
        bail!("no operations to diagnose");
    }
    Ok(())
}

/// The rows of `doorwatch diagnose` on standard output, in any format, and the counts
/// of verdicts and classes.
struct Printed<W> {
    out: W,
    format: Format,
    counts: HashMap<(Verdict, String), usize>,
    first: bool,
    problems: Vec<String>,
}

impl<W: Write> Sink<Work, Diagnosis> for Printed<W> {
    type Error = anyhow::Error;

    fn unit(&mut self, _: &Work, events: Vec<Event<Diagnosis>>) -> anyhow::Result<()> {
        for e in events {
            let d = match e {
                Event::Output(d) => d,
                Event::Skipped(s) => {
                    self.problems.push(describe_skip(None, &s));
                    continue;
                }
            };
            let out = &mut self.out;
            match self.format {
                Format::Csv => writeln!(out, "{}", csv_row(&d))?,
                Format::Table => writeln!(out, "{}", table_row(&d))?,
                Format::Jsonl => writeln!(out, "{}", serde_json::to_string(&d)?)?,
                Format::Json => {
                    if !self.first {
                        write!(out, ",")?;
                    }
                    write!(out, "\n{}", serde_json::to_string(&d)?)?;
                }
            }
            self.first = false;
            *self.counts.entry((d.verdict, d.class)).or_default() += 1;
        }
        Ok(())
    }
}

fn run_inner(args: Args) -> anyhow::Result<()> {
    let model = load_model(&args.model, args.method)?;
    let (source, opts) = open_source(&args.dataset, args.skip_bad)?;
    if super::history::is_history(&source, args.history.history)? {
        if args.resume {
            bail!("--resume: a history is diagnosed in one pass (run it again without --resume)");
        }
        return super::history::diagnose(
            model,
            &source,
            &opts,
            &args.history,
            args.format,
            args.out.as_deref(),
        );
    }
    if args.out.is_some() || matches!(source.kind(), SourceKind::Archive | SourceKind::Parquet) {
        return run_streaming(&args, &source, &opts, &model);
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match args.format {
        Format::Csv => writeln!(out, "{}", csv_header())?,
        Format::Table => writeln!(out, "{}", table_header())?,
        Format::Json => write!(out, "[")?,
        Format::Jsonl => {}
    }
    let mut printed = Printed {
        out,
        format: args.format,
        counts: HashMap::new(),
        first: true,
        problems: Vec::new(),
    };
    let job = DiagnoseJob { model: &model };
    let r = fleet::run_plain(&source, &opts, &job, &mut printed, "diagnose");
    // The rows before an operation that cannot be read are kept.
    printed.out.flush()?;
    r?;
    let Printed {
        mut out,
        counts,
        problems,
        ..
    } = printed;
    if args.format == Format::Json {
        writeln!(out, "\n]")?;
    }
    out.flush()?;
    report_skipped(&opts, &problems);
    let mut keys: Vec<_> = counts.into_iter().collect();
    keys.sort_by(|a, b| (a.0.0.as_str(), &a.0.1).cmp(&(b.0.0.as_str(), &b.0.1)));
    let total: usize = keys.iter().map(|k| k.1).sum();
    let summary: Vec<String> = keys
        .iter()
        .map(|((v, c), n)| format!("{} {c} {n}", v.as_str()))
        .collect();
    eprintln!(
        "diagnosed {total} operation(s) with `{}`: {}",
        model.method(),
        if summary.is_empty() {
            "none".to_string()
        } else {
            summary.join(", ")
        }
    );
    Ok(())
}
