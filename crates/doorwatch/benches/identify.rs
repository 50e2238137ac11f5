//! Benchmarks of the `identify` stage (criterion).
//!
//! Run: `cargo bench -p doorwatch --bench identify`. The rough-set benchmarks use the
//! tables of `bench/roughset/tables/` (200 objects × 12 attributes), the same files the
//! Python peers of `bench/roughset/run.sh` read.
//!
//! Before criterion's (wall-clock) measurement, the median **on-CPU** time of every
//! table's exact reducts is printed as `cpu-time reducts/exact/TABLE median_ms X` (the
//! figure `bench/peers/run.sh` quotes). `DOORWATCH_BENCH_CPU_ONLY=1` prints only those
//! lines and skips the criterion runs.

mod common;
use common::*;
use criterion::{Criterion, criterion_group, criterion_main};
use doorwatch::dataset::Stroke;
use doorwatch::identify::roughset::ReductLimits;
use doorwatch::identify::{
    DecisionTable, DiscretizerConfig, FeatureScratch, PowerRate, PowerRateConfig,
};
use std::hint::black_box;
use std::path::PathBuf;

fn tables() -> Vec<(String, DecisionTable)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../bench/roughset/tables");
    let mut out = Vec::new();
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e} (run bench/roughset/make_tables.py)", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    paths.sort();
    for p in paths {
        let text = std::fs::read_to_string(&p).expect("read table");
        let t = DecisionTable::from_csv(&text, "d", None).expect("parse table");
        let name = p.file_stem().unwrap().to_string_lossy().into_owned();
        out.push((name, t));
    }
    out
}

fn roughset(c: &mut Criterion) {
    let lim = ReductLimits::default();
    let tables = tables();
    for (name, t) in &tables {
        if let Some(ms) = median_cpu_ms(21, || {
            black_box(t.reducts(&lim).unwrap());
        }) {
            let n = t.reducts(&lim).map(|r| r.len()).unwrap_or(0);
            println!("cpu-time reducts/exact/{name} median_ms {ms:.4} reducts {n}");
        }
    }
    if cpu_only() {
        return;
    }
    let mut g = c.benchmark_group("reducts");
    for (name, t) in tables {
        g.bench_function(format!("exact/{name}"), |b| {
            b.iter(|| black_box(t.reducts(&lim).unwrap()))
        });
        g.bench_function(format!("greedy/{name}"), |b| {
            b.iter(|| black_box(t.greedy_reduct(&lim).unwrap()))
        });
        g.bench_function(format!("minimal_rules/{name}"), |b| {
            b.iter(|| black_box(t.minimal_rules(&lim).unwrap()))
        });
    }
    g.finish();
}

fn stroke(n: usize) -> Stroke {
    let dt = 0.004;
    let time_s: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let mut a = 0.0;
    let mut angle_rad = Vec::new();
    let mut current_a = Vec::new();
    for (k, &t) in time_s.iter().enumerate() {
        let w = 40.0 * (std::f64::consts::PI * t / time_s[n - 1]).sin();
        a += w * dt;
        angle_rad.push((a * 650.0).round() / 650.0);
        current_a.push(1.0 + 0.01 * w + 0.003 * ((k * 7919 % 101) as f64 - 50.0) / 50.0);
    }
    Stroke {
        voltage_v: vec![24.0; n],
        time_s,
        current_a,
        angle_rad,
    }
}

fn features(c: &mut Criterion) {
    if cpu_only() {
        return;
    }
    let pr = PowerRate::new(PowerRateConfig::default()).unwrap();
    let s = stroke(750);
    let mut scratch = FeatureScratch::default();
    let mut out = vec![0.0; pr.len()];
    c.bench_function("features/stroke_750", |b| {
        b.iter(|| black_box(pr.compute_into(&s, &mut scratch, &mut out).unwrap()))
    });
    // Ward cuts of 10 attributes over 600 strokes.
    let cols: Vec<Vec<f64>> = (0..10)
        .map(|a| {
            (0..600)
                .map(|k| ((k * (a + 3) * 7919) % 1000) as f64 / 1000.0)
                .collect()
        })
        .collect();
    let cfg = DiscretizerConfig::default();
    c.bench_function("discretize/ward_600x10", |b| {
        b.iter(|| black_box(cfg.fit(&cols).unwrap()))
    });
}

criterion_group!(benches, roughset, features);
criterion_main!(benches);
