//! Benchmarks of the `sim` stage (criterion). Run: `cargo bench -p doorwatch --bench sim`.
//!
//! One operation = two strokes (open + close) at the 3 s setting, default door, sensors
//! and noise; at the default 1 ms sampling and at the paper's 256 µs. Also one operation
//! simulated and written to a dataset folder (CSV formatting included).

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use doorwatch::sim::{
    Fault, FaultKind, OperationSpec, PlanOptions, SimConfig, Simulator, write_dataset,
};
use std::hint::black_box;

fn spec() -> OperationSpec {
    OperationSpec {
        operation_id: "1".into(),
        door_id: "T01-D1".into(),
        profile_s: 3.0,
        fault: Some(Fault::new(FaultKind::Roller, 1.0).unwrap()),
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(2)); // strokes
    for (name, period) in [("operation_1ms", 1e-3), ("operation_256us", 256e-6)] {
        let mut cfg = SimConfig::default();
        cfg.sensors.sample_period_s = period;
        let sim = Simulator::new(cfg).unwrap();
        let s = spec();
        let mut seed = 0u64;
        g.bench_function(name, |b| {
            b.iter(|| {
                seed += 1;
                black_box(sim.simulate_operation(&s, seed).unwrap())
            })
        });
    }
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let specs = PlanOptions {
        operations: 8,
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    g.throughput(Throughput::Elements(16));
    let base = std::env::temp_dir().join(format!("doorwatch-bench-sim-{}", std::process::id()));
    let mut k = 0u64;
    g.bench_function("write_dataset_8_operations_serial", |b| {
        b.iter(|| {
            k += 1;
            let dir = base.join(k.to_string());
            black_box(write_dataset(&sim, &specs, k, &dir, false, &|_| {}).unwrap());
            let _ = std::fs::remove_dir_all(&dir);
        })
    });
    let _ = std::fs::remove_dir_all(&base);
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
