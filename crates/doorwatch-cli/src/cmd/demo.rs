//! `doorwatch demo`: the paper's experiment end to end on the simulated rig.

use super::common::{open_source, print_model_summary, progress, read_all, with_threads};
use crate::evaluation::{
    confusion_text, detection_text, evaluate_source, table4_text, table7_text,
};
use crate::report;
use anyhow::{Context, bail};
use doorwatch::diagnose::TrainConfig;
use doorwatch::sim::{
    FleetPlan, PlanOptions, SimConfig, Simulator, door_ids, write_dataset, write_fleet_dataset,
};
use std::path::{Path, PathBuf};
use std::time::Instant;

const LONG_HELP: &str = "\
The paper's experiment (section 5), on doorwatch's simulated test rig (docs/simulator.md):

  1. simulate a training set: 100 healthy operations and 5 labelled roller-failure and \
     5 drive-nut-fault operations per open/close setting (2.5, 3, 3.5, 4 s), faults at \
     50–100 % of the paper's Table 4 shifts, 6 doors;
  2. simulate a test set: 3 conditions (normal, roller, nut) × 4 settings × 50 \
     operations, and a set of faults the model never saw (lubrication loss, obstruction, \
     motor wear) to show that they come out `unknown`;
  3. train (doorwatch train), diagnose and evaluate (doorwatch evaluate) with every \
     identification method, print the paper's Table 7 beside ours, and write the HTML \
     report;
  4. simulate a fleet history (12 doors over 30 days: door-to-door spread, winter \
     temperatures, faults growing over weeks, repairs) and evaluate it with per-door \
     state beside the static model (doorwatch evaluate on a history).

Everything is left in the output folder: train/, test/, unknown/, fleet/ (datasets), model.json, \
report/index.html, and the printed tables in summary.txt. The same seed gives the same \
data and the same tables. --quick runs small sizes (about 10 s) for a smoke test. The method, the \
choices behind the defaults and the measured figures are in docs/pipeline.md.

  doorwatch demo                                 # ./doorwatch-demo, seed 1
  doorwatch demo --out /tmp/demo7 --seed 7       # another draw of the experiment
  doorwatch demo --quick --threads 1             # a smoke test on one core

Then look at the report and try the service on the demo model:
  open ./doorwatch-demo/report/index.html
  doorwatch evaluate ./doorwatch-demo/test --model ./doorwatch-demo/model.json --method paper
  doorwatch serve --model ./doorwatch-demo/model.json";

/// Arguments of `doorwatch demo`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = LONG_HELP)]
pub struct Args {
    /// Output folder (created; an earlier demo folder is replaced).
    #[arg(long, default_value = "./doorwatch-demo")]
    pub out: PathBuf,
    /// Master seed of the simulations (train: S, test: S+1, unknown faults: S+2).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Small sizes: 84 training, 60 test and 24 unknown-fault operations.
    #[arg(long)]
    pub quick: bool,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

const MARKER: &str = ".doorwatch-demo";

/// Prepares the output folder: creates it, or clears an earlier demo in it.
fn prepare(out: &Path) -> anyhow::Result<()> {
    if out.exists() {
        let empty = std::fs::read_dir(out)
            .with_context(|| format!("cannot read {}", out.display()))?
            .next()
            .is_none();
        if !empty && !out.join(MARKER).exists() {
            bail!(
                "{} exists and is not a doorwatch demo folder; choose another --out or remove it",
                out.display()
            );
        }
        for sub in ["train", "test", "unknown", "fleet", "report"] {
            let p = out.join(sub);
            if p.exists() {
                std::fs::remove_dir_all(&p)
                    .with_context(|| format!("cannot remove {}", p.display()))?;
            }
        }
    }
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    std::fs::write(
        out.join(MARKER),
        "written by `doorwatch demo`; the next demo run replaces this folder's content\n",
    )?;
    Ok(())
}

fn simulate(
    sim: &Simulator,
    dir: &Path,
    what: &str,
    operations: usize,
    mix: &[(&str, f64)],
    seed: u64,
) -> anyhow::Result<()> {
    let plan = PlanOptions {
        operations,
        mix: mix.iter().map(|(c, w)| (c.to_string(), *w)).collect(),
        severity: [0.5, 1.0],
        doors: door_ids("6", "T01-D").map_err(anyhow::Error::msg)?,
        seed,
        ..PlanOptions::default()
    };
    let specs = plan.build()?;
    let pb = progress(specs.len() as u64, what);
    let parallel = rayon::current_num_threads() > 1;
    let s = write_dataset(sim, &specs, seed, dir, parallel, &|n| {
        pb.set_position(n as u64)
    });
    pb.finish_and_clear();
    let s = s.with_context(|| format!("cannot write {}", dir.display()))?;
    println!(
        "  {what:<8} {} operations → {} ({})",
        s.operations,
        dir.display(),
        s.labels
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(())
}

/// Runs `doorwatch demo`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let threads = args.threads;
    with_threads(threads, move || run_inner(args))
}

fn run_inner(args: Args) -> anyhow::Result<()> {
    let started = Instant::now();
    let out = args.out.clone();
    prepare(&out)?;
    let sim = Simulator::new(SimConfig::default()).context("simulator")?;
    let (n_train, n_test, n_unknown) = if args.quick {
        (84, 60, 24)
    } else {
        (140, 600, 120)
    };
    println!("1. simulating the rig (seed {}):", args.seed);
    let (train, test, unknown) = (out.join("train"), out.join("test"), out.join("unknown"));
    simulate(
        &sim,
        &train,
        "train",
        n_train,
        &[("normal", 5.0), ("roller", 1.0), ("nut", 1.0)],
        args.seed,
    )?;
    simulate(
        &sim,
        &test,
        "test",
        n_test,
        &[("normal", 1.0), ("roller", 1.0), ("nut", 1.0)],
        args.seed.wrapping_add(1),
    )?;
    simulate(
        &sim,
        &unknown,
        "unknown",
        n_unknown,
        &[("lubrication", 1.0), ("obstruction", 1.0), ("motor", 1.0)],
        args.seed.wrapping_add(2),
    )?;
    let t_sim = started.elapsed().as_secs_f64();

    println!("\n2. training:");
    let (src, opts) = open_source(&train, false)?;
    let (ops, _) = read_all(&src, &opts, "read")?;
    let mut cfg = TrainConfig::default();
    if let Some(k) = src.info()?.torque_constant {
        cfg.estimate.torque_constant = k;
    }
    let pb = progress(ops.len() as u64, "train");
    let model = cfg
        .fit_with_progress(&ops, &|k| pb.inc(k as u64))
        .context("training failed")?;
    pb.finish_and_clear();
    drop(ops);
    let model_path = out.join("model.json");
    model.save(&model_path)?;
    print_model_summary(&model, &model_path);

    println!("\n3. diagnosing and evaluating the test set:");
    let (src, opts) = open_source(&test, false)?;
    let ev = evaluate_source(&model, &src, &opts, None)?;
    let (usrc, uopts) = open_source(&unknown, false)?;
    let uev = evaluate_source(&model, &usrc, &uopts, None)?;
    let report_dir = out.join("report");
    report::write(
        &report_dir,
        &format!(
            "doorwatch demo, seed {} — test set {}",
            args.seed,
            test.display()
        ),
        &model,
        &ev.evaluation,
        &ev.records,
        &ev.samples,
    )?;

    println!("\n4. a fleet history: per-door state against the rig-trained (static) model:");
    let fleet_dir = out.join("fleet");
    let (trains, doors, days) = if args.quick { (1, 4, 12) } else { (2, 6, 30) };
    let mut fcfg = SimConfig::default();
    fcfg.fleet.trains = trains;
    fcfg.fleet.doors_per_train = doors;
    fcfg.fleet.days = days;
    let plan = FleetPlan::build(&fcfg, args.seed.wrapping_add(3)).context("fleet plan")?;
    let fsim = Simulator::new(fcfg).context("simulator")?;
    let pb = progress(plan.operations.len() as u64, "fleet");
    let fsum = write_fleet_dataset(&fsim, &plan, &fleet_dir, true, &|n| {
        pb.set_position(n as u64)
    })
    .context("simulating the fleet")?;
    pb.finish_and_clear();
    println!(
        "  {} operations of {} doors over {days} days ({})",
        fsum.operations,
        trains * doors,
        fleet_dir.display()
    );
    let (fsrc, fopts) = open_source(&fleet_dir, false)?;
    let fe = super::history::fleet_evaluation(
        model.clone(),
        &fsrc,
        &fopts,
        &super::history::HistoryArgs::default(),
        None,
    )?;
    let fleet_table = super::history::fleet_text(&fe.per_door, &fe.fixed);
    report::write_fleet(
        &report_dir,
        &format!(
            "doorwatch demo, seed {} — fleet history {}",
            args.seed,
            fleet_dir.display()
        ),
        &fleet_table,
        &fe.trends,
    )?;
    let t_all = started.elapsed().as_secs_f64();

    let e = &ev.evaluation;
    let mut s = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(s, "{}\n", detection_text(e));
    for m in &e.methods {
        let _ = writeln!(
            s,
            "Table 7 — accuracy (%) with `{m}`{}:",
            if *m == e.primary {
                " (the default method)"
            } else {
                ""
            }
        );
        s.push_str(&table7_text(e, m));
        s.push('\n');
    }
    let _ = writeln!(s, "confusion matrix (`{}`):", e.primary);
    s.push_str(&confusion_text(e, &e.primary));
    let _ = writeln!(s, "\nTable 4 — mean estimated parameters:");
    s.push_str(&table4_text(e, model.torque_constant()));
    let u = &uev.evaluation;
    let _ = writeln!(
        s,
        "\nfaults the model was never trained on (should be `unknown`), with `{}`:",
        u.primary
    );
    s.push_str(&confusion_text(u, &u.primary));
    let _ = writeln!(s, "{}", detection_text(u));
    let _ = writeln!(
        s,
        "\na fleet history ({} doors, {days} days, door-to-door spread, winter temperatures, growing faults):",
        trains * doors
    );
    s.push_str(&fleet_table);
    let summary_path = out.join("summary.txt");
    std::fs::write(&summary_path, &s)?;
    println!("{s}");
    println!(
        "done in {t_all:.1} s (simulation {t_sim:.1} s). Left in {}:\n  train/ test/ unknown/ fleet/  datasets\n  model.json             the trained model\n  report/index.html      plots and tables (report/fleet.html: the fleet's trends)\n  summary.txt            the tables above\n\nNext:\n  doorwatch evaluate {} --model {} --report my-report\n  doorwatch serve --model {}",
        out.display(),
        test.display(),
        model_path.display(),
        model_path.display()
    );
    Ok(())
}
