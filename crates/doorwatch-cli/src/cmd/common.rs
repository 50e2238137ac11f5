//! Helpers shared by the subcommands: logging, output formats, progress bars, opening
//! sources and models, worker threads, CSV fields, the summary of a trained model.

use anyhow::{Context, bail};
use doorwatch::Operation;
use doorwatch::dataset::{
    Answer, OnError, ReadOptions, Skipped, Source, parse_answers_csv, read_file_into,
};
use doorwatch::diagnose::{DoorModel, Method};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::collections::HashMap;
use std::path::Path;

/// Sets up `tracing` on stderr; `RUST_LOG` wins over `--log`.
pub fn init_logging(level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .try_init();
}

/// Output format of table-like results.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// Aligned text for people.
    Table,
    /// Comma-separated values with a header row.
    Csv,
    /// One JSON document.
    Json,
    /// One JSON object per line.
    Jsonl,
}

/// A progress bar sized by the source (operations of a folder, bytes of a JSON Lines
/// file: the unit of its batch stream's `position()`).
pub fn source_progress(source: &doorwatch::dataset::Source, what: &str) -> ProgressBar {
    progress(source.size_hint().total(), what)
}

/// A progress bar on stderr with rate and ETA; hidden when stderr is not a terminal or
/// when `len` is small, so that scripts and tests see clean output.
pub fn progress(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
    pb.set_style(
        ProgressStyle::with_template("{msg:>12} [{bar:30}] {pos}/{len} {per_sec} eta {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(what.to_string());
    pb
}

/// `--method`.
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
        problems.extend(b.skipped.iter().map(|s| describe_skip(None, s)));
        ops.extend(b.operations);
        pb.set_position(batches.position());
    }
    pb.finish_and_clear();
    Ok((ops, problems))
}

/// An operation left out, for messages: `[DATASET: ]operation ID: ERROR`.
pub(crate) fn describe_skip(dataset: Option<&str>, s: &Skipped) -> String {
    let id = s.operation_id.as_deref().unwrap_or("?");
    match dataset {
        Some(n) => format!("{n}: operation {id}: {}", s.error),
        None => format!("operation {id}: {}", s.error),
    }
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

/// Prints what an archive or a Parquet file holds that is not read.
pub(crate) fn note_unread(source: &Source) {
    if let Some(a) = source.as_archive() {
        let n = a.ignored().len();
        if n > 0 {
            let shown: Vec<String> = a
                .ignored()
                .iter()
                .take(5)
                .map(|p| p.display().to_string())
                .collect();
            eprintln!(
                "note: {n} entr{} of the archive {} not a dataset and not read: {}{}",
                if n == 1 { "y" } else { "ies" },
                if n == 1 { "is" } else { "are" },
                shown.join(", "),
                if n > 5 { ", …" } else { "" }
            );
        }
    }
}

/// Prints what a trained model holds (stdout).
pub(crate) fn print_model_summary(model: &DoorModel, out: &std::path::Path) {
    let t = model.training();
    let used: usize = t.classes.iter().map(|c| c.1).sum();
    println!(
        "trained on {used} of {} operation(s) ({} unlabelled, {} skipped): {}",
        t.operations,
        t.unlabelled,
        t.skipped.len(),
        t.classes
            .iter()
            .map(|(c, n)| format!("{c} {n}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    for s in t.skipped.iter().take(10) {
        println!("  skipped {}: {}", s.operation_id, s.reason);
    }
    if t.skipped.len() > 10 {
        println!("  … and {} more skipped", t.skipped.len() - 10);
    }
    let settings = model.reference().trained_settings();
    println!(
        "  torque constant {} N m/A; healthy reference {}",
        model.torque_constant(),
        if settings.is_empty() {
            "pooled over every setting".to_string()
        } else {
            format!(
                "per setting: {} s",
                settings
                    .iter()
                    .map(|s| s.to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            )
        }
    );
    if let Some(t) = model.trained_temperature() {
        println!(
            "{}",
            super::history::temperature_text(t).trim_start_matches('\n')
        );
    }
    let pca = model.pca();
    let lim = pca.limits();
    println!(
        "  PCA: {} of 6 components, α = {}, rule {}; limits SPE {:.3}{}, T² {:.3}, φ {:.3}",
        pca.components(),
        pca.config().alpha,
        pca.rule(),
        lim.spe,
        pca.limit_details()
            .spe_cv_scale
            .map(|c| format!(" (× {c:.2}, leave-one-out)"))
            .unwrap_or_default(),
        lim.t2,
        lim.phi
    );
    if let Some(t) = model.directional() {
        println!(
            "  directional test along {}: α = {}, limit {:.3} (× {:.2}, leave-one-out)",
            t.directions
                .iter()
                .map(|d| d.class.as_str())
                .collect::<Vec<_>>()
                .join(", "),
            t.alpha,
            t.limit,
            t.scale
        );
    }
    println!(
        "  classes: {}; identification methods: {} (diagnoses use `{}`)",
        model.classes().join(", "),
        model
            .methods()
            .iter()
            .map(|m| m.as_str())
            .collect::<Vec<_>>()
            .join(", "),
        model.method()
    );
    if let Some(c) = model.signature_classifier() {
        println!(
            "  signature: {} features, rejection d² > {:.1}; classes {}",
            c.features().len(),
            c.threshold(),
            c.classes()
                .iter()
                .map(|k| format!("{} ({} ops)", k.name, k.operations))
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    if let Some(p) = model.paper() {
        println!(
            "  paper: {} rough-set rules over {} attributes from {} fault operations{}",
            p.identifier.classifier.rules.len(),
            p.attributes.len(),
            p.operations,
            if p.greedy_fallback {
                " (greedy reduct)"
            } else {
                ""
            }
        );
    }
    for n in t.notes.iter().take(10) {
        println!("  note: {n}");
    }
    if t.notes.len() > 10 {
        println!("  … and {} more notes", t.notes.len() - 10);
    }
    println!("wrote {}", out.display());
}

/// What a streaming run (`--out`, or an archive) accepts: a row format (CSV or JSON
/// Lines) and a checkpoint interval of seconds ≥ 0.
pub fn check_streaming(format: Format, checkpoint: f64) -> anyhow::Result<()> {
    if !matches!(format, Format::Csv | Format::Jsonl) {
        bail!(
            "archives and --out stream their rows: use --format csv or --format jsonl (not {format:?})"
        );
    }
    if !(checkpoint.is_finite() && checkpoint >= 0.0) {
        bail!("--checkpoint: expected seconds ≥ 0, found {checkpoint}");
    }
    Ok(())
}
