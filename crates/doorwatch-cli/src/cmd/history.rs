//! `diagnose` and `evaluate` on a fleet history: per-door state (`doorwatch::door`),
//! maintenance events, the calibration first pass, the history's CSV columns.

use super::common::{csv_field, num};
use anyhow::{Context, bail};
use doorwatch::batch::{self, DoorUnits, Event, Sink};
use doorwatch::dataset::{self, ReadOptions, Source};
use doorwatch::diagnose::DoorModel;
use doorwatch::door::{
    DoorEvent, Fleet, HistoryConfig, HistoryJob, HistoryOutput, calibrate_source, door_events,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// `--history`: whether operations carry per-door state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HistoryMode {
    /// A history when every operation of a dataset folder has `started_at`.
    Auto,
    /// Always (an error when an operation has no `started_at`).
    On,
    /// Never: every operation judged on its own against the fleet model.
    Off,
}

/// `--calibrate`: the first pass over a history for a model without calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CalibrateMode {
    /// Calibrate from the history's commissioning operations when the model has none.
    Auto,
    /// Never (the model's calibration or none).
    Off,
}

/// The history options shared by `diagnose` and `evaluate`.
#[derive(Debug, Clone, clap::Args)]
pub struct HistoryArgs {
    /// Per-door state: auto (when every operation has `started_at`), on, off.
    #[arg(long, value_enum, default_value = "auto")]
    pub history: HistoryMode,
    /// Maintenance events (door_id,at,kind[,note]). Default: the dataset's events.csv
    /// when it has one.
    #[arg(long, value_name = "FILE")]
    pub events: Option<PathBuf>,
    /// Calibrate a model without a fleet calibration from the history's commissioning
    /// operations first: auto or off.
    #[arg(long, value_enum, default_value = "auto")]
    pub calibrate: CalibrateMode,
    /// Operations that commission a door (its own healthy reference).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub commissioning_ops: usize,
}

impl Default for HistoryArgs {
    /// The command line's defaults.
    fn default() -> Self {
        HistoryArgs {
            history: HistoryMode::Auto,
            events: None,
            calibrate: CalibrateMode::Auto,
            commissioning_ops: 20,
        }
    }
}

impl HistoryArgs {
    /// The history settings.
    pub fn config(&self) -> HistoryConfig {
        HistoryConfig {
            commissioning_ops: self.commissioning_ops,
            ..HistoryConfig::default()
        }
    }
}

/// Whether `source` is run as a history.
pub fn is_history(source: &Source, mode: HistoryMode) -> anyhow::Result<bool> {
    if mode == HistoryMode::Off {
        return Ok(false);
    }
    let Some(d) = source.as_folder() else {
        if mode == HistoryMode::On {
            bail!(
                "--history on needs a dataset folder (its manifest orders every door's \
                 operations), not a {} source",
                source.kind().as_str()
            );
        }
        return Ok(false);
    };
    let missing = d.entries().iter().find(|e| e.started_at.is_none());
    match (mode, missing) {
        (_, None) => Ok(!d.entries().is_empty()),
        (HistoryMode::On, Some(e)) => bail!(
            "--history on: operation `{}` (manifest.csv line {}) has no started_at",
            e.operation_id,
            e.line
        ),
        _ => Ok(false),
    }
}

/// The events: `--events FILE`, else the dataset's `events.csv` when present.
pub fn load_events(
    given: Option<&Path>,
    source: &Source,
) -> anyhow::Result<HashMap<String, Vec<DoorEvent>>> {
    let path = match given {
        Some(p) => p.to_path_buf(),
        None => {
            let p = source.path().join("events.csv");
            if !p.is_file() {
                return Ok(HashMap::new());
            }
            p
        }
    };
    let ev = dataset::read_events(&path)?;
    eprintln!("events: {} from {}", ev.len(), path.display());
    Ok(door_events(&ev))
}

/// The model to run the history with: the calibrated one after a first pass when the
/// model has no calibration and `--calibrate auto`.
pub fn calibrated(
    model: DoorModel,
    source: &Source,
    opts: &ReadOptions,
    args: &HistoryArgs,
) -> anyhow::Result<DoorModel> {
    if model.calibration().is_some() || args.calibrate == CalibrateMode::Off {
        return Ok(model);
    }
    let c = calibrate_source(&model, source, opts, args.commissioning_ops)
        .context("calibration first pass")?;
    eprintln!(
        "the model has no fleet calibration: calibrated it from the first {} operations of \
         every door (--calibrate off to skip; `doorwatch calibrate` to keep it)",
        args.commissioning_ops
    );
    if let Some(cal) = c.model.calibration() {
        eprintln!("{}", calibration_text(cal));
    }
    Ok(c.model)
}

/// The lines of a temperature model: its data and each coefficient ± its standard error.
pub fn temperature_text(t: &doorwatch::diagnose::TemperatureModel) -> String {
    use doorwatch::diagnose::OperationParams;
    let mut s = format!(
        "\n  temperature ({} operations, {:.1} … {:.1} °C), d ln x / dT per °C ± standard error:",
        t.operations, t.range_c[0], t.range_c[1]
    );
    for k in 0..6 {
        s.push_str(&format!(
            "\n    {:<8} {:+.5} ± {:.5}",
            OperationParams::NAMES[k],
            t.coef[k],
            t.se[k]
        ));
    }
    s
}

/// A readable summary of a calibration.
pub fn calibration_text(c: &doorwatch::diagnose::FleetCalibration) -> String {
    let mut s = format!(
        "calibration: {} doors, {} operations{}",
        c.doors,
        c.operations,
        if c.excluded.is_empty() {
            String::new()
        } else {
            format!(
                ", {} door(s) left out: {}",
                c.excluded.len(),
                c.excluded.join("; ")
            )
        }
    );
    match &c.temperature {
        Some(t) => s.push_str(&temperature_text(t)),
        None => s.push_str("\n  temperature: none (no ambient_c): slow re-baselining only"),
    }
    s.push_str("\n  spread, sd of log parameters, between doors / within a door:");
    for k in 0..6 {
        s.push_str(&format!(
            "\n    {:<8} {:.4} / {:.4}",
            doorwatch::diagnose::OperationParams::NAMES[k],
            c.between_cov[k * 7].sqrt(),
            c.within_cov[k * 7].sqrt()
        ));
    }
    s
}

use doorwatch::door::HISTORY_COLUMNS;

/// The history fields of one row, CSV.
pub fn history_fields(o: &HistoryOutput) -> String {
    let r = &o.report;
    [
        csv_field(&o.started_at.map(dataset::format_time).unwrap_or_default()),
        r.door_state.as_str().to_string(),
        r.operations_in_reference.to_string(),
        num(r.health_index),
        num(r.trend),
        num(r.ops_to_limit),
        num(r.days_to_limit),
        num(r.days_lo),
        num(r.days_hi),
    ]
    .join(",")
}

/// Runs a history: one unit per door, in time order, results to `sink` door by door.
pub fn run<K>(
    model: &DoorModel,
    source: &Source,
    opts: &ReadOptions,
    args: &HistoryArgs,
    events: HashMap<String, Vec<DoorEvent>>,
    sink: &mut K,
) -> anyhow::Result<batch::Stats>
where
    K: Sink<batch::DoorUnit, HistoryOutput, Error = anyhow::Error>,
{
    let fleet = Fleet::new(model, args.config())?;
    let job = HistoryJob::new(fleet, events);
    let mut units = DoorUnits::by_time(source, opts)?;
    let total = source.as_folder().map_or(0, |d| d.entries().len()) as u64;
    let pb = super::common::progress(total, "diagnose");
    let mut shown = Shown {
        inner: sink,
        pb: &pb,
    };
    let r = batch::run(
        &mut units,
        &job,
        &mut shown,
        &batch::Options { per_thread: 256 },
    );
    pb.finish_and_clear();
    r.map_err(|e| match e {
        batch::BatchError::Operation(e)
        | batch::BatchError::Input(e)
        | batch::BatchError::Options(e) => anyhow::Error::new(e),
        batch::BatchError::Sink(e) => e,
    })
}

struct Shown<'a, K> {
    inner: &'a mut K,
    pb: &'a indicatif::ProgressBar,
}

impl<K> Sink<batch::DoorUnit, HistoryOutput> for Shown<'_, K>
where
    K: Sink<batch::DoorUnit, HistoryOutput, Error = anyhow::Error>,
{
    type Error = anyhow::Error;
    fn unit(
        &mut self,
        unit: &batch::DoorUnit,
        events: Vec<Event<HistoryOutput>>,
    ) -> anyhow::Result<()> {
        self.pb.inc(events.len() as u64);
        self.inner.unit(unit, events)
    }
}

/// Prints the rows of a history (`diagnose` on a history) and counts the verdicts.
struct Printed<W> {
    out: W,
    format: super::common::Format,
    counts: HashMap<(doorwatch::diagnose::Verdict, String), usize>,
    problems: Vec<String>,
}

impl<W: std::io::Write> Sink<batch::DoorUnit, HistoryOutput> for Printed<W> {
    type Error = anyhow::Error;

    fn unit(
        &mut self,
        _: &batch::DoorUnit,
        events: Vec<Event<HistoryOutput>>,
    ) -> anyhow::Result<()> {
        use super::common::Format;
        for e in events {
            let o = match e {
                Event::Output(o) => o,
                Event::Skipped(s) => {
                    self.problems.push(super::common::describe_skip(None, &s));
                    continue;
                }
            };
            match self.format {
                Format::Csv | Format::Table => writeln!(
                    self.out,
                    "{},{}",
                    super::diagnose::csv_row(&o.diagnosis),
                    history_fields(&o)
                )?,
                Format::Jsonl | Format::Json => {
                    let mut v = serde_json::to_value(&o.diagnosis)?;
                    if let Some(m) = v.as_object_mut() {
                        m.insert(
                            "started_at".into(),
                            serde_json::json!(o.started_at.map(dataset::format_time)),
                        );
                        m.insert("door".into(), serde_json::to_value(&o.report)?);
                        if !o.events.is_empty() {
                            m.insert("events".into(), serde_json::json!(o.events));
                        }
                    }
                    writeln!(self.out, "{v}")?;
                }
            }
            *self
                .counts
                .entry((
                    o.diagnosis.verdict,
                    o.report.door_state.as_str().to_string(),
                ))
                .or_default() += 1;
        }
        Ok(())
    }
}

/// `doorwatch diagnose` on a history: rows door by door, each door in time order.
pub fn diagnose(
    model: DoorModel,
    source: &Source,
    opts: &ReadOptions,
    args: &HistoryArgs,
    format: super::common::Format,
    out: Option<&Path>,
) -> anyhow::Result<()> {
    use super::common::Format;
    use std::io::Write;
    if matches!(format, Format::Json | Format::Table) {
        bail!("a history writes --format csv or --format jsonl");
    }
    let events = load_events(args.events.as_deref(), source)?;
    let model = calibrated(model, source, opts, args)?;
    let sink_out: Box<dyn Write> = match out {
        Some(p) => Box::new(
            std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?,
        ),
        None => Box::new(std::io::stdout().lock()),
    };
    let mut printed = Printed {
        out: std::io::BufWriter::new(sink_out),
        format,
        counts: HashMap::new(),
        problems: Vec::new(),
    };
    if format == Format::Csv {
        writeln!(
            printed.out,
            "{},{}",
            super::diagnose::csv_header(),
            HISTORY_COLUMNS.join(",")
        )?;
    }
    let r = run(&model, source, opts, args, events, &mut printed);
    printed.out.flush()?;
    r?;
    super::common::report_skipped(opts, &printed.problems);
    let mut keys: Vec<_> = printed.counts.into_iter().collect();
    keys.sort_by(|a, b| (a.0.0.as_str(), &a.0.1).cmp(&(b.0.0.as_str(), &b.0.1)));
    let summary: Vec<String> = keys
        .iter()
        .map(|((v, p), n)| format!("{} while {p} {n}", v.as_str()))
        .collect();
    eprintln!(
        "diagnosed a history of {} operation(s) door by door: {}",
        keys.iter().map(|k| k.1).sum::<usize>(),
        summary.join(", ")
    );
    if let Some(p) = out {
        eprintln!("wrote {}", p.display());
    }
    Ok(())
}

/// Collects a history's outputs (for `evaluate`).
#[derive(Default)]
struct Collected {
    rows: Vec<HistoryOutput>,
}

impl Sink<batch::DoorUnit, HistoryOutput> for Collected {
    type Error = anyhow::Error;
    fn unit(
        &mut self,
        _: &batch::DoorUnit,
        events: Vec<Event<HistoryOutput>>,
    ) -> anyhow::Result<()> {
        for e in events {
            if let Event::Output(o) = e {
                self.rows.push(o);
            }
        }
        Ok(())
    }
}

/// `doorwatch evaluate` on a history with answers: the fleet figures of the per-door
/// diagnosis beside the static model's on the same operations.
pub fn evaluate(
    model: DoorModel,
    source: &Source,
    opts: &ReadOptions,
    args: &HistoryArgs,
    answers: Option<&Path>,
    json: bool,
) -> anyhow::Result<()> {
    let FleetEvaluation {
        per_door,
        fixed,
        model,
        ..
    } = fleet_evaluation(model, source, opts, args, answers)?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({
                "per_door": per_door,
                "static": fixed,
                "calibration": model.calibration(),
            }))?
        );
        return Ok(());
    }
    println!("{}", fleet_text(&per_door, &fixed));
    Ok(())
}

/// What [`fleet_evaluation`] found.
pub struct FleetEvaluation {
    /// The fleet figures with per-door state.
    pub per_door: doorwatch::door::FleetFigures,
    /// The same of the static model (each operation on its own).
    pub fixed: doorwatch::door::FleetFigures,
    /// The model used (calibrated if it had no calibration).
    pub model: DoorModel,
    /// Every door that had a fault (by the answers): its fault class and, per operation
    /// of the door in time order, the health index and whether the verdict was a fault.
    pub trends: Vec<crate::report::DoorTrend>,
}

/// A history with answers diagnosed with per-door state and by the static model: the
/// fleet figures of each, the model used (calibrated if it had no calibration and
/// `args.calibrate` allows) and the faulty doors' trends. Shared by `evaluate` and
/// `demo`.
pub fn fleet_evaluation(
    model: DoorModel,
    source: &Source,
    opts: &ReadOptions,
    args: &HistoryArgs,
    answers: Option<&Path>,
) -> anyhow::Result<FleetEvaluation> {
    use doorwatch::door::{FleetRow, fleet_figures};
    let answers = super::common::read_answers(source, answers)?
        .context("a history's fleet figures need answers (answers.csv or --answers FILE)")?;
    let events = load_events(args.events.as_deref(), source)?;
    let model = calibrated(model, source, opts, args)?;
    let mut got = Collected::default();
    run(&model, source, opts, args, events, &mut got)?;
    // The static model: each operation on its own (what `--history off` gives).
    let statics: HashMap<String, doorwatch::diagnose::Diagnosis> = {
        let (ops, _) = super::common::read_all(source, opts, "static")?;
        use rayon::prelude::*;
        ops.par_iter()
            .map_init(doorwatch::diagnose::Scratch::new, |s, op| {
                (op.operation_id.clone(), model.diagnose_with(op, s))
            })
            .collect()
    };
    let label = |id: &str| {
        answers
            .get(id)
            .map(|a| (a.label.as_str(), a.severity))
            .unwrap_or(("", 0.0))
    };
    let mut rows = Vec::new();
    let mut static_rows = Vec::new();
    for o in &got.rows {
        let d = &o.diagnosis;
        let (l, sev) = label(&d.operation_id);
        if l.is_empty() {
            continue;
        }
        rows.push(FleetRow {
            door_id: &d.door_id,
            verdict: d.verdict,
            class: &d.class,
            label: l,
            severity: sev,
            phase: o.report.door_state,
        });
        if let Some(s) = statics.get(&d.operation_id) {
            static_rows.push(FleetRow {
                door_id: &d.door_id,
                verdict: s.verdict,
                class: &s.class,
                label: l,
                severity: sev,
                phase: o.report.door_state,
            });
        }
    }
    let per_door = fleet_figures(&rows, 0.3);
    let fixed = fleet_figures(&static_rows, 0.3);
    // The faulty doors' trends, in the order the figures list them.
    let trends = per_door
        .faulty_doors
        .iter()
        .map(|f| crate::report::DoorTrend {
            door_id: f.door_id.clone(),
            label: f.label.clone(),
            points: got
                .rows
                .iter()
                .filter(|o| o.diagnosis.door_id == f.door_id)
                .map(|o| {
                    (
                        o.report.health_index,
                        o.diagnosis.verdict == doorwatch::diagnose::Verdict::Fault,
                    )
                })
                .collect(),
        })
        .collect();
    Ok(FleetEvaluation {
        per_door,
        fixed,
        model,
        trends,
    })
}

/// The fleet figures as text, per-door beside static.
pub fn fleet_text(
    per_door: &doorwatch::door::FleetFigures,
    fixed: &doorwatch::door::FleetFigures,
) -> String {
    let pct = |x: f64| format!("{:.2} %", 100.0 * x);
    let sev = |x: Option<f64>| x.map_or("never".to_string(), |v| format!("{:.0} %", 100.0 * v));
    // One row: its title and the same figure of each model.
    let row =
        |s: &mut String, title: &str, f: &dyn Fn(&doorwatch::door::FleetFigures) -> String| {
            s.push_str(&format!(
                "{title:<48}{:>14}   {:>12}\n",
                f(per_door),
                f(fixed)
            ));
        };
    let ratio = |n: usize, of: usize, rate: Option<f64>| match rate {
        Some(r) => format!("{n} / {of} ({})", pct(r)),
        None => format!("{n} / {of}"),
    };
    let mut s = String::from(
        "fleet figures                                   per-door model   static model\n",
    );
    row(&mut s, "false alarms after commissioning", &|f| {
        ratio(
            f.false_alarms,
            f.healthy_monitored,
            Some(f.false_alarm_rate()),
        )
    });
    row(&mut s, "alarms while commissioning (healthy)", &|f| {
        ratio(f.commissioning_alarms, f.healthy_commissioning, None)
    });
    let title = format!(
        // Five spaces after it as ever (49 characters with a two-digit severity).
        "class accuracy, detected faults ≥ {:.0} % shift     ",
        100.0 * per_door.class_min_severity
    );
    row(&mut s, &title, &|f| {
        ratio(f.class_correct, f.classified, Some(f.class_accuracy()))
    });
    row(
        &mut s,
        "worst severity at a door's first 3 in a row",
        &|f| sev(f.worst_first_three()),
    );
    s.push_str("faulty doors (severity at first alarm / first 3 in a row, per-door | static):\n");
    for (a, b) in per_door.faulty_doors.iter().zip(&fixed.faulty_doors) {
        s.push_str(&format!(
            "  {:<10} {:<8} {:>6} / {:<6} | {:>6} / {:<6}\n",
            a.door_id,
            a.label,
            sev(a.first_alarm),
            sev(a.first_three),
            sev(b.first_alarm),
            sev(b.first_three)
        ));
    }
    s
}
