//! Benchmarks of the `estimate` stage (criterion). Run:
//! `cargo bench -p doorwatch --bench estimate` (or `bench/estimate/run.sh`, which also
//! times the NumPy implementation on the same stroke and prints the ratio).
//!
//! The stroke: one simulated 3 s opening stroke at 256 µs (the paper's sample period),
//! written to `$CARGO_TARGET_DIR/tmp/estimate-bench-stroke.csv` so that the NumPy side times the very
//! same samples. One estimate = orientation, uniform-sampling check, motion window,
//! LIF (O(1) per sample), normal equations, 3×3 solve and all diagnostics.
//!
//! Before criterion's own (wall-clock) measurement, each solver's median **on-CPU** time
//! per stroke is printed as `cpu-time estimate_stroke_3s_256us/SOLVER median_us X`
//! (median of 31 batches of 200 estimates, `CLOCK_THREAD_CPUTIME_ID`), the figure
//! `bench/peers/run.sh` quotes: it is not inflated by waiting for a core on a shared
//! machine. `DOORWATCH_BENCH_CPU_ONLY=1` prints only those lines (no criterion run).

mod common;
use common::{cpu_only, median_cpu_us};
use criterion::{Criterion, criterion_group, criterion_main};
use doorwatch::dataset::{Direction, write_stroke_csv};
use doorwatch::estimate::{EstimateConfig, Estimator, Scratch, Solver};
use doorwatch::sim::{OperationSpec, SimConfig, Simulator};
use std::hint::black_box;

fn stroke() -> doorwatch::Stroke {
    let mut cfg = SimConfig::default();
    cfg.sensors.sample_period_s = 256e-6;
    let sim = Simulator::new(cfg).expect("simulator");
    let spec = OperationSpec {
        operation_id: "bench".into(),
        door_id: "T01-D1".into(),
        profile_s: 3.0,
        fault: None,
    };
    let (op, _, _) = sim.simulate_operation(&spec, 1).expect("simulate");
    op.strokes.get(Direction::Open).clone()
}

fn bench(c: &mut Criterion) {
    let cpu_only = cpu_only();
    let s = stroke();
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("estimate-bench-stroke.csv");
    if let Ok(f) = std::fs::File::create(&path) {
        let _ = write_stroke_csv(std::io::BufWriter::new(f), &s);
    }
    eprintln!(
        "stroke: {} samples, {:.3} s at {:.0} µs (written to {})",
        s.len(),
        s.time_s[s.len() - 1] - s.time_s[0],
        s.sample_period().unwrap_or(0.0) * 1e6,
        path.display()
    );
    let mut g = c.benchmark_group("estimate_stroke_3s_256us");
    for solver in [Solver::Ls, Solver::Iv, Solver::Rls] {
        let est = Estimator::new(EstimateConfig {
            torque_constant: 0.2024,
            solver,
            ..EstimateConfig::default()
        })
        .expect("config");
        let mut scratch = Scratch::new();
        let e = est.estimate(&s, &mut scratch).expect("estimate");
        eprintln!(
            "{solver}: J {:.5e} alpha {:.5e} beta {:.5} rows {} L {}",
            e.params.j, e.params.alpha, e.params.beta, e.diagnostics.rows, e.diagnostics.lif_window
        );
        if let Some(us) = median_cpu_us(31, 200, || {
            black_box(est.estimate(black_box(&s), &mut scratch).expect("estimate"));
        }) {
            println!(
                "cpu-time estimate_stroke_3s_256us/{} median_us {us:.3} samples {}",
                solver.as_str(),
                s.len()
            );
        }
        if !cpu_only {
            g.bench_function(solver.as_str(), |b| {
                b.iter(|| est.estimate(black_box(&s), &mut scratch).expect("estimate"))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
