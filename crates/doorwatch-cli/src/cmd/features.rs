//! `doorwatch features`: power-change-rate angle features per stroke.

use super::common::{Format, csv_field, source_progress};
use anyhow::{Context, bail};
use doorwatch::dataset::{Direction, OnError, ReadOptions, Source};
use doorwatch::identify::features::RateForm;
use doorwatch::identify::{FeatureScratch, PowerRate, PowerRateConfig};
use rayon::prelude::*;
use std::io::Write;
use std::path::PathBuf;

const LONG_HELP: &str = "\
Per stroke (paper section 4, eqs. 3 and 18): speed ω and ω' from a local quadratic fit \
of the encoder angle (--speed-window), current derivatives from a natural cubic spline \
(after optional smoothing, --current-window), power P' = La·i·i' + Ke·ω·i and its rate \
of change, time and power normalised to [0, 1] over the chosen --segment, angle \
arctan|rate| per sample, histogram into D equal bins over [0, π/2). A_b is the share of \
the samples in bin b, so a row sums to 1. Strokes are oriented by their net motion, so \
opening and closing strokes are comparable.

Output: one row per stroke — operation_id, door_id, profile_s, direction, label, \
A0 … A(D−1). DATASET is a dataset folder or a JSON Lines file. A stroke whose \
features cannot be computed stops the run with its operation id, or is reported on \
stderr and left out with --skip-bad.

  doorwatch features rig/ > features.csv
  doorwatch features rig/ --discrete-degree 12 --segment 0.1,0.9 --direction open
  doorwatch features ops.jsonl --format table";

/// Arguments of `doorwatch features`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder or JSON Lines file.
    pub dataset: PathBuf,
    /// Discrete degree D: number of angle bins (attributes). The paper's best: 10.
    #[arg(long, short = 'D', default_value_t = 10)]
    pub discrete_degree: usize,
    /// Part of each stroke used, as fractions of its duration: START,END.
    #[arg(long, default_value = "0,1")]
    pub segment: String,
    /// Strokes to use: open, close or both.
    #[arg(long, default_value = "both", value_parser = ["open", "close", "both"])]
    pub direction: String,
    /// Torque / back-EMF constant Ke, N m/A. Default: the dataset's `torque_constant`
    /// (dataset.toml), else 1.0. After normalisation only La/Ke matters.
    #[arg(long)]
    pub torque_constant: Option<f64>,
    /// Armature inductance La, H (0 leaves out the inductive term La·i·i').
    #[arg(long, default_value_t = 0.0)]
    pub inductance: f64,
    /// Half-width of the local quadratic fit of the angle giving ω and ω', s.
    #[arg(long, default_value_t = 0.02)]
    pub speed_window: f64,
    /// Half-width of the local quadratic smoothing of the current before the spline, s
    /// (0: spline through the raw samples, as the paper).
    #[arg(long, default_value_t = 0.02)]
    pub current_window: f64,
    /// Use the paper's printed eq. (18), which drops the Ke·ω'·i term.
    #[arg(long)]
    pub paper_rate: bool,
    /// Do not normalise time and power (angles then depend on units; the paper taken
    /// literally).
    #[arg(long)]
    pub raw: bool,
    /// Skip (and report on stderr) operations that cannot be read or strokes whose
    /// features cannot be computed, instead of stopping at the first.
    #[arg(long)]
    pub skip_bad: bool,
    /// Output format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
}

struct Row {
    operation_id: String,
    door_id: String,
    profile_s: f64,
    direction: Direction,
    label: Option<String>,
    attributes: Vec<f64>,
}

fn parse_segment(s: &str) -> anyhow::Result<[f64; 2]> {
    let (a, b) = s
        .split_once(',')
        .with_context(|| format!("--segment: expected START,END (e.g. 0.1,0.9), found `{s}`"))?;
    let p = |v: &str| -> anyhow::Result<f64> {
        v.trim()
            .parse::<f64>()
            .with_context(|| format!("--segment: `{v}` is not a number"))
    };
    Ok([p(a)?, p(b)?])
}

/// Runs `doorwatch features`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let opts = if args.skip_bad {
        ReadOptions::skip()
    } else {
        ReadOptions::default()
    };
    let source = Source::open(&args.dataset, &opts)
        .with_context(|| format!("cannot open dataset {}", args.dataset.display()))?;
    let kt = match args.torque_constant {
        Some(k) => k,
        None => source.info()?.torque_constant.unwrap_or(1.0),
    };
    let config = PowerRateConfig {
        inductance_h: args.inductance,
        torque_constant: kt,
        discrete_degree: args.discrete_degree,
        segment: parse_segment(&args.segment)?,
        speed_window_s: args.speed_window,
        current_window_s: args.current_window,
        normalise: !args.raw,
        rate: if args.paper_rate {
            RateForm::Paper
        } else {
            RateForm::Full
        },
    };
    let pr = PowerRate::new(config.clone())?;
    let dirs: Vec<Direction> = match args.direction.as_str() {
        "open" => vec![Direction::Open],
        "close" => vec![Direction::Close],
        _ => Direction::BOTH.to_vec(),
    };
    let pb = source_progress(&source, "features");
    let mut rows: Vec<Row> = Vec::new();
    let mut problems: Vec<String> = Vec::new();
    let mut batches = source.batches(&opts, 256)?;
    while let Some(batch) = batches.next() {
        let batch = batch?;
        for s in &batch.skipped {
            problems.push(format!(
                "operation {}: {}",
                s.operation_id.as_deref().unwrap_or("?"),
                s.error
            ));
        }
        let results: Vec<Result<Row, String>> = batch
            .operations
            .par_iter()
            .flat_map_iter(|op| dirs.iter().map(move |&d| (op, d)))
            .map_init(FeatureScratch::default, |scratch, (op, d)| {
                let mut out = vec![0.0; pr.len()];
                pr.compute_into(op.strokes.get(d), scratch, &mut out)
                    .map(|_| Row {
                        operation_id: op.operation_id.clone(),
                        door_id: op.door_id.clone(),
                        profile_s: op.profile_s,
                        direction: d,
                        label: op.label.clone(),
                        attributes: out,
                    })
                    .map_err(|e| format!("operation {} ({d}): {e}", op.operation_id))
            })
            .collect();
        for r in results {
            match r {
                Ok(row) => rows.push(row),
                Err(e) if args.skip_bad => problems.push(e),
                Err(e) => {
                    pb.finish_and_clear();
                    bail!("{e} (use --skip-bad to skip such strokes)");
                }
            }
        }
        pb.set_position(batches.position());
    }
    pb.finish_and_clear();
    if opts.on_error == OnError::Skip && !problems.is_empty() {
        eprintln!("skipped {} item(s):", problems.len());
        for p in &problems {
            eprintln!("  {p}");
        }
    }
    let names = config.attribute_names();
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    match write_rows(&mut w, args.format, &config, &names, &rows, &problems) {
        // A closed pipe (`| head`) is not an error.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        r => Ok(r?),
    }
}

fn write_rows(
    w: &mut impl Write,
    format: Format,
    config: &PowerRateConfig,
    names: &[String],
    rows: &[Row],
    problems: &[String],
) -> std::io::Result<()> {
    match format {
        Format::Csv => {
            write!(w, "operation_id,door_id,profile_s,direction,label")?;
            for n in names {
                write!(w, ",{n}")?;
            }
            writeln!(w)?;
            for r in rows {
                write!(
                    w,
                    "{},{},{},{},{}",
                    csv_field(&r.operation_id),
                    csv_field(&r.door_id),
                    r.profile_s,
                    r.direction,
                    csv_field(r.label.as_deref().unwrap_or(""))
                )?;
                for v in &r.attributes {
                    write!(w, ",{v}")?;
                }
                writeln!(w)?;
            }
        }
        Format::Table => {
            write!(
                w,
                "{:<14} {:<10} {:>5} {:<5} {:<8}",
                "operation", "door", "O/C", "dir", "label"
            )?;
            for n in names {
                write!(w, " {n:>6}")?;
            }
            writeln!(w)?;
            for r in rows {
                write!(
                    w,
                    "{:<14} {:<10} {:>5} {:<5} {:<8}",
                    r.operation_id,
                    r.door_id,
                    r.profile_s,
                    r.direction.as_str(),
                    r.label.as_deref().unwrap_or("-")
                )?;
                for v in &r.attributes {
                    write!(w, " {v:>6.3}")?;
                }
                writeln!(w)?;
            }
            writeln!(w, "{} strokes, D = {}", rows.len(), names.len())?;
        }
        Format::Json | Format::Jsonl => {
            let objs: Vec<serde_json::Value> = rows
                .iter()
                .map(|r| {
                    let mut o = serde_json::json!({
                        "operation_id": r.operation_id,
                        "door_id": r.door_id,
                        "profile_s": r.profile_s,
                        "direction": r.direction,
                        "label": r.label,
                    });
                    if let Some(m) = o.as_object_mut() {
                        for (n, v) in names.iter().zip(&r.attributes) {
                            m.insert(n.clone(), serde_json::json!(v));
                        }
                    }
                    o
                })
                .collect();
            if format == Format::Json {
                let doc = serde_json::json!({
                    "config": config,
                    "attributes": names,
                    "strokes": objs,
                    "skipped": problems,
                });
                writeln!(
                    w,
                    "{}",
                    serde_json::to_string_pretty(&doc).map_err(std::io::Error::other)?
                )?;
            } else {
                for o in objs {
                    writeln!(w, "{o}")?;
                }
            }
        }
    }
    w.flush()
}
