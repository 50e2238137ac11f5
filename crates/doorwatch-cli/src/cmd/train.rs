//! `doorwatch train`: a diagnosis model from a labelled dataset.

use super::common::{
    open_source, parse_method, print_model_summary, progress, read_all, read_answers,
    report_skipped, torque_constant, with_threads,
};
use anyhow::{Context, bail};
use doorwatch::detect::{AlarmRule, Components};
use doorwatch::diagnose::{Method, PaperStrokes, ReferenceMode, TrainConfig};
use std::path::PathBuf;

const LONG_HELP: &str = "\
Training follows the paper's section 4.B (\"generate fault judgment rules based on \
sample data\") with the corrections of NOTES.md:

  1. J, α, β of both strokes of every labelled operation (LIF + least squares over the \
     moving part of each stroke). An operation that cannot be estimated is left out and \
     listed with its reason.
  2. The healthy reference: mean parameters of the `normal` operations per open/close \
     setting (a setting with fewer than 5 healthy operations, or one not seen at all, is \
     interpolated between its trained neighbours at diagnosis time).
  3. The six relative offsets x/x_ref − 1 (Table 2: J_c, alpha_c, beta_c, J_o, alpha_o, \
     beta_o) and the PCA model of the healthy ones with its SPE, T² and φ limits. \
     Default α = 0.999 and the rule `spe-or-t2` (eq. 17): measured false alarms ≤ 1 % on \
     healthy test data of two independent simulators (α = 0.99 gave 1.5–7 %).
  4. Every identification method, trained on the labelled fault operations only (PCA \
     decides whether, identification which):

  signature (the default, also called `best`): the offsets plus the order spectrum of the \
  torque residual (friction ripple per stroke length: roller flat spots, nut wear), each \
  class a ray from healthy with a severity-scaled scatter; a fault no class explains (χ² \
  test at 0.999) is `unknown`.

  paper: power-change-rate angle features (eq. 18, opening stroke, D = 10), dynamic \
  hierarchical clustering (3 levels), rough-set reduct rules; `unknown` when no rule \
  matches.

  centroid: the nearest class centroid of the standardized offsets (a baseline).

Labels come from the manifest's `label` column; --answers FILE (operation_id,label,severity) \
overrides them; when no operation has a label and the dataset has an answers.csv, that \
is used (and said). Unlabelled operations are not used. A fault class needs at least 3 \
usable operations (else it is not trained and its faults come out `unknown`). The torque \
constant is --torque-constant, else dataset.toml's torque_constant, else 1.0 (parameters \
per unit torque constant; the offsets do not depend on it).

Every setting can be given in a TOML file (--config; --print-config shows them all with \
their defaults); the command-line options (--alpha, --rule, …) override it.

The method, the choice of every default and the measured figures are in docs/pipeline.md.

  doorwatch train rig-train/ --out model.json
  doorwatch train rig-train/ --out model.json --method paper --alpha 0.995
  doorwatch train --print-config > train.toml";

/// Arguments of `doorwatch train`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Labelled dataset folder or JSON Lines file.
    #[arg(required_unless_present = "print_config")]
    pub dataset: Option<PathBuf>,
    /// Where to write the model (JSON).
    #[arg(long, required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Torque constant Kt, N m/A referred to the recorded shaft. Default: the dataset's
    /// `torque_constant`, else 1.0.
    #[arg(long)]
    pub torque_constant: Option<f64>,
    /// Identification method that fills `class`: best (= signature), signature, paper or
    /// centroid. Every method is trained either way.
    #[arg(long, value_parser = parse_method)]
    pub method: Option<Method>,
    /// Also train on this labelled dataset (repeatable): e.g. the confirmed cases of
    /// `doorwatch export`, added to the original training set. Its operations must carry
    /// labels; a class only they have becomes a class of the model.
    #[arg(long, value_name = "DATASET")]
    pub add: Vec<PathBuf>,
    /// Labels from this answers file (operation_id,label,severity) instead of the
    /// manifest.
    #[arg(long)]
    pub answers: Option<PathBuf>,
    /// PCA confidence level of the limits [default: 0.999].
    #[arg(long)]
    pub alpha: Option<f64>,
    /// PCA components: cpv:F, fixed:L, vre or kaiser [default: cpv:0.9].
    #[arg(long)]
    pub components: Option<String>,
    /// Alarm rule: spe (the paper's choice), spe-or-t2 (eq. 17) or phi [default:
    /// spe-or-t2].
    #[arg(long)]
    pub rule: Option<String>,
    /// Healthy reference: per-setting or pooled [default: per-setting].
    #[arg(long, value_parser = ["per-setting", "pooled"])]
    pub reference: Option<String>,
    /// Strokes of the paper's features: open (the paper), close or both (more accurate,
    /// but a model of ~18 000 rules) [default: open].
    #[arg(long, value_parser = ["open", "close", "both"])]
    pub paper_strokes: Option<String>,
    /// All settings from a TOML file (every key optional); the options above override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the effective settings as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Skip (and report) operations that cannot be read, instead of stopping.
    #[arg(long)]
    pub skip_bad: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// The settings from `--config` and the options (the torque constant not yet set).
pub(crate) fn config_from(args: &Args) -> anyhow::Result<TrainConfig> {
    let mut c = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            TrainConfig::from_toml(&text).with_context(|| format!("{}", p.display()))?
        }
        None => TrainConfig::default(),
    };
    if let Some(m) = args.method {
        c.method = m;
    }
    if let Some(a) = args.alpha {
        c.pca.alpha = a;
    }
    if let Some(s) = &args.components {
        c.pca.components = s
            .parse::<Components>()
            .map_err(|e| anyhow::anyhow!("--components: {e}"))?;
    }
    if let Some(s) = &args.rule {
        c.pca.rule = s
            .parse::<AlarmRule>()
            .map_err(|e| anyhow::anyhow!("--rule: {e}"))?;
    }
    if let Some(s) = &args.reference {
        c.reference = if s == "pooled" {
            ReferenceMode::Pooled
        } else {
            ReferenceMode::PerSetting
        };
    }
    if let Some(s) = &args.paper_strokes {
        c.paper.strokes = match s.as_str() {
            "close" => PaperStrokes::Close,
            "both" => PaperStrokes::Both,
            _ => PaperStrokes::Open,
        };
    }
    c.check()?;
    Ok(c)
}

/// Runs `doorwatch train`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.threads;
    with_threads(threads, move || run_inner(args))
}

fn run_inner(args: Args) -> anyhow::Result<()> {
    let mut config = config_from(&args)?;
    if args.print_config {
        print!("{}", config.to_toml());
        return Ok(());
    }
    let (Some(dataset), Some(out)) = (&args.dataset, &args.out) else {
        bail!("DATASET and --out are required");
    };
    let (source, opts) = open_source(dataset, args.skip_bad)?;
    if let Some(k) = torque_constant(&source, args.torque_constant)? {
        config.estimate.torque_constant = k;
    }
    let (mut ops, problems) = read_all(&source, &opts, "read")?;
    report_skipped(&opts, &problems);
    let labelled = ops.iter().filter(|o| o.label.is_some()).count();
    let answers = if args.answers.is_some() || labelled == 0 {
        read_answers(&source, args.answers.as_deref())?
    } else {
        None
    };
    if let Some(a) = &answers {
        let mut n = 0;
        for op in &mut ops {
            if let Some(ans) = a.get(&op.operation_id) {
                op.label = Some(ans.label.clone());
                n += 1;
            }
        }
        let from = args.answers.as_ref().map_or_else(
            || format!("{}/answers.csv", source.path().display()),
            |p| p.display().to_string(),
        );
        eprintln!("labels of {n} operation(s) from {from}");
    }
    for extra in &args.add {
        let (src, o) = open_source(extra, args.skip_bad)?;
        let (more, problems) = read_all(&src, &o, "read")?;
        report_skipped(&o, &problems);
        if let Some(op) = more.iter().find(|op| op.label.is_none()) {
            bail!(
                "{}: operation `{}` has no label (--add takes labelled datasets, such as \
                 those `doorwatch export` writes)",
                extra.display(),
                op.operation_id
            );
        }
        eprintln!(
            "added {} labelled operation(s) from {}",
            more.len(),
            extra.display()
        );
        ops.extend(more);
    }
    let pb = progress(ops.len() as u64, "train");
    let model = config
        .fit_with_progress(&ops, &|k| pb.inc(k as u64))
        .context("training failed")?;
    pb.finish_and_clear();
    model
        .save(out)
        .with_context(|| format!("cannot write the model to {}", out.display()))?;
    print_model_summary(&model, out);
    Ok(())
}
