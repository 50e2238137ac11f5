//! `doorwatch simulate`: the test rig. Simulates door operations and writes a dataset.

use anyhow::{Context, bail};
use doorwatch::sim::{
    DatasetSummary, FleetEventKind, FleetPlan, PlanOptions, SimConfig, SimError, Simulator,
    door_ids, parse_duration, parse_mix, parse_severity, write_dataset, write_fleet_dataset,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What `doorwatch simulate --help` shows after the options.
const AFTER_HELP: &str = "\
Simulates a bi-parting metro door (two 40 kg leaves on 3 kg carriages, 0.675 m stroke,
PMDC motor, 4:1 gearbox, 46 mm lead screw, 1024-line encoder on the spindle) under
closed-loop EDCU control, and writes a dataset folder: manifest.csv, one CSV per stroke
(time_s, current_a, voltage_v, angle_rad; opening strokes with increasing angle),
truth.csv (J, alpha, beta, Ke of every stroke), answers.csv (label, severity) and
dataset.toml (torque_constant). profile_s is the time from the motion command until the
reference reaches the end stop (creep included). The same seed gives the same bytes.
Design, defaults and formulas: docs/simulator.md; every setting: --print-config.

Examples:
  doorwatch simulate --out rig --operations 600 --seed 1
      the paper's experiment: normal/roller/nut x 2.5/3/3.5/4 s, 50 each
  doorwatch simulate --out train --operations 200 --mix normal=1
  doorwatch simulate --out est --operations 400 --mix normal=1 --spread 0.5
      healthy J, alpha, beta uniform in [0.5, 1.5] x nominal (estimator tests)
  doorwatch simulate --out fine -n 40 --sample-period 256us --encoder-lines 2500 --no-noise
  doorwatch simulate --out mixed -n 300 --doors 8 --severity 0.3..1 \\
      --mix normal=2,roller=1,nut=1,lubrication=1,obstruction=1,motor=1
  doorwatch simulate --print-config > door.toml     (edit, then --config door.toml)

Fleet histories (--fleet; settings: the [fleet] section of --print-config):
  trains x doors_per_train doors (default 4 x 6 = 24, ids T01-D1 .. T04-D6), each with
  healthy factors on J, alpha, beta drawn once per door (lognormal, mean 1, sd 5 %,
  20 %, 20 %), operated over 60 days from 2026-01-05T00:00:00Z, 4 times per door and day
  at random times within 05:00-24:00 (a real door makes ~300 operations a day: this is a
  thinned history). One ambient temperature for the fleet: seasonal mean (-1 C in late
  January, 19 C in July), daily cycle +-6 C coldest at 05:00, AR(1) weather sd 3 C,
  within -10..+30 C. Friction follows it: alpha(T) = alpha exp(0.0112 (20 - T)),
  beta(T) = beta exp(0.00194 (20 - T)) (+40 % and +6 % at -10 C); J does not. A third of
  the doors develop a fault (roller, nut in turn) after at least 30 operations: severity
  1/g, 2/g, .., 1 over g = 20..60 operations, 15 more operations at 1, then a repair
  event, healthy again; a quarter of the healthy doors get one routine maintenance.
  Also written: started_at and ambient_c in the manifest (--no-ambient: no ambient_c),
  events.csv (the maintenance events). Operations are in time order, ids <door>-<n>.
  doorwatch simulate --fleet --out fleet --seed 1
  doorwatch simulate --fleet --out small --trains 1 --doors-per-train 3 --days 15 \\
      --ops-per-day 6 --no-ambient";

/// Arguments of `doorwatch simulate`.
#[derive(Debug, clap::Args)]
#[command(after_help = AFTER_HELP)]
pub struct Args {
    /// Output folder (created; must not already hold a dataset).
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    out: Option<PathBuf>,

    /// Number of operations (each one opening and one closing stroke).
    #[arg(long, short = 'n', value_name = "N", default_value_t = 120)]
    operations: usize,

    /// Master seed. Operation k is simulated with a seed derived from (seed, k) only, so
    /// the output is the same whatever the number of threads.
    #[arg(long, value_name = "S", default_value_t = 1)]
    seed: u64,

    /// Open/close time settings in seconds (comma-separated); each class cycles
    /// through them, so they are spread evenly. Accepted: [2.5, 4] s (edcu.profile_range_s).
    #[arg(
        long,
        value_name = "LIST",
        default_value = "2.5,3,3.5,4",
        value_delimiter = ','
    )]
    profiles: Vec<f64>,

    /// Class mix as CLASS=WEIGHT pairs; counts are exact shares (largest remainder).
    /// Classes: normal, roller, nut, lubrication, obstruction, motor.
    /// Default: normal=1,roller=1,nut=1 (the paper's three conditions).
    #[arg(long, value_name = "MIX", conflicts_with = "faults")]
    mix: Option<String>,

    /// Shorthand for a mix: normal plus these faults, equal shares
    /// (e.g. `--faults roller,nut`; `--faults none` for healthy doors only).
    #[arg(long, value_name = "LIST")]
    faults: Option<String>,

    /// Fault severity in [0, 1], or a range LO..HI drawn uniformly per operation.
    /// Severity 1 gives the paper's Table 4 shifts.
    #[arg(long, value_name = "S|LO..HI", default_value = "1")]
    severity: String,

    /// Sample period of the recorded signals: 1ms, 256us (the paper), 4.096ms, or
    /// seconds (0.001). Overrides sensors.sample_period_s.
    #[arg(long, value_name = "T")]
    sample_period: Option<String>,

    /// Doors: a number N (ids PREFIX1..PREFIXN) or a comma-separated list of ids.
    /// Operations are assigned to the doors in turn.
    #[arg(long, value_name = "N|LIST", default_value = "1")]
    doors: String,

    /// Prefix of generated door ids.
    #[arg(long, value_name = "P", default_value = "T01-D")]
    door_prefix: String,

    /// Draw each operation's healthy J, alpha, beta independently and uniformly in
    /// [1-F, 1+F] x nominal (recorded in truth.csv) instead of the small normal
    /// variation. Overrides variation.spread.
    #[arg(long, value_name = "F")]
    spread: Option<f64>,

    /// Encoder lines per spindle revolution (x4 counts). Overrides sensors.encoder_lines.
    #[arg(long, value_name = "N")]
    encoder_lines: Option<u32>,

    /// Current sensor noise (standard deviation), A. Overrides sensors.current_noise_a.
    #[arg(long, value_name = "A")]
    current_noise: Option<f64>,

    /// Voltage noise (standard deviation), V. Overrides sensors.voltage_noise_v.
    #[arg(long, value_name = "V")]
    voltage_noise: Option<f64>,

    /// No current/voltage noise and no ADC steps (the encoder stays quantized).
    #[arg(long)]
    no_noise: bool,

    /// Door, motor, EDCU, sensor, variation and fault settings (TOML; every key
    /// optional). See `--print-config` for all keys, their meaning and defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,

    /// Print the configuration (built-in defaults, or --config with the options above
    /// applied) as documented TOML and exit.
    #[arg(long)]
    print_config: bool,

    /// Keep operations grouped by class instead of shuffling them (by the seed).
    #[arg(long)]
    grouped: bool,

    /// Simulate a fleet history (trains x doors over days, ambient temperature, growing
    /// faults, maintenance events; see below and the [fleet] config section) instead of
    /// a plan of --operations.
    #[arg(long, conflicts_with_all = ["operations", "mix", "faults", "severity", "doors", "door_prefix", "profiles", "grouped"])]
    fleet: bool,

    /// Number of trains of the fleet. Overrides fleet.trains (default 4).
    #[arg(long, value_name = "N", requires = "fleet")]
    trains: Option<u32>,

    /// Doors per train. Overrides fleet.doors_per_train (default 6).
    #[arg(long, value_name = "N", requires = "fleet")]
    doors_per_train: Option<u32>,

    /// Days of history. Overrides fleet.days (default 60).
    #[arg(long, value_name = "N", requires = "fleet")]
    days: Option<u32>,

    /// Operations per door and day. Overrides fleet.operations_per_day (default 4).
    #[arg(long, value_name = "N", requires = "fleet")]
    ops_per_day: Option<u32>,

    /// Leave ambient_c out of the manifest (the temperature still acts on the friction).
    /// Sets fleet.write_ambient = false.
    #[arg(long, requires = "fleet")]
    no_ambient: bool,

    /// Worker threads (default: all cores). 1 simulates serially.
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
}

fn build_config(a: &Args) -> anyhow::Result<SimConfig> {
    let mut cfg = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            SimConfig::from_toml(&text).with_context(|| format!("in {}", path.display()))?
        }
        None => SimConfig::default(),
    };
    if let Some(t) = &a.sample_period {
        cfg.sensors.sample_period_s =
            parse_duration(t).map_err(|e| anyhow::anyhow!("--sample-period: {e}"))?;
    }
    if let Some(f) = a.spread {
        cfg.variation.spread = f;
    }
    if let Some(n) = a.encoder_lines {
        cfg.sensors.encoder_lines = n;
    }
    if a.no_noise {
        cfg.sensors.current_noise_a = 0.0;
        cfg.sensors.current_lsb_a = 0.0;
        cfg.sensors.voltage_noise_v = 0.0;
        cfg.sensors.voltage_lsb_v = 0.0;
    }
    if let Some(x) = a.current_noise {
        cfg.sensors.current_noise_a = x;
    }
    if let Some(x) = a.voltage_noise {
        cfg.sensors.voltage_noise_v = x;
    }
    let fleet = &mut cfg.fleet;
    if let Some(n) = a.trains {
        fleet.trains = n;
    }
    if let Some(n) = a.doors_per_train {
        fleet.doors_per_train = n;
    }
    if let Some(n) = a.days {
        fleet.days = n;
    }
    if let Some(n) = a.ops_per_day {
        fleet.operations_per_day = n;
    }
    if a.no_ambient {
        fleet.write_ambient = false;
    }
    let origin = if a.config.is_some() {
        "in --config or the options"
    } else {
        "in the options"
    };
    cfg.check()
        .with_context(|| format!("bad setting {origin}"))?;
    Ok(cfg)
}

fn build_plan(a: &Args) -> anyhow::Result<PlanOptions> {
    let mix = match (&a.mix, &a.faults) {
        (Some(m), _) => parse_mix(m).map_err(|e| anyhow::anyhow!("--mix: {e}"))?,
        (None, Some(f)) => {
            let mut mix = vec![("normal".to_string(), 1.0)];
            if f.trim() != "none" {
                for name in f.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                    if name == "normal" {
                        continue;
                    }
                    name.parse::<doorwatch::sim::FaultKind>()
                        .map_err(|e| anyhow::anyhow!("--faults: {e}"))?;
                    if mix.iter().any(|(n, _)| n == name) {
                        bail!("--faults: `{name}` given twice");
                    }
                    mix.push((name.to_string(), 1.0));
                }
            }
            mix
        }
        (None, None) => PlanOptions::default().mix,
    };
    let severity = parse_severity(&a.severity).map_err(|e| anyhow::anyhow!("--severity: {e}"))?;
    let doors = door_ids(&a.doors, &a.door_prefix).map_err(|e| anyhow::anyhow!("--doors: {e}"))?;
    if a.operations == 0 {
        bail!("--operations must be at least 1");
    }
    Ok(PlanOptions {
        operations: a.operations,
        profiles: a.profiles.clone(),
        mix,
        severity,
        doors,
        seed: a.seed,
        shuffle: !a.grouped,
    })
}

fn fmt_duration(t: f64) -> String {
    if t < 1e-3 {
        format!("{} µs", (t * 1e6 * 1e6).round() / 1e6)
    } else if t < 1.0 {
        format!("{} ms", (t * 1e3 * 1e6).round() / 1e6)
    } else {
        format!("{t} s")
    }
}

/// Runs `doorwatch simulate`.
pub fn run(a: Args) -> anyhow::Result<()> {
    let cfg = build_config(&a)?;
    if a.print_config {
        print!("{}", cfg.to_documented_toml());
        return Ok(());
    }
    let Some(out) = a.out.clone() else {
        bail!("--out DIR is required");
    };
    if a.fleet {
        return run_fleet(&a, cfg, &out);
    }
    let plan = build_plan(&a)?;
    let specs = plan.build().context("cannot plan the operations")?;
    let sim = Simulator::new(cfg).context("invalid simulator configuration")?;
    // Reject an unusable setting before creating any file.
    for p in &plan.profiles {
        doorwatch::sim::Profile::new(&sim.config().edcu, sim.config().door.stroke_m, *p)
            .with_context(|| format!("--profiles: {p}"))?;
    }
    let summary = simulate_into(&a, &out, specs.len(), |parallel, progress| {
        write_dataset(&sim, &specs, plan.seed, &out, parallel, progress)
    })?;
    let labels: Vec<String> = summary
        .labels
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!("  labels:   {}", labels.join(", "));
    let profiles: Vec<String> = summary
        .profiles
        .iter()
        .map(|(k, v)| format!("{k} s {v}"))
        .collect();
    println!("  profiles: {}", profiles.join(", "));
    let [lo, hi] = plan.severity;
    if summary.labels.keys().any(|l| l != "normal") {
        if lo == hi {
            println!("  severity: {lo}");
        } else {
            println!("  severity: uniform in [{lo}, {hi}]");
        }
    }
    println!(
        "  doors:    {} ({}{})",
        plan.doors.len(),
        plan.doors[0],
        if plan.doors.len() > 1 {
            format!(" .. {}", plan.doors[plan.doors.len() - 1])
        } else {
            String::new()
        }
    );
    print_sampling(&sim, &summary);
    let cfg = sim.config();
    if cfg.variation.spread > 0.0 {
        println!(
            "  spread:   healthy J, alpha, beta uniform in [{}, {}] x nominal",
            1.0 - cfg.variation.spread,
            1.0 + cfg.variation.spread
        );
    }
    println!(
        "  files:    manifest.csv, strokes/, truth.csv, answers.csv, dataset.toml (torque_constant {} N m/A)",
        sim.nominal().ke
    );
    Ok(())
}

/// Refuses a folder that holds a dataset, runs `write` (with `parallel` and a progress
/// callback) on a pool of `--threads`, and prints the first summary line.
fn simulate_into(
    a: &Args,
    out: &Path,
    operations: usize,
    write: impl FnOnce(bool, &(dyn Fn(usize) + Sync)) -> Result<DatasetSummary, SimError> + Send,
) -> anyhow::Result<DatasetSummary> {
    if out.join("manifest.csv").exists() {
        bail!(
            "{} already holds a dataset (manifest.csv); choose a new folder",
            out.display()
        );
    }
    let threads = a.threads.unwrap_or(0);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start worker threads")?;
    let parallel = pool.current_num_threads() > 1;
    let pb = super::common::progress(operations as u64, "simulating");
    let started = Instant::now();
    let summary = pool.install(|| write(parallel, &|n| pb.set_position(n as u64)));
    pb.finish_and_clear();
    let summary =
        summary.with_context(|| format!("cannot write the dataset to {}", out.display()))?;
    let secs = started.elapsed().as_secs_f64();
    println!(
        "wrote {} operations ({} strokes, {} samples) to {} in {:.1} s ({:.0} strokes/s, {} threads)",
        summary.operations,
        summary.strokes,
        summary.samples,
        out.display(),
        secs,
        summary.strokes as f64 / secs.max(1e-9),
        pool.current_num_threads()
    );
    Ok(summary)
}

/// The sampling line and the timeout warning of the summary.
fn print_sampling(sim: &Simulator, summary: &DatasetSummary) {
    let cfg = sim.config();
    println!(
        "  sampling: {}, {} encoder lines, current noise {} A, voltage noise {} V; strokes {:.2}–{:.2} s",
        fmt_duration(cfg.sensors.sample_period_s),
        cfg.sensors.encoder_lines,
        cfg.sensors.current_noise_a,
        cfg.sensors.voltage_noise_v,
        summary.stroke_duration_s[0],
        summary.stroke_duration_s[1]
    );
    if summary.timeouts > 0 {
        println!(
            "  warning:  {} strokes did not reach the end stop (EDCU timeout); they are written as simulated",
            summary.timeouts
        );
    }
}

/// `doorwatch simulate --fleet`.
fn run_fleet(a: &Args, cfg: SimConfig, out: &Path) -> anyhow::Result<()> {
    let plan = FleetPlan::build(&cfg, a.seed).context("cannot plan the fleet history")?;
    let sim = Simulator::new(cfg).context("invalid simulator configuration")?;
    let summary = simulate_into(a, out, plan.operations.len(), |parallel, progress| {
        write_fleet_dataset(&sim, &plan, out, parallel, progress)
    })?;
    let f = &sim.config().fleet;
    let doors = &plan.doors;
    println!(
        "  doors:    {} ({} trains x {}, {} .. {}), {} operations each",
        doors.len(),
        f.trains,
        f.doors_per_train,
        doors.first().map_or("", |d| d.door_id.as_str()),
        doors.last().map_or("", |d| d.door_id.as_str()),
        f.operations_per_door()
    );
    if let Some([first, last]) = plan.time_span() {
        println!(
            "  time:     {first} .. {last} ({} days, {} operations per door and day)",
            f.days, f.operations_per_day
        );
    }
    let [tlo, thi] = plan.temperature_range();
    println!("  ambient:  {tlo:.1} .. {thi:.1} °C at the operations");
    let labels: Vec<String> = summary
        .labels
        .iter()
        .map(|(k, v)| format!("{k} {v}"))
        .collect();
    println!("  labels:   {}", labels.join(", "));
    let faulty: Vec<_> = doors
        .iter()
        .enumerate()
        .filter_map(|(k, d)| Some((k, d, d.fault?)))
        .collect();
    println!("  faulty:   {} doors", faulty.len());
    for (k, d, x) in faulty {
        let at = plan.door_operation(k, x.onset).map_or_else(
            || "after the history".to_string(),
            |o| o.started_at.to_string(),
        );
        println!(
            "            {} {} from operation {} ({at}), growth {} operations, repaired after operation {}",
            d.door_id,
            x.kind,
            x.onset + 1,
            x.growth_ops,
            x.last() + 1
        );
    }
    let repairs = plan
        .events
        .iter()
        .filter(|e| matches!(e.kind, FleetEventKind::Repair(_)))
        .count();
    println!(
        "  events:   {} repairs, {} routine maintenance",
        repairs,
        plan.events.len() - repairs
    );
    print_sampling(&sim, &summary);
    println!(
        "  files:    manifest.csv, strokes/, truth.csv, answers.csv, dataset.toml (torque_constant {} N m/A)",
        sim.nominal().ke
    );
    Ok(())
}
