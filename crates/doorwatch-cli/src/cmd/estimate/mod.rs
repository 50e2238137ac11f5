//! `doorwatch estimate`: J, α, β for every stroke (LIF + least squares).

use super::common::{Format, check_streaming, csv_field, describe_skip, note_unread};
use crate::fleet::{self, Rows, Tally};
use anyhow::{Context, bail};
use doorwatch::Operation;
use doorwatch::batch::{Event, Job, Sink};
use doorwatch::dataset::{Direction, OnError, ReadOptions, Source, SourceKind, Truth, Work};
use doorwatch::estimate::accuracy::{EstimatedStroke, accuracy};
use doorwatch::estimate::{EstimateConfig, Estimator, Scratch, Solver, Window};
use std::collections::HashMap;
use std::io::Write;
use std::path::PathBuf;

mod rows;
use rows::*;

const LONG_HELP: &str = "\
Method (paper eqs. 4–7 with the corrections of NOTES.md): each stroke is oriented by its \
net motion (s = sign(θ_end − θ_start), so any sign convention works), filtered by the \
linear integral filter (window L samples, trapezoidal rule, O(1) per sample) and fitted \
by Γ2θ = b1·Γ0i − a1·Γ1θ + b2·T²; then J = Kt/b1, α = a1·J, β = −b2·J. β > 0 is the \
friction opposing the motion in both directions.

Windows: `whole` (default) uses every run of samples where the door moves faster than 10 % \
of its peak speed, away from the first and last 1 % of the travel (locks, seals, end \
stops) and away from breakaway and standstill; `paper` is 0.8–2.2 s as printed — at \
constant speed the three regressors are collinear and the stroke comes out \
`identifiable = false`; `A..B` is any interval in seconds after the first sample.

Defaults were chosen from measurements on two independent simulators (docs/estimation.md): \
L = round(0.03 s / Ts) (30 samples at 1 ms, 117 at 256 µs), least squares. \
`--solver iv` uses instruments from a smoothed angle (helps at short windows with fine \
encoders), `--solver rls` is the paper's recursive least squares (λ = 1 gives the batch \
answer; λ < 1 weights the end of the stroke).

Output: one row per stroke with operation_id, door_id, profile_s, direction, label, J, \
alpha, beta, their standard errors (block sandwich over blocks of 4L rows), rows, \
residual_rms (rad, units of Γ2θ), r2, condition (of the column-scaled normal matrix), \
identifiable, lif_window, sample_period_s, start_s, end_s and `error` for a stroke that \
cannot be estimated (no motion, too short, singular, non-uniform sampling) — such a stroke \
is reported, never dropped. Kt is --torque-constant, else dataset.toml's \
torque_constant, else 1.0 (parameters per unit torque constant).

--truth compares with the dataset's truth.csv: each row gains the true values and the \
relative errors, and an accuracy table (median and 90th-percentile |relative error| of J, \
α, β per direction and sample period, and the number of unidentifiable strokes) follows \
the rows (on stderr for csv/json/jsonl, so that stdout stays machine-readable). Errors are \
those of J/Kt, α/Kt, β/Kt against truth's J/Ke, …: the estimator's own error, whatever \
torque constant is given. --summary prints only the accuracy table (on stdout).

Fleet archives: DATASET may also be a folder of datasets (dataset folders, .jsonl and \
.parquet files at any depth; rows then start with a `dataset` column naming the member) or \
a Parquet archive (docs/format.md). These, and any run with --out FILE, stream: all cores, \
memory bounded by a few operations per thread, a progress bar with rate and ETA; with \
--out the rows go to FILE.partial and a journal FILE.journal records checkpoints, so an \
interrupted run continues with --resume without redoing or doubling any row; FILE appears \
when the run completes. Streaming runs write csv or jsonl and do not take --truth.

  doorwatch estimate rig/ > params.csv
  doorwatch estimate fleet-archive/ --out params.csv      # Ctrl-C, then: ... --resume
  doorwatch estimate rig/ --truth --summary
  doorwatch estimate rig/ --window paper --truth --summary --format table
  doorwatch estimate ops.jsonl --solver rls --forgetting 0.999 --format jsonl";

/// Arguments of `doorwatch estimate`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Dataset folder or JSON Lines file.
    pub dataset: PathBuf,
    /// Torque constant Kt, N m/A referred to the recorded shaft. Default: the dataset's
    /// `torque_constant` (dataset.toml), else 1.0.
    #[arg(long, value_name = "K")]
    pub torque_constant: Option<f64>,
    /// Estimation window: `whole` (the moving part of the stroke), `paper` (0.8–2.2 s, as
    /// printed) or `A..B` (seconds after the first sample) [default: whole].
    #[arg(long, value_name = "whole|paper|A..B", value_parser = parse_window)]
    pub window: Option<Window>,
    /// LIF window L, samples. Default: round(--lif-span / Ts).
    #[arg(long, value_name = "L")]
    pub lif_window: Option<usize>,
    /// LIF window span used when --lif-window is not given, s [default: 0.03].
    #[arg(long, value_name = "SECONDS")]
    pub lif_span: Option<f64>,
    /// Solver: ls (batch least squares), rls (recursive, with --forgetting) or iv
    /// (instrumental variables) [default: ls].
    #[arg(long, value_name = "ls|rls|iv", value_parser = parse_solver)]
    pub solver: Option<Solver>,
    /// RLS forgetting factor λ per row, in (0, 1] [default: 1].
    #[arg(long, value_name = "LAMBDA")]
    pub forgetting: Option<f64>,
    /// Condition-number bound of `identifiable` [default: 1e4].
    #[arg(long, value_name = "C")]
    pub max_condition: Option<f64>,
    /// Estimation settings from a TOML file (every key optional; the options above
    /// override it). Keys: torque_constant, window, lif_window, lif_span_s, solver,
    /// forgetting, motion_threshold, end_zone, speed_span_s, iv_smoothing, max_condition,
    /// max_jitter, min_rows. `--print-config` shows them with their values.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print the effective settings as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
    /// Strokes to estimate: open, close or both.
    #[arg(long, default_value = "both", value_parser = ["open", "close", "both"])]
    pub direction: String,
    /// Compare with truth.csv: add true values and relative errors, print the accuracy
    /// table.
    #[arg(long)]
    pub truth: bool,
    /// With --truth: print only the accuracy table.
    #[arg(long, requires = "truth")]
    pub summary: bool,
    /// Skip (and report on stderr) operations that cannot be read, instead of stopping.
    /// Strokes that cannot be estimated are always reported in the `error` column.
    #[arg(long)]
    pub skip_bad: bool,
    /// Output format.
    #[arg(long, value_enum, default_value = "csv")]
    pub format: Format,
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

fn parse_window(s: &str) -> Result<Window, String> {
    s.parse()
}

fn parse_solver(s: &str) -> Result<Solver, String> {
    s.parse()
}

/// One output row: a stroke and, with `--truth`, its true values.
struct Row {
    stroke: EstimatedStroke,
    truth: Option<Truth>,
}

impl Row {
    /// Relative errors of J/Kt, α/Kt, β/Kt against truth (J/Ke, …).
    fn errors(&self, kt: f64) -> Option<[f64; 3]> {
        self.stroke.errors(self.truth.as_ref()?, kt)
    }
}

fn effective_config(args: &Args, info_kt: Option<f64>) -> anyhow::Result<EstimateConfig> {
    // Priority of Kt: --torque-constant, the --config file's key, dataset.toml, 1.0.
    let (mut cfg, file_has_kt) = match &args.config {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("cannot read {}", p.display()))?;
            let cfg =
                EstimateConfig::from_toml(&text).with_context(|| format!("{}", p.display()))?;
            let has = text
                .lines()
                .any(|l| l.trim_start().starts_with("torque_constant"));
            (cfg, has)
        }
        None => (EstimateConfig::default(), false),
    };
    if let Some(k) = args.torque_constant {
        cfg.torque_constant = k;
    } else if let (false, Some(k)) = (file_has_kt, info_kt) {
        cfg.torque_constant = k;
    }
    if let Some(w) = args.window {
        cfg.window = w;
    }
    if let Some(l) = args.lif_window {
        cfg.lif_window = Some(l);
    }
    if let Some(s) = args.lif_span {
        cfg.lif_span_s = s;
    }
    if let Some(s) = args.solver {
        cfg.solver = s;
    }
    if let Some(f) = args.forgetting {
        cfg.forgetting = f;
    }
    if let Some(c) = args.max_condition {
        cfg.max_condition = c;
    }
    cfg.check()?;
    Ok(cfg)
}

/// Runs `doorwatch estimate`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let opts = if args.skip_bad {
        ReadOptions::skip()
    } else {
        ReadOptions::default()
    };
    let source = Source::open(&args.dataset, &opts)
        .with_context(|| format!("cannot open dataset {}", args.dataset.display()))?;
    let info = match source.info() {
        // Archive members that disagree on the torque constant need it given explicitly.
        Err(_) if args.torque_constant.is_some() && source.as_archive().is_some() => {
            Default::default()
        }
        r => r?,
    };
    let cfg = effective_config(&args, info.torque_constant)?;
    if args.print_config {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    let estimator = Estimator::new(cfg.clone())?;
    let dirs: Vec<Direction> = match args.direction.as_str() {
        "open" => vec![Direction::Open],
        "close" => vec![Direction::Close],
        _ => Direction::BOTH.to_vec(),
    };
    let streaming =
        args.out.is_some() || matches!(source.kind(), SourceKind::Archive | SourceKind::Parquet);
    if streaming {
        return run_streaming(&args, &source, &opts, &estimator, &dirs);
    }
    let truth: Option<HashMap<(String, Direction), Truth>> = if args.truth {
        let rows = source.truth()?.with_context(|| {
            format!(
                "--truth: {} has no truth.csv (simulated datasets carry one)",
                args.dataset.display()
            )
        })?;
        Some(
            rows.into_iter()
                .map(|t| ((t.operation_id.clone(), t.direction), t))
                .collect(),
        )
    } else {
        None
    };
    let job = EstimateJob {
        estimator: &estimator,
        dirs: &dirs,
    };
    let mut kept = Kept {
        rows: Vec::new(),
        problems: Vec::new(),
        truth: truth.as_ref(),
    };
    fleet::run_plain(&source, &opts, &job, &mut kept, "estimate")?;
    let Kept { rows, problems, .. } = kept;
    if opts.on_error == OnError::Skip && !problems.is_empty() {
        eprintln!(
            "skipped {} operation(s) that could not be read:",
            problems.len()
        );
        for p in &problems {
            eprintln!("  {p}");
        }
    }
    if truth.is_some() {
        let missing = rows.iter().filter(|r| r.truth.is_none()).count();
        if missing > 0 {
            eprintln!(
                "warning: {missing} stroke(s) have no row in truth.csv (left out of the accuracy table)"
            );
        }
    }
    let failed = rows.iter().filter(|r| r.stroke.result.is_err()).count();
    if failed > 0 && !args.summary {
        eprintln!(
            "{failed} of {} stroke(s) could not be estimated (see the `error` column)",
            rows.len()
        );
    }
    let kt = cfg.torque_constant;
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    let accuracy = truth.as_ref().map(|_| {
        let with_truth: Vec<(&EstimatedStroke, &Truth)> = rows
            .iter()
            .filter_map(|r| Some((&r.stroke, r.truth.as_ref()?)))
            .collect();
        accuracy(&with_truth, kt)
    });
    if args.summary {
        if let Some(acc) = &accuracy {
            write_accuracy(&mut w, acc, args.format, &cfg)?;
        }
        w.flush()?;
        return Ok(());
    }
    write_rows(&mut w, &rows, args.format, &cfg, truth.is_some(), &problems)?;
    w.flush()?;
    if let Some(acc) = &accuracy {
        if args.format == Format::Table {
            writeln!(w)?;
            write_accuracy(&mut w, acc, Format::Table, &cfg)?;
            w.flush()?;
        } else {
            let stderr = std::io::stderr();
            let mut e = stderr.lock();
            write_accuracy(&mut e, acc, Format::Table, &cfg)?;
        }
    }
    if rows.is_empty() {
        bail!("no strokes to estimate");
    }
    Ok(())
}

/// `doorwatch estimate`'s job: the estimates of an operation's strokes.
struct EstimateJob<'a> {
    estimator: &'a Estimator,
    dirs: &'a [Direction],
}

impl Job for EstimateJob<'_> {
    type Scratch = Scratch;
    type Output = Vec<EstimatedStroke>;

    fn scratch(&self) -> Scratch {
        Scratch::new()
    }

    fn process(&self, op: &Operation, scratch: &mut Scratch) -> Vec<EstimatedStroke> {
        self.dirs
            .iter()
            .map(|&d| {
                let r = self.estimator.estimate(op.strokes.get(d), scratch);
                EstimatedStroke::new(op, d, r)
            })
            .collect()
    }
}

/// The strokes of an in-memory `doorwatch estimate`, with their truth.
struct Kept<'a> {
    rows: Vec<Row>,
    problems: Vec<String>,
    truth: Option<&'a HashMap<(String, Direction), Truth>>,
}

impl Sink<Work, Vec<EstimatedStroke>> for Kept<'_> {
    type Error = anyhow::Error;

    fn unit(&mut self, _: &Work, events: Vec<Event<Vec<EstimatedStroke>>>) -> anyhow::Result<()> {
        for e in events {
            match e {
                Event::Output(strokes) => self.rows.extend(strokes.into_iter().map(|stroke| Row {
                    truth: self.truth.and_then(|t| {
                        t.get(&(stroke.operation_id.clone(), stroke.direction))
                            .cloned()
                    }),
                    stroke,
                })),
                Event::Skipped(s) => self.problems.push(describe_skip(None, &s)),
            }
        }
        Ok(())
    }
}

/// The rows of a streaming `doorwatch estimate` (csv or jsonl): one per stroke.
struct EstimateRows<'a> {
    estimator: &'a Estimator,
    dirs: &'a [Direction],
    format: Format,
}

impl Rows<Vec<EstimatedStroke>> for EstimateRows<'_> {
    fn header(&self, with_dataset: bool) -> String {
        match self.format {
            Format::Csv => format!(
                "{}{}\n",
                if with_dataset { "dataset," } else { "" },
                COLUMNS.join(",")
            ),
            _ => String::new(),
        }
    }

    fn write(
        &self,
        strokes: &Vec<EstimatedStroke>,
        dataset: Option<&str>,
        out: &mut Vec<u8>,
    ) -> Tally {
        let kt = self.estimator.config().torque_constant;
        let mut t = Tally::default();
        for s in strokes {
            t.rows += 1;
            t.failed += u64::from(s.result.is_err());
            if self.format == Format::Csv {
                if let Some(ds) = dataset {
                    out.extend_from_slice(csv_field(ds).as_bytes());
                    out.push(b',');
                }
                out.extend_from_slice(csv_line(s, None, kt, false).as_bytes());
            } else {
                let mut o = row_json(s, None, kt, false);
                if let (Some(ds), Some(m)) = (dataset, o.as_object_mut()) {
                    m.insert("dataset".into(), serde_json::json!(ds));
                }
                out.extend_from_slice(o.to_string().as_bytes());
            }
            out.push(b'\n');
        }
        t
    }

    fn fingerprint(&self) -> String {
        format!(
            "doorwatch {} estimate; format {:?}; directions {:?}; {}",
            env!("CARGO_PKG_VERSION"),
            self.format,
            self.dirs,
            self.estimator.config().to_toml().trim().replace('\n', "; ")
        )
    }
}

/// `estimate` over an archive, a Parquet file, or with `--out`: the fleet runner.
fn run_streaming(
    args: &Args,
    source: &Source,
    opts: &ReadOptions,
    estimator: &Estimator,
    dirs: &[Direction],
) -> anyhow::Result<()> {
    if args.truth {
        bail!(
            "--truth works on one dataset in memory and does not stream: drop --out (and \
             give one dataset folder) to compare with truth.csv"
        );
    }
    check_streaming(args.format, args.checkpoint)?;
    note_unread(source);
    let job = EstimateJob { estimator, dirs };
    let rows = EstimateRows {
        estimator,
        dirs,
        format: args.format,
    };
    let output = fleet::Output {
        path: args.out.clone(),
        resume: args.resume,
        force: args.force,
        checkpoint: std::time::Duration::from_secs_f64(args.checkpoint),
    };
    let summary = fleet::run(source, opts, &job, &rows, &output, "estimate")?;
    fleet::report(&summary, &output, "estimate");
    if summary.tally.rows == 0 {
        bail!("no strokes to estimate");
    }
    Ok(())
}
