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
  doorwatch diagnose fleet-history/ --model model-fleet.json > diagnoses.csv

From a service's history instead (the stored parameters suffice; no samples needed), \
then serve with the calibrated model — door references survive the restart:

  doorwatch calibrate --db doorwatch.sqlite --model model.json --out model-fleet.json
  doorwatch serve --model model-fleet.json --db doorwatch.sqlite

A PostgreSQL history is read the same way (--db postgres://…, the password from \
--db-password-file or PGPASSWORD).";

/// Arguments of `doorwatch calibrate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// A history: a dataset folder whose operations carry started_at.
    #[arg(required_unless_present = "db", conflicts_with = "db")]
    pub history: Option<PathBuf>,
    /// A service's history instead of a dataset folder: a SQLite file (read only) or a
    /// postgres:// URL.
    #[arg(long, value_name = "FILE|URL")]
    pub db: Option<PathBuf>,
    /// The PostgreSQL password: the first line of this file (else PGPASSWORD).
    #[arg(long, value_name = "FILE", requires = "db")]
    pub db_password_file: Option<PathBuf>,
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
        let c = match (&args.history, &args.db) {
            (Some(history), _) => {
                let (source, opts) = open_source(history, false)?;
                if !super::history::is_history(&source, super::history::HistoryMode::On)? {
                    anyhow::bail!("{}: not a history (no operations)", history.display());
                }
                calibrate_source(&model, &source, &opts, args.commissioning_ops)
                    .with_context(|| format!("calibrating from {}", history.display()))?
            }
            (None, Some(db)) => from_db(
                &model,
                db,
                args.db_password_file.as_deref(),
                args.commissioning_ops,
            )?,
            (None, None) => anyhow::bail!("give a history folder or --db FILE"),
        };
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

#[cfg(feature = "server")]
fn from_db(
    model: &doorwatch::diagnose::DoorModel,
    db: &std::path::Path,
    password_file: Option<&std::path::Path>,
    n: usize,
) -> anyhow::Result<doorwatch::door::Calibrated> {
    let target = doorwatch_server::store::DbTarget::parse(db, password_file)?;
    let series = doorwatch_server::store::export::door_series(&target, model, n)
        .with_context(|| format!("reading {}", db.display()))?;
    if series.iter().all(|s| s.rows.is_empty()) {
        anyhow::bail!("{}: no stored operation has parameters", db.display());
    }
    let m = doorwatch::door::calibrate(model, &series, &db.display().to_string())
        .with_context(|| format!("calibrating from {}", db.display()))?;
    Ok(doorwatch::door::Calibrated {
        model: m,
        failed: 0,
    })
}

#[cfg(not(feature = "server"))]
fn from_db(
    _: &doorwatch::diagnose::DoorModel,
    _: &std::path::Path,
    _: Option<&std::path::Path>,
    _: usize,
) -> anyhow::Result<doorwatch::door::Calibrated> {
    anyhow::bail!("--db needs doorwatch built with the `server` feature")
}
