//! Benchmarks of the whole per-operation pipeline (criterion). Run:
//! `cargo bench -p doorwatch --bench pipeline` (or `bench/pipeline/speed.sh`, which also
//! times `doorwatch diagnose` from CSV against a NumPy estimation on the same files).
//!
//! For each sample period (256 µs, the paper's, and 1 ms) a model is trained on a
//! simulated training set (48 healthy, 8 roller, 8 nut operations at that period); the
//! timed operations are two 3 s strokes (the 3 s setting) of a healthy door and of a
//! door with a roller fault. One diagnosis = validation, estimation of both strokes
//! (LIF + LS), offsets, PCA score with contributions, and — for the faulty door, after
//! the alarm — the residual order spectrum of both strokes and the classifier. Caller
//! scratch, one core. `parse_operation_csv` times what `doorwatch diagnose` does first:
//! parsing the two stroke CSV files (from memory, so without the disk).
//!
//! The machine may be shared, so after each criterion group the bench also prints, per
//! case, the median over 15 batches of the wall time *and of the CPU time of the bench
//! thread* (`clock_gettime(CLOCK_THREAD_CPUTIME_ID)`, Linux) per iteration: `cpu-time NAME: wall
//! W µs, cpu C µs per iteration`. The CPU figure is what one core costs; under load
//! the wall figure also holds the time the thread waited for a core.

mod common;
use common::thread_cpu_ns;
use criterion::{Criterion, criterion_group, criterion_main};
use doorwatch::Operation;
use doorwatch::dataset::{parse_stroke_csv, write_stroke_csv};
use doorwatch::diagnose::{DoorModel, Scratch, TrainConfig, Verdict};
use doorwatch::sim::{
    Fault, FaultKind, OperationSpec, PlanOptions, SimConfig, Simulator, door_ids, operation_seed,
};
use rayon::prelude::*;
use std::hint::black_box;
use std::time::Instant;

/// Prints the median wall and CPU time per call of `f` over 15 batches of about 20 ms.
fn cpu_time(name: &str, mut f: impl FnMut()) {
    let t = Instant::now();
    let mut calls = 0u64;
    while t.elapsed().as_secs_f64() < 0.02 {
        f();
        calls += 1;
    }
    let mut wall = Vec::new();
    let mut cpu = Vec::new();
    for _ in 0..15 {
        let (c0, t0) = (thread_cpu_ns(), Instant::now());
        for _ in 0..calls {
            f();
        }
        let w = t0.elapsed().as_secs_f64() * 1e6 / calls as f64;
        wall.push(w);
        if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
            cpu.push((b - a) as f64 / 1e3 / calls as f64);
        }
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied()
    };
    let w = med(&mut wall).unwrap_or(f64::NAN);
    match med(&mut cpu) {
        Some(c) => eprintln!("cpu-time {name}: wall {w:.1} µs, cpu {c:.1} µs per iteration"),
        None => eprintln!("cpu-time {name}: wall {w:.1} µs per iteration (no thread CPU clock)"),
    }
}

fn sim(ts: f64) -> Simulator {
    let mut cfg = SimConfig::default();
    cfg.sensors.sample_period_s = ts;
    Simulator::new(cfg).expect("simulator")
}

fn model(s: &Simulator) -> DoorModel {
    let specs = PlanOptions {
        operations: 64,
        mix: vec![
            ("normal".into(), 6.0),
            ("roller".into(), 1.0),
            ("nut".into(), 1.0),
        ],
        severity: [0.5, 1.0],
        doors: door_ids("3", "T01-D").expect("doors"),
        seed: 7,
        ..PlanOptions::default()
    }
    .build()
    .expect("plan");
    let ops: Vec<Operation> = specs
        .par_iter()
        .enumerate()
        .map(|(k, sp)| {
            let (mut op, _, a) = s
                .simulate_operation(sp, operation_seed(7, k as u64))
                .expect("simulate");
            op.label = Some(a.label);
            op
        })
        .collect();
    let mut cfg = TrainConfig::default();
    cfg.estimate.torque_constant = s.dataset_info().torque_constant.unwrap_or(1.0);
    cfg.fit(&ops).expect("train")
}

fn operation(s: &Simulator, fault: Option<Fault>) -> Operation {
    let spec = OperationSpec {
        operation_id: "bench".into(),
        door_id: "T01-D1".into(),
        profile_s: 3.0,
        fault,
    };
    s.simulate_operation(&spec, 99).expect("simulate").0
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("diagnose_operation_two_3s_strokes");
    for (name, ts) in [("256us", 256e-6), ("1ms", 1e-3)] {
        let s = sim(ts);
        let m = model(&s);
        let roller = Fault::new(FaultKind::Roller, 0.8).expect("fault");
        for (kind, op) in [
            ("healthy", operation(&s, None)),
            ("roller", operation(&s, Some(roller))),
        ] {
            let mut scratch = Scratch::new();
            let d = m.diagnose_with(&op, &mut scratch);
            eprintln!(
                "{name} {kind}: {} + {} samples → {} {} ({})",
                op.strokes.open.len(),
                op.strokes.close.len(),
                d.verdict.as_str(),
                d.class,
                d.reason.as_deref().unwrap_or("")
            );
            assert_ne!(d.verdict, Verdict::Undetermined);
            g.bench_function(format!("{name}/{kind}"), |b| {
                b.iter(|| m.diagnose_with(black_box(&op), &mut scratch))
            });
            cpu_time(&format!("diagnose {name}/{kind}"), || {
                black_box(m.diagnose_with(black_box(&op), &mut scratch));
            });
            if kind == "healthy" {
                // The breakdown: stage 1 alone (both strokes).
                let mut es = doorwatch::estimate::Scratch::new();
                g.bench_function(format!("{name}/estimate-only"), |b| {
                    b.iter(|| m.estimator().estimate_operation(black_box(&op), &mut es))
                });
                cpu_time(&format!("diagnose {name}/estimate-only"), || {
                    let _ = black_box(m.estimator().estimate_operation(black_box(&op), &mut es));
                });
            }
        }
    }
    g.finish();
    // What `doorwatch diagnose` does before the stages: parse the two stroke CSVs.
    let mut g = c.benchmark_group("parse_operation_csv");
    for (name, ts) in [("256us", 256e-6), ("1ms", 1e-3)] {
        let op = operation(&sim(ts), None);
        let bytes: Vec<Vec<u8>> = [&op.strokes.open, &op.strokes.close]
            .iter()
            .map(|s| {
                let mut b = Vec::new();
                write_stroke_csv(&mut b, s).expect("csv");
                b
            })
            .collect();
        eprintln!(
            "{name}: {} + {} bytes of stroke CSV",
            bytes[0].len(),
            bytes[1].len()
        );
        let mut out = doorwatch::Stroke::default();
        let path = std::path::Path::new("bench.csv");
        g.bench_function(name, |b| {
            b.iter(|| {
                for bb in &bytes {
                    parse_stroke_csv(black_box(bb), path, &mut out).expect("parse");
                }
            })
        });
        cpu_time(&format!("parse_operation_csv {name}"), || {
            for bb in &bytes {
                parse_stroke_csv(black_box(bb), path, &mut out).expect("parse");
            }
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
