//! `doorwatch diagnose`: one diagnosis per operation with a trained model; and the
//! helpers `train`, `evaluate` and `demo` share (reading with a progress bar, labels,
//! the torque constant, CSV quoting).

use super::common::{Format, source_progress};
use crate::fleet::{self, Job, Tally};
use anyhow::{Context, bail};
use doorwatch::Operation;
use doorwatch::dataset::{
    Answer, DatasetError, OnError, ReadOptions, ReadScratch, Source, SourceKind, parse_answers_csv,
    read_file_into,
};
use doorwatch::diagnose::{
    Diagnosis, DoorModel, Method, MethodOutcome, OperationParams, Scratch, Verdict,
};
use indicatif::ProgressBar;
use rayon::prelude::*;
use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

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
}

pub(crate) fn parse_method(s: &str) -> Result<Method, String> {
    s.parse()
}

/// Runs `f` on a rayon pool of `threads` threads (the global pool when `None`).
pub(crate) fn with_threads<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> anyhow::Result<T> + Send,
) -> anyhow::Result<T> {
    match threads {
        None => f(),
        Some(0) => bail!("--threads must be at least 1"),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .context("cannot start the worker threads")?
            .install(f),
    }
}

/// Opens a dataset (folder or JSON Lines) with the read options of `--skip-bad`.
pub(crate) fn open_source(path: &Path, skip_bad: bool) -> anyhow::Result<(Source, ReadOptions)> {
    let opts = if skip_bad {
        ReadOptions::skip()
    } else {
        ReadOptions::default()
    };
    let source = Source::open(path, &opts)
        .with_context(|| format!("cannot open dataset {}", path.display()))?;
    Ok((source, opts))
}

/// Loads a model, optionally switching its method (which must have been trained).
pub(crate) fn load_model(path: &Path, method: Option<Method>) -> anyhow::Result<DoorModel> {
    let mut model = DoorModel::load(path).context("cannot load the model")?;
    if let Some(m) = method {
        if !model.methods().contains(&m) {
            bail!(
                "{}: the `{m}` method was not trained (the model holds: {})",
                path.display(),
                model
                    .methods()
                    .iter()
                    .map(|m| m.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        model.set_method(m);
    }
    Ok(model)
}

/// Reads every operation with a progress bar; returns the operations and the
/// problems of the ones skipped (with `--skip-bad`).
pub(crate) fn read_all(
    source: &Source,
    opts: &ReadOptions,
    what: &str,
) -> anyhow::Result<(Vec<Operation>, Vec<String>)> {
    let pb = source_progress(source, what);
    let mut ops = Vec::new();
    let mut problems = Vec::new();
    let mut batches = source.batches(opts, 256)?;
    while let Some(b) = batches.next() {
        let b = b?;
        for s in &b.skipped {
            problems.push(format!(
                "operation {}: {}",
                s.operation_id.as_deref().unwrap_or("?"),
                s.error
            ));
        }
        ops.extend(b.operations);
        pb.set_position(batches.position());
    }
    pb.finish_and_clear();
    Ok((ops, problems))
}

/// Prints the operations skipped by `--skip-bad` on stderr.
pub(crate) fn report_skipped(opts: &ReadOptions, problems: &[String]) {
    if opts.on_error == OnError::Skip && !problems.is_empty() {
        eprintln!(
            "skipped {} operation(s) that could not be read:",
            problems.len()
        );
        for p in problems.iter().take(20) {
            eprintln!("  {p}");
        }
        if problems.len() > 20 {
            eprintln!("  … and {} more", problems.len() - 20);
        }
    }
}

/// The answers: `--answers FILE` if given, else the dataset's `answers.csv` if any.
pub(crate) fn read_answers(
    source: &Source,
    answers: Option<&Path>,
) -> anyhow::Result<Option<HashMap<String, Answer>>> {
    let rows = match answers {
        Some(p) => {
            let mut buf = Vec::new();
            read_file_into(p, &mut buf)?;
            Some(parse_answers_csv(&buf, p, None)?)
        }
        None => source.answers()?,
    };
    Ok(rows.map(|r| r.into_iter().map(|a| (a.operation_id.clone(), a)).collect()))
}

/// The torque constant: the option, else the dataset's `dataset.toml`, else `None`.
pub(crate) fn torque_constant(source: &Source, given: Option<f64>) -> anyhow::Result<Option<f64>> {
    if let Some(k) = given {
        if !(k.is_finite() && k > 0.0) {
            bail!("--torque-constant {k}: expected a positive number (N m/A)");
        }
        return Ok(Some(k));
    }
    Ok(source.info()?.torque_constant)
}

/// Quotes a CSV field when needed.
pub(crate) fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Shortest round-trip text of a float, empty for `None`.
pub(crate) fn num(v: Option<f64>) -> String {
    // Rust's `Display` of f64 is the shortest text that reads back to the same bits.
    v.map(|x| if x == 0.0 { "0".into() } else { format!("{x}") })
        .unwrap_or_default()
}

/// One diagnosed operation handed to a [`run_source`] sink.
pub(crate) struct Item<'a> {
    /// The diagnosis.
    pub diagnosis: Diagnosis,
    /// Every method's answer (with `all`).
    pub outcomes: Vec<MethodOutcome>,
    /// The manifest / JSON label.
    pub label: Option<String>,
    /// The operation itself when the source keeps it (JSON Lines); folders reuse their
    /// buffers and give `None` (reload with [`Dataset::load`] if needed).
    pub op: Option<&'a Operation>,
}

/// Diagnoses every operation of a source in parallel, in source order, calling `sink`
/// for each, updating `pb`. Folders are read with reused per-thread buffers (no
/// allocation per operation); JSON Lines in batches. Returns the problems of the
/// operations skipped with `--skip-bad` (with `fail`, the first one is an error).
pub(crate) fn run_source(
    source: &Source,
    opts: &ReadOptions,
    model: &DoorModel,
    all: bool,
    pb: &ProgressBar,
    mut sink: impl FnMut(Item<'_>) -> anyhow::Result<()>,
) -> anyhow::Result<Vec<String>> {
    let mut problems = Vec::new();
    let diagnose = |op: &Operation, s: &mut Scratch| {
        if all {
            model.diagnose_all_with(op, s)
        } else {
            (model.diagnose_with(op, s), Vec::new())
        }
    };
    if let Some(ds) = source.as_folder() {
        for sk in ds.skipped() {
            problems.push(format!(
                "operation {}: {}",
                sk.operation_id.as_deref().unwrap_or("?"),
                sk.error
            ));
        }
        for chunk in ds.entries().chunks(256) {
            let results: Vec<Result<(Diagnosis, Vec<MethodOutcome>), DatasetError>> = chunk
                .par_iter()
                .map_init(
                    || (ReadScratch::default(), Operation::default(), Scratch::new()),
                    |(rs, op, s), entry| {
                        ds.load_into(entry, rs, op)?;
                        Ok(diagnose(op, s))
                    },
                )
                .collect();
            for (r, entry) in results.into_iter().zip(chunk) {
                match r {
                    Ok((diagnosis, outcomes)) => sink(Item {
                        diagnosis,
                        outcomes,
                        label: entry.label.clone(),
                        op: None,
                    })?,
                    Err(e) if opts.on_error == OnError::Skip => {
                        problems.push(format!("operation {}: {e}", entry.operation_id));
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            pb.inc(chunk.len() as u64);
        }
        return Ok(problems);
    }
    let mut batches = source.batches(opts, 256)?;
    while let Some(b) = batches.next() {
        let b = b?;
        for sk in &b.skipped {
            problems.push(format!(
                "operation {}: {}",
                sk.operation_id.as_deref().unwrap_or("?"),
                sk.error
            ));
        }
        let results = diagnose_batch(model, &b.operations, all);
        for (op, (diagnosis, outcomes)) in b.operations.iter().zip(results) {
            sink(Item {
                diagnosis,
                outcomes,
                label: op.label.clone(),
                op: Some(op),
            })?;
        }
        pb.set_position(batches.position());
    }
    Ok(problems)
}

/// Diagnoses a batch in parallel; with `all`, every method's answer too.
pub(crate) fn diagnose_batch(
    model: &DoorModel,
    ops: &[Operation],
    all: bool,
) -> Vec<(Diagnosis, Vec<MethodOutcome>)> {
    ops.par_iter()
        .map_init(Scratch::new, |s, op| {
            if all {
                model.diagnose_all_with(op, s)
            } else {
                (model.diagnose_with(op, s), Vec::new())
            }
        })
        .collect()
}

/// The CSV header of `doorwatch diagnose`.
pub(crate) fn csv_header() -> String {
    let mut h = vec![
        "operation_id".to_string(),
        "door_id".into(),
        "profile_s".into(),
        "verdict".into(),
        "class".into(),
        "method".into(),
    ];
    h.extend(OperationParams::NAMES.iter().map(|s| s.to_string()));
    h.extend(OperationParams::NAMES.iter().map(|s| format!("R_{s}")));
    for s in [
        "spe",
        "t2",
        "phi",
        "spe_limit",
        "t2_limit",
        "phi_limit",
        "top_contributor",
        "rules",
        "reason",
    ] {
        h.push(s.into());
    }
    h.join(",")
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

/// `doorwatch diagnose` as a fleet job: one row per operation.
struct DiagnoseJob {
    model: DoorModel,
    format: Format,
    /// A digest of the model file's content, for `--resume`.
    model_digest: u64,
}

impl Job for DiagnoseJob {
    type Scratch = Scratch;

    fn scratch(&self) -> Scratch {
        Scratch::new()
    }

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

    fn process(
        &self,
        op: &Operation,
        dataset: Option<&str>,
        scratch: &mut Scratch,
        out: &mut Vec<u8>,
    ) -> Tally {
        let d = self.model.diagnose_with(op, scratch);
        if self.format == Format::Csv {
            if let Some(ds) = dataset {
                out.extend_from_slice(csv_field(ds).as_bytes());
                out.push(b',');
            }
            out.extend_from_slice(csv_row(&d).as_bytes());
        } else {
            let mut v = serde_json::to_value(&d).unwrap_or_default();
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
    model: DoorModel,
) -> anyhow::Result<()> {
    if !matches!(args.format, Format::Csv | Format::Jsonl) {
        bail!(
            "archives and --out stream their rows: use --format csv or --format jsonl (not {:?})",
            args.format
        );
    }
    if !(args.checkpoint.is_finite() && args.checkpoint >= 0.0) {
        bail!(
            "--checkpoint: expected seconds ≥ 0, found {}",
            args.checkpoint
        );
    }
    super::estimate::note_unread(source);
    // The model's own serialisation (settings, references, limits, rules) and the
    // method chosen: a resumed run must use the same model.
    let model_digest = {
        use std::hash::{Hash, Hasher};
        let mut h = std::collections::hash_map::DefaultHasher::new();
        model.to_json().hash(&mut h);
        h.finish()
    };
    let job = DiagnoseJob {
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
    let summary = fleet::run(source, opts, &job, &output, "diagnose")?;
    fleet::report(&summary, &output, "diagnose");
    if summary.tally.rows == 0 {
        bail!("no operations to diagnose");
    }
    Ok(())
}

fn run_inner(args: Args) -> anyhow::Result<()> {
    let model = load_model(&args.model, args.method)?;
    let (source, opts) = open_source(&args.dataset, args.skip_bad)?;
    if args.out.is_some() || matches!(source.kind(), SourceKind::Archive | SourceKind::Parquet) {
        return run_streaming(&args, &source, &opts, model);
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    match args.format {
        Format::Csv => writeln!(out, "{}", csv_header())?,
        Format::Table => writeln!(out, "{}", table_header())?,
        Format::Json => write!(out, "[")?,
        Format::Jsonl => {}
    }
    let pb = source_progress(&source, "diagnose");
    let mut counts: HashMap<(Verdict, String), usize> = HashMap::new();
    let mut first = true;
    let problems = run_source(&source, &opts, &model, false, &pb, |item| {
        let d = item.diagnosis;
        *counts.entry((d.verdict, d.class.clone())).or_default() += 1;
        match args.format {
            Format::Csv => writeln!(out, "{}", csv_row(&d))?,
            Format::Table => writeln!(out, "{}", table_row(&d))?,
            Format::Jsonl => writeln!(out, "{}", serde_json::to_string(&d)?)?,
            Format::Json => {
                if !first {
                    write!(out, ",")?;
                }
                write!(out, "\n{}", serde_json::to_string(&d)?)?;
            }
        }
        first = false;
        Ok(())
    })?;
    if args.format == Format::Json {
        writeln!(out, "\n]")?;
    }
    out.flush()?;
    pb.finish_and_clear();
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
