//! `doorwatch export`: the maintainers' answers in a service's history as a labelled
//! training set.

use anyhow::Context;
use doorwatch::dataset::{DatasetWriter, JsonlWriter};
use doorwatch_server::store::DbTarget;
use doorwatch_server::store::export::{LabelledQuery, labelled_at};
use std::path::PathBuf;

const LONG_HELP: &str = "\
Every alarm a maintainer closed with a finding (POST /api/v1/alarms/{id}/close, or the \
dashboard's Alarms page) is a confirmed case: its operations are exported labelled \
with the finding — the fault class confirmed, or `normal` for a false alarm \
(`no_fault_found` alarms are not exported) — together with the door's latest healthy \
operations before the alarm opened. Training needs the raw samples: operations the \
service stored without them (it runs without --keep-samples) are counted and left out.

The output is a dataset: a folder (manifest.csv and stroke files), or JSON Lines when \
--out ends in .jsonl. Retrain with the confirmed cases added to the original training \
set:

  doorwatch export --db doorwatch.sqlite --out confirmed/
  doorwatch train rig-train/ --add confirmed/ --out model-2.json
  doorwatch serve --model model-2.json --db doorwatch.sqlite

The same set is served at GET /api/v1/export/labelled (JSON Lines).";

/// Arguments of `doorwatch export`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// The service's history: a SQLite file (read only; the service may be running) or a
    /// postgres:// URL.
    #[arg(long, value_name = "FILE|URL")]
    pub db: PathBuf,
    /// The PostgreSQL password: the first line of this file (else PGPASSWORD).
    #[arg(long, value_name = "FILE")]
    pub db_password_file: Option<PathBuf>,
    /// Where to write the dataset: a new folder, or a `.jsonl` file.
    #[arg(long, value_name = "PATH")]
    pub out: PathBuf,
    /// Only alarms closed at or after this time (RFC 3339 or Unix seconds).
    #[arg(long, value_name = "TIME")]
    pub since: Option<String>,
    /// Healthy operations per alarm: the door's latest before the alarm opened.
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub healthy: usize,
}

/// Runs `doorwatch export`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let since_ms = args
        .since
        .as_deref()
        .map(doorwatch_server::time::parse_time_ms)
        .transpose()
        .map_err(|m| anyhow::anyhow!("--since: {m}"))?;
    let q = LabelledQuery {
        since_ms,
        healthy_per_alarm: args.healthy,
        limit: usize::MAX,
    };
    let target = DbTarget::parse(&args.db, args.db_password_file.as_deref())?;
    let set = labelled_at(&target, &q).with_context(|| format!("reading {}", args.db.display()))?;
    let jsonl = args
        .out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("jsonl"));
    if jsonl {
        let mut w = JsonlWriter::create(&args.out)?;
        for op in &set.operations {
            w.write(op)?;
        }
        w.finish()?;
    } else {
        let mut w = DatasetWriter::create(&args.out)?;
        for op in &set.operations {
            w.write_operation(op, None, None)?;
        }
        w.finish()?;
    }
    let mut by_label: std::collections::BTreeMap<&str, usize> = Default::default();
    for op in &set.operations {
        *by_label
            .entry(op.label.as_deref().unwrap_or(""))
            .or_default() += 1;
    }
    let labels: Vec<String> = by_label.iter().map(|(l, n)| format!("{l} {n}")).collect();
    println!(
        "exported {} operation(s) of {} closed alarm(s) to {} ({})",
        set.operations.len(),
        set.alarms,
        args.out.display(),
        if labels.is_empty() {
            "none".to_string()
        } else {
            labels.join(", ")
        }
    );
    if set.without_samples > 0 {
        println!(
            "left out {} operation(s) stored without samples (run serve --keep-samples to keep them)",
            set.without_samples
        );
    }
    Ok(())
}
