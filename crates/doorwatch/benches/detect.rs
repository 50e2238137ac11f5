//! Benchmarks of the `detect` stage (criterion). Run: `cargo bench -p doorwatch --bench detect`.

use criterion::{Criterion, criterion_group, criterion_main};

fn bench(_c: &mut Criterion) {}

criterion_group!(benches, bench);
criterion_main!(benches);
