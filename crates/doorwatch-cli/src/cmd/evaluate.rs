//! `doorwatch evaluate`: the paper's Tables 7 and 4 for a model on a dataset with known
//! answers, for every identification method; optionally an HTML/SVG report.

use super::common::{Format, source_progress};
use super::diagnose::{
    csv_field, load_model, num, open_source, parse_method, read_answers, report_skipped,
    run_source, with_threads,
};
use crate::report;
use anyhow::{Context, bail};
use doorwatch::Operation;
use doorwatch::dataset::Source;
use doorwatch::diagnose::evaluate::{
    Evaluation, PAPER_CLASSES, PAPER_TABLE4, PAPER_TABLE7, PAPER_TABLE7_AVERAGE, Record, evaluate,
};
use doorwatch::diagnose::{DoorModel, Method, OperationParams};
use std::collections::BTreeMap;
use std::fmt::Write as _;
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
}

/// The records of a dataset and one sample operation per true class.
pub(crate) struct Evaluated {
    pub records: Vec<Record>,
    pub samples: BTreeMap<String, Operation>,
    pub evaluation: Evaluation,
}

/// Diagnoses and evaluates a whole dataset.
pub(crate) fn evaluate_source(
    model: &DoorModel,
    source: &Source,
    opts: &doorwatch::dataset::ReadOptions,
    answers: Option<&Path>,
) -> anyhow::Result<Evaluated> {
    let answers = read_answers(source, answers)?;
    let methods = {
        let mut m = model.methods();
        m.sort_by_key(|x| *x != model.method());
        m
    };
    let pb = source_progress(source, "evaluate");
    let mut records = Vec::new();
    let mut samples: BTreeMap<String, Operation> = BTreeMap::new();
    let mut sample_ids: BTreeMap<String, String> = BTreeMap::new();
    let mut unlabelled = 0usize;
    let problems = run_source(source, opts, model, true, &pb, |item| {
        let d = &item.diagnosis;
        let (truth, severity) = match answers.as_ref().and_then(|a| a.get(&d.operation_id)) {
            Some(a) => (Some(a.label.clone()), Some(a.severity)),
            None => (item.label.clone().filter(|l| !l.is_empty()), None),
        };
        let Some(truth) = truth else {
            unlabelled += 1;
            return Ok(());
        };
        if !sample_ids.contains_key(&truth) {
            sample_ids.insert(truth.clone(), d.operation_id.clone());
            if let Some(op) = item.op {
                samples.insert(truth.clone(), op.clone());
            }
        }
        records.push(Record::new(d, &item.outcomes, &methods, &truth, severity));
        Ok(())
    })?;
    pb.finish_and_clear();
    report_skipped(opts, &problems);
    // Folders reuse their buffers: read the one sample operation per class again.
    if let Some(ds) = source.as_folder() {
        let mut rs = doorwatch::dataset::ReadScratch::default();
        for (class, id) in &sample_ids {
            if samples.contains_key(class) {
                continue;
            }
            if let Some(e) = ds.entries().iter().find(|e| &e.operation_id == id)
                && let Ok(op) = ds.load(e, &mut rs)
            {
                samples.insert(class.clone(), op);
            }
        }
    }
    if unlabelled > 0 {
        eprintln!(
            "{unlabelled} operation(s) without a true label were diagnosed but not evaluated"
        );
    }
    if records.is_empty() {
        bail!(
            "no operation has a true label: give --answers FILE, or a dataset with answers.csv \
             or manifest labels"
        );
    }
    let evaluation = evaluate(&records, &methods, model.method(), model.classes());
    Ok(Evaluated {
        records,
        samples,
        evaluation,
    })
}

fn cell(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.1}"))
}

/// The Table 7 of one method beside the paper's, as text.
pub(crate) fn table7_text(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return String::new();
    };
    let mut s = String::new();
    let w = e.classes.iter().map(|c| c.len()).max().unwrap_or(6).max(7);
    let _ = write!(s, "{:<9}", "O/C time");
    for c in &e.classes {
        let _ = write!(s, " {c:>w$}");
    }
    let _ = write!(s, "   │ paper:");
    for c in PAPER_CLASSES {
        let _ = write!(s, " {c:>7}");
    }
    s.push('\n');
    let paper_row = |p: f64| PAPER_TABLE7.iter().find(|r| (r.0 - p).abs() < 1e-9);
    for (i, p) in e.settings.iter().enumerate() {
        let _ = write!(s, "{:<9}", format!("{p} s"));
        for v in &m.table7[i] {
            let _ = write!(s, " {:>w$}", cell(*v));
        }
        let _ = write!(s, "   │       ");
        match paper_row(*p) {
            Some(r) => {
                for v in r.1 {
                    let _ = write!(s, " {v:>7.1}");
                }
            }
            None => {
                let _ = write!(s, " {:>7}", "-");
            }
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<9}", "Average");
    for v in &m.average {
        let _ = write!(s, " {:>w$}", cell(*v));
    }
    let _ = write!(s, "   │       ");
    for v in PAPER_TABLE7_AVERAGE {
        let _ = write!(s, " {v:>7.2}");
    }
    s.push('\n');
    let ns: Vec<usize> = m
        .counts
        .iter()
        .flatten()
        .copied()
        .filter(|&n| n > 0)
        .collect();
    let (lo, hi) = (
        ns.iter().copied().min().unwrap_or(0),
        ns.iter().copied().max().unwrap_or(0),
    );
    if lo == hi {
        let _ = writeln!(s, "({lo} operations per cell)");
    } else {
        let _ = writeln!(s, "({lo}–{hi} operations per cell)");
    }
    s
}

/// The confusion matrix of one method as text.
pub(crate) fn confusion_text(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return String::new();
    };
    let c = &m.confusion;
    let used: Vec<usize> = (0..c.predicted.len())
        .filter(|&j| c.counts.iter().any(|r| r[j] > 0) || j < e.trained_classes.len())
        .collect();
    let w = c
        .predicted
        .iter()
        .chain(&c.truth)
        .map(|s| s.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let mut s = format!("{:<w$} │", "true \\ answer");
    for &j in &used {
        let _ = write!(s, " {:>w$}", c.predicted[j]);
    }
    s.push('\n');
    for (i, t) in c.truth.iter().enumerate() {
        let _ = write!(s, "{t:<w$} │");
        for &j in &used {
            let _ = write!(s, " {:>w$}", c.counts[i][j]);
        }
        s.push('\n');
    }
    s
}

/// The Table 4 layout as text.
pub(crate) fn table4_text(e: &Evaluation, kt: f64) -> String {
    let t = &e.table4;
    let mut s = String::new();
    let _ = write!(s, "{:<8}", "");
    for c in &t.conditions {
        let _ = write!(s, " {c:>11}");
    }
    let _ = write!(s, "  │ paper:");
    for c in PAPER_CLASSES {
        let _ = write!(s, " {c:>8}");
    }
    s.push('\n');
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        let _ = write!(s, "{name:<8}");
        for row in &t.mean {
            let _ = write!(
                s,
                " {:>11}",
                row[k].map_or("-".to_string(), |v| format!("{v:.5}"))
            );
        }
        let _ = write!(s, "  │       ");
        for v in PAPER_TABLE4[k] {
            let _ = write!(s, " {v:>8}");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "{:<8} {}  (J kg m², α N m s/rad, β N m at Kt = {kt} N m/A; the paper's are at its spindle)",
        "n",
        t.operations
            .iter()
            .map(|n| format!("{n:>11}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    s
}

/// The detection figures as one line.
pub(crate) fn detection_text(e: &Evaluation) -> String {
    let d = &e.detection;
    let rate = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2} %"));
    format!(
        "detection: false alarms {} of {} healthy ({}), missed detections {} of {} faulty ({}), \
         undetermined {}",
        d.false_alarms,
        d.healthy,
        rate(d.false_alarm_rate),
        d.missed,
        d.faulty,
        rate(d.missed_rate),
        d.undetermined
    )
}

/// The whole evaluation as text.
pub(crate) fn evaluation_text(e: &Evaluation, kt: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}\n", detection_text(e));
    for m in &e.methods {
        let own = if *m == e.primary {
            " — the model's method"
        } else {
            ""
        };
        let me = e.method(m);
        let _ = writeln!(
            s,
            "Table 7 — accuracy (%) with `{m}`{own}; {:.2} % of all operations correct",
            me.map_or(0.0, |x| x.overall)
        );
        s.push_str(&table7_text(e, m));
        let _ = writeln!(s, "\nconfusion matrix (`{m}`):");
        s.push_str(&confusion_text(e, m));
        s.push('\n');
    }
    let _ = writeln!(s, "Table 4 — mean estimated parameters per condition:");
    s.push_str(&table4_text(e, kt));
    s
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
