//! `doorwatch evaluate`: the paper's Tables 7 and 4 for a model on a dataset with known
//! answers, for every identification method; optionally an HTML/SVG report.

use super::common::{Format, csv_field, load_model, num, open_source, parse_method, with_threads};
use crate::evaluation::{evaluate_source, evaluation_text};
use crate::report;
use anyhow::{Context, bail};
use doorwatch::diagnose::Method;
use doorwatch::diagnose::evaluate::{Evaluation, Record};
use std::io::Write;
use std::path::{Path, PathBuf};

const LONG_HELP: &str = "\
Diagnoses every operation with every identification method the model holds and \
compares with the true labels: answers.csv of the dataset (or --answers FILE), else the \
manifest's labels.

Printed: the detection figures (false-alarm rate over healthy operations, missed-\
detection rate over faulty ones, undetermined operations); for each method the paper's \
Table 7 layout — rows the open/close time settings, columns the accuracy (%) for normal \
and each fault, an Average row (mean of the setting rows, as in the paper) — beside the \
paper's figures (NOTES.md), and the confusion matrix (rows true labels, columns \
answers); the paper's Table 4 layout (mean estimated J, α, β per condition and \
direction) beside the paper's values. An operation is correct when its class equals its \
label; for a fault the model was not trained on, the correct answer is `unknown`.

--report DIR writes SVG plots (SPE and T² control charts against their limits coloured \
by true class, the six offsets by class, the confusion matrices, one stroke's current, \
speed and power-rate traces per class) and DIR/index.html with the tables — \
self-contained, offline. --records FILE writes one CSV row per operation (truth, \
verdict, each method's class, SPE, T²).

The method and the measured figures (both simulators, every method) are in \
docs/pipeline.md.

  doorwatch evaluate rig-test/ --model model.json
  doorwatch evaluate rig-test/ --model model.json --report report/
  doorwatch evaluate blind/ --model model.json --answers answers.csv --format json";

/// Arguments of `doorwatch evaluate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder or JSON Lines file.
    pub dataset: PathBuf,
    /// The trained model.
    #[arg(long)]
    pub model: PathBuf,
    /// True labels from this file (operation_id,label,severity). Default: the dataset's
    /// answers.csv, else the manifest's labels.
    #[arg(long)]
    pub answers: Option<PathBuf>,
    /// Write an HTML report with SVG plots into this folder.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Write one CSV row per operation (truth, verdict, each method's class) here.
    #[arg(long)]
    pub records: Option<PathBuf>,
    /// The method listed first (default: the model's).
    #[arg(long, value_parser = parse_method)]
    pub method: Option<Method>,
    /// Output format: table (text) or json.
    #[arg(long, value_enum, default_value = "table")]
    pub format: Format,
    /// Skip (and report) operations that cannot be read, instead of stopping.
    #[arg(long)]
    pub skip_bad: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Per-door state on a history: the fleet figures (false alarms after
    /// commissioning, how early each faulty door is caught) beside the static model's.
    #[command(flatten)]
    pub history: super::history::HistoryArgs,
}

fn write_records(path: &Path, e: &Evaluation, records: &[Record]) -> anyhow::Result<()> {
    let f =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    let mut h = vec![
        "operation_id".to_string(),
        "door_id".into(),
        "profile_s".into(),
        "truth".into(),
        "severity".into(),
        "verdict".into(),
    ];
    h.extend(e.methods.iter().map(|m| format!("class_{m}")));
    h.extend(["spe".into(), "t2".into(), "reason".into()]);
    writeln!(w, "{}", h.join(","))?;
    for r in records {
        let mut f = vec![
            csv_field(&r.operation_id),
            csv_field(&r.door_id),
            num(Some(r.profile_s)),
            csv_field(&r.truth),
            num(r.severity),
            r.verdict.as_str().to_string(),
        ];
        f.extend(r.predicted.iter().map(|p| csv_field(p)));
        f.push(num(r.spe));
        f.push(num(r.t2));
        f.push(csv_field(r.reason.as_deref().unwrap_or("")));
        writeln!(w, "{}", f.join(","))?;
    }
    w.flush()?;
    Ok(())
}

/// Runs `doorwatch evaluate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.threads;
    with_threads(threads, move || run_inner(args))
}

fn run_inner(args: Args) -> anyhow::Result<()> {
    if !matches!(args.format, Format::Table | Format::Json) {
        bail!("--format: evaluate writes `table` or `json`");
    }
    let model = load_model(&args.model, args.method)?;
    let (source, opts) = open_source(&args.dataset, args.skip_bad)?;
    if super::history::is_history(&source, args.history.history)? {
        return super::history::evaluate(
            model,
            &source,
            &opts,
            &args.history,
            args.answers.as_deref(),
            args.format == Format::Json,
        );
    }
    let ev = evaluate_source(&model, &source, &opts, args.answers.as_deref())?;
    match args.format {
        Format::Json => println!("{}", serde_json::to_string_pretty(&ev.evaluation)?),
        _ => {
            println!(
                "{} operation(s) of {} with {} (classes {})\n",
                ev.evaluation.operations,
                args.dataset.display(),
                args.model.display(),
                model.classes().join(", ")
            );
            print!(
                "{}",
                evaluation_text(&ev.evaluation, model.torque_constant())
            );
        }
    }
    if let Some(p) = &args.records {
        write_records(p, &ev.evaluation, &ev.records)?;
        eprintln!("wrote {}", p.display());
    }
    if let Some(dir) = &args.report {
        let title = format!(
            "{} — model {}",
            args.dataset.display(),
            args.model.display()
        );
        report::write(
            dir,
            &title,
            &model,
            &ev.evaluation,
            &ev.records,
            &ev.samples,
        )?;
        eprintln!("wrote {}", dir.join("index.html").display());
    }
    Ok(())
}
