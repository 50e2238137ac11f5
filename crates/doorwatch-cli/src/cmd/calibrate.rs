//! `doorwatch calibrate`: a model's fleet calibration from a history.

use super::common::{load_model, open_source, with_threads};
use anyhow::Context;
use doorwatch::door::calibrate_source;
use std::path::PathBuf;

const LONG_HELP: &str = "\
Fits what a fleet's history teaches about doors in general and writes it into a copy \
of the model (door-model format version 2): how each of the six parameters moves with \
the ambient temperature (the pooled within-door slope of ln x on ambient_c, with its \
standard error — only when the history has ambient_c), the spread between healthy \
doors (which decides whether a new door's operation may join its reference while it \
commissions), and the spread within a door (the PCA of the door-relative offsets that \
judges a commissioned door). It uses the first --commissioning-ops operations of every \
door in time order, taken as healthy; a door already far off the others is left out \
and named. `doorwatch diagnose HISTORY --model M` does this itself as a first pass \
when M has no calibration (--calibrate auto); calibrate once to keep it.

The method is in docs/pipeline.md (Doors in a fleet) and the library's \
`diagnose::calibration` module.

  doorwatch calibrate fleet-history/ --model model.json --out model-fleet.json
  doorwatch diagnose fleet-history/ --model model-fleet.json > diagnoses.csv";

/// Arguments of `doorwatch calibrate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// A history: a dataset folder whose operations carry started_at.
    pub history: PathBuf,
    /// The trained model.
    #[arg(long)]
    pub model: PathBuf,
    /// Where to write the calibrated model.
    #[arg(long)]
    pub out: PathBuf,
    /// Operations per door (its first, in time order) taken as its healthy commissioning.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub commissioning_ops: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Runs `doorwatch calibrate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.threads;
    with_threads(threads, move || {
        let model = load_model(&args.model, None)?;
        let (source, opts) = open_source(&args.history, false)?;
        if !super::history::is_history(&source, super::history::HistoryMode::On)? {
            anyhow::bail!("{}: not a history (no operations)", args.history.display());
        }
        let c = calibrate_source(&model, &source, &opts, args.commissioning_ops)
            .with_context(|| format!("calibrating from {}", args.history.display()))?;
        if let Some(cal) = c.model.calibration() {
            println!("{}", super::history::calibration_text(cal));
        }
        if c.failed > 0 {
            println!(
                "{} operation(s) could not be estimated and were not used",
                c.failed
            );
        }
        c.model.save(&args.out)?;
        println!("wrote {}", args.out.display());
        Ok(())
    })
}
