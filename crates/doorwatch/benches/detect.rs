//! Benchmarks of the `detect` stage (criterion). Run: `cargo bench -p doorwatch --bench detect`.
//!
//! Scores 1e6 observations of 6 variables (one core): statistics only
//! (`score_batch_into`), and statistics with all contributions
//! (`score_with_contributions_into`). With `DOORWATCH_PCA_BENCH_DIR` set, the data are read
//! from `train.f64` and `test.f64` there (little-endian f64, row-major, 6 columns, written
//! by `bench/pca/peer.py`), so that `bench/pca/run.sh` times doorwatch and
//! scikit-learn/numpy on the same numbers; otherwise they are generated from a fixed seed.
//!
//! Before criterion's (wall-clock) measurement, the median **on-CPU** time of 9 runs of
//! each is printed as `cpu-time pca_score/NAME median_ms X` (the figure
//! `bench/peers/run.sh` quotes). `DOORWATCH_BENCH_CPU_ONLY=1` prints only those lines.

mod common;
use common::*;
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use doorwatch::detect::{Components, PcaConfig, PcaModel};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::hint::black_box;

const M: usize = 6;
const ROWS: usize = 1_000_000;

fn generate(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w = [
        [1.0, 0.8, 0.3, 0.9, 0.7, 0.2],
        [0.1, -0.5, 0.9, 0.2, -0.4, 1.0],
    ];
    let mut out = Vec::with_capacity(n * M);
    for _ in 0..n {
        let f: [f64; 2] = [
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        ];
        for (a, b) in w[0].iter().zip(&w[1]) {
            let e: f64 = StandardNormal.sample(&mut rng);
            out.push(f[0] * a + f[1] * b + 0.35 * e);
        }
    }
    out
}

fn read_f64(path: &std::path::Path) -> Vec<f64> {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    bytes
        .chunks_exact(8)
        .map(|b| f64::from_le_bytes(b.try_into().unwrap_or([0; 8])))
        .collect()
}

fn data() -> (Vec<f64>, Vec<f64>) {
    match std::env::var_os("DOORWATCH_PCA_BENCH_DIR") {
        Some(dir) => {
            let dir = std::path::PathBuf::from(dir);
            (
                read_f64(&dir.join("train.f64")),
                read_f64(&dir.join("test.f64")),
            )
        }
        None => (generate(1, 500), generate(2, ROWS)),
    }
}

fn bench(c: &mut Criterion) {
    let (train, test) = data();
    let names = ["J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o"];
    let model: PcaModel = PcaConfig {
        components: Components::Fixed(2),
        ..PcaConfig::default()
    }
    .fit(&train, &names)
    .expect("fit");
    let rows = test.len() / M;
    let mut scratch = model.scratch();
    let mut out = Vec::with_capacity(rows);
    let mut contrib = model.contributions_buffer();
    let stats_cpu = median_cpu_ms(9, || {
        model
            .score_batch_into(black_box(&test), &mut scratch, &mut out)
            .expect("score");
    });
    let full_cpu = median_cpu_ms(9, || {
        for x in black_box(&test).chunks_exact(M) {
            let s = model
                .score_with_contributions_into(x, &mut scratch, &mut contrib)
                .expect("score");
            black_box((s.fault, contrib.top));
        }
    });
    if let (Some(a), Some(b)) = (stats_cpu, full_cpu) {
        println!("cpu-time pca_score/stats_1e6x6 median_ms {a:.3} rows {rows}");
        println!("cpu-time pca_score/stats_and_contributions_1e6x6 median_ms {b:.3} rows {rows}");
    }
    if std::env::var_os("DOORWATCH_BENCH_CPU_ONLY").is_some() {
        return;
    }
    let mut g = c.benchmark_group("pca_score");
    g.sample_size(20);
    g.throughput(Throughput::Elements(rows as u64));
    g.bench_function("stats_1e6x6", |b| {
        b.iter(|| {
            model
                .score_batch_into(black_box(&test), &mut scratch, &mut out)
                .expect("score");
            black_box(out.len())
        })
    });
    g.bench_function("stats_and_contributions_1e6x6", |b| {
        b.iter(|| {
            let mut faults = 0usize;
            for x in black_box(&test).chunks_exact(M) {
                let s = model
                    .score_with_contributions_into(x, &mut scratch, &mut contrib)
                    .expect("score");
                faults += usize::from(s.fault) + contrib.top;
            }
            black_box(faults)
        })
    });
    g.finish();
    let mut fit = c.benchmark_group("pca_fit");
    fit.bench_function("fit_500x6", |b| {
        b.iter(|| {
            PcaConfig::default()
                .fit(black_box(&train), &names)
                .map(|m| m.components())
                .unwrap_or(0)
        })
    });
    fit.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
