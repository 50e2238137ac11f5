//! Benchmarks of the `dataset` stage (criterion). Run: `cargo bench -p doorwatch --bench dataset`.
//!
//! The stroke files are written by `DatasetWriter` from realistic values: 12 000 rows at
//! 256 µs (a 3.07 s stroke), the current quantized by a 12-bit ADC over ±25 A, the angle
//! quantized by a 1024-line encoder (4096 counts per revolution), the voltage with
//! Gaussian noise (full 17-digit floats, the worst case for the parser). Throughput is
//! reported per byte of CSV (decimal MB/s), on one core for the single-stroke benches.
//!
//! Two measurements: wall-clock time (criterion's default), and this thread's CPU time
//! (group `cpu_time`), which on a shared, loaded machine is the better figure of
//! per-core throughput (wall-clock then also counts the time other processes held the
//! core).

mod common;
use common::thread_cpu_s;
use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use doorwatch::dataset::{
    Dataset, DatasetWriter, Operation, ReadOptions, ReadScratch, Source, Stroke, Strokes,
    operation_to_json, parse_operation_json, parse_stroke_csv, read_stroke_csv,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use std::hint::black_box;
use std::path::{Path, PathBuf};

const ROWS: usize = 12_000;
const DT: f64 = 256e-6;

/// A stroke with the value statistics of a real recording (see the module docs).
fn stroke(seed: u64, sign: f64) -> Stroke {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.05).unwrap_or_else(|_| unreachable!());
    let adc = 50.0 / 4096.0;
    let enc = 2.0 * std::f64::consts::PI / 4096.0;
    let total = ROWS as f64 * DT;
    let mut s = Stroke::default();
    let mut theta = 0.0f64;
    for k in 0..ROWS {
        let t = k as f64 * DT;
        // Trapezoidal speed profile, rad/s on the motor shaft.
        let x = t / total;
        let w = 120.0 * (x / 0.2).min(1.0).min((1.0 - x) / 0.2).max(0.0);
        theta += sign * w * DT;
        let i = sign * (0.8 + 0.004 * w) + if x < 0.2 { sign * 1.5 } else { 0.0 };
        let i = ((i + rng.random_range(-0.03..0.03)) / adc).round() * adc;
        let v = 24.0 * (0.3 + 0.006 * w) + noise.sample(&mut rng);
        s.time_s.push(t);
        s.current_a.push(i);
        s.voltage_v.push(v);
        s.angle_rad.push((theta / enc).round() * enc);
    }
    s
}

fn operation(k: usize) -> Operation {
    Operation {
        operation_id: format!("{k}"),
        door_id: format!("T01-D{}", k % 8 + 1),
        profile_s: [2.5, 3.0, 3.5, 4.0][k % 4],
        label: Some("normal".into()),
        started_at: None,
        ambient_c: None,
        strokes: Strokes {
            open: stroke(2 * k as u64, 1.0),
            close: stroke(2 * k as u64 + 1, -1.0),
        },
    }
}

fn make_dataset(dir: &Path, n: usize) -> Vec<PathBuf> {
    let _ = std::fs::remove_dir_all(dir);
    let mut w = DatasetWriter::create(dir).unwrap_or_else(|e| panic!("{e}"));
    for k in 0..n {
        w.write_operation(&operation(k), None, None)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    w.finish().unwrap_or_else(|e| panic!("{e}"));
    let ds = Dataset::open(dir).unwrap_or_else(|e| panic!("{e}"));
    ds.entries().iter().map(|e| e.open.clone()).collect()
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("doorwatch-bench-dataset-{}", std::process::id()));
    let files = make_dataset(&dir, 32);
    let bytes = std::fs::read(&files[0]).unwrap_or_else(|e| panic!("{e}"));
    let mut out = Stroke::default();

    let mut g = c.benchmark_group("stroke_csv");
    g.throughput(Throughput::BytesDecimal(bytes.len() as u64));
    g.bench_function("parse_12000_rows_in_memory", |b| {
        b.iter(|| {
            parse_stroke_csv(black_box(&bytes), Path::new("bench.csv"), &mut out)
                .unwrap_or_else(|e| panic!("{e}"));
            black_box(out.len())
        })
    });
    let mut buf = Vec::new();
    g.bench_function("read_and_parse_12000_rows_file", |b| {
        b.iter(|| {
            read_stroke_csv(&files[0], &mut buf, &mut out).unwrap_or_else(|e| panic!("{e}"));
            black_box(out.len())
        })
    });
    g.finish();

    let ds = Dataset::open(&dir).unwrap_or_else(|e| panic!("{e}"));
    let total: u64 = ds
        .entries()
        .iter()
        .flat_map(|e| [&e.open, &e.close])
        .map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0))
        .sum();
    let mut g = c.benchmark_group("dataset");
    g.throughput(Throughput::BytesDecimal(total));
    g.sample_size(20);
    g.bench_function("read_all_32_operations_parallel", |b| {
        b.iter(|| {
            let l = ds
                .read_all(&ReadOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
            black_box(l.operations.len())
        })
    });
    let mut scratch = ReadScratch::default();
    let mut op = Operation::default();
    g.bench_function("load_into_32_operations_one_core", |b| {
        b.iter(|| {
            for e in ds.entries() {
                ds.load_into(e, &mut scratch, &mut op)
                    .unwrap_or_else(|e| panic!("{e}"));
            }
            black_box(op.strokes.open.len())
        })
    });
    g.finish();

    let json = operation_to_json(&operation(0));
    let mut g = c.benchmark_group("json");
    g.throughput(Throughput::BytesDecimal(json.len() as u64));
    g.sample_size(20);
    g.bench_function("parse_operation_json_2x12000_rows", |b| {
        b.iter(|| {
            let op =
                parse_operation_json(black_box(json.as_bytes())).unwrap_or_else(|e| panic!("{e}"));
            black_box(op.strokes.open.len())
        })
    });
    g.finish();

    // JSON Lines file of the same operations, read through `Source` in parallel.
    let jl = dir.with_extension("jsonl");
    {
        let mut w = doorwatch::dataset::JsonlWriter::create(&jl).unwrap_or_else(|e| panic!("{e}"));
        for k in 0..8 {
            w.write(&operation(k)).unwrap_or_else(|e| panic!("{e}"));
        }
        w.finish().unwrap_or_else(|e| panic!("{e}"));
    }
    let src = Source::open(&jl, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let len = std::fs::metadata(&jl).map(|m| m.len()).unwrap_or(0);
    let mut g = c.benchmark_group("jsonl");
    g.throughput(Throughput::BytesDecimal(len));
    g.sample_size(10);
    g.bench_function("read_all_8_operations_parallel", |b| {
        b.iter(|| {
            let l = src
                .read_all(&ReadOptions::default())
                .unwrap_or_else(|e| panic!("{e}"));
            black_box(l.operations.len())
        })
    });
    g.finish();

    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_file(&jl);
}

/// Criterion measurement: this thread's CPU time, in nanoseconds.
struct ThreadCpu;

impl Measurement for ThreadCpu {
    type Intermediate = f64;
    type Value = f64;
    fn start(&self) -> f64 {
        thread_cpu_s()
    }
    fn end(&self, t0: f64) -> f64 {
        (thread_cpu_s() - t0) * 1e9
    }
    fn add(&self, a: &f64, b: &f64) -> f64 {
        a + b
    }
    fn zero(&self) -> f64 {
        0.0
    }
    fn to_f64(&self, v: &f64) -> f64 {
        *v
    }
    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuFormatter
    }
}

struct CpuFormatter;

impl ValueFormatter for CpuFormatter {
    fn scale_values(&self, typical_ns: f64, values: &mut [f64]) -> &'static str {
        let (div, unit) = if typical_ns < 1e3 {
            (1.0, "ns cpu")
        } else if typical_ns < 1e6 {
            (1e3, "µs cpu")
        } else {
            (1e6, "ms cpu")
        };
        values.iter_mut().for_each(|v| *v /= div);
        unit
    }
    fn scale_throughputs(&self, _typical: f64, t: &Throughput, values: &mut [f64]) -> &'static str {
        let (n, unit) = match t {
            Throughput::Bytes(b) | Throughput::BytesDecimal(b) => {
                (*b as f64 / 1e6, "MB/s per core")
            }
            Throughput::Elements(e) => (*e as f64, "elem/s per core"),
            _ => (1.0, "iter/s per core"),
        };
        values.iter_mut().for_each(|v| *v = n / (*v * 1e-9));
        unit
    }
    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

/// The single-thread parse benches again, timed by this thread's CPU time.
fn bench_cpu(c: &mut Criterion<ThreadCpu>) {
    let ops = [operation(0)];
    let mut bytes = Vec::new();
    doorwatch::dataset::write_stroke_csv(&mut bytes, &ops[0].strokes.open)
        .unwrap_or_else(|e| panic!("{e}"));
    let mut out = Stroke::default();
    let mut g = c.benchmark_group("cpu_time");
    g.throughput(Throughput::BytesDecimal(bytes.len() as u64));
    g.bench_function("parse_12000_rows_in_memory", |b| {
        b.iter(|| {
            parse_stroke_csv(black_box(&bytes), Path::new("bench.csv"), &mut out)
                .unwrap_or_else(|e| panic!("{e}"));
            black_box(out.len())
        })
    });
    let json = operation_to_json(&ops[0]);
    g.throughput(Throughput::BytesDecimal(json.len() as u64));
    g.sample_size(20);
    g.bench_function("parse_operation_json_2x12000_rows", |b| {
        b.iter(|| {
            let op =
                parse_operation_json(black_box(json.as_bytes())).unwrap_or_else(|e| panic!("{e}"));
            black_box(op.strokes.open.len())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpu);
    targets = bench_cpu
}
criterion_main!(benches, cpu);
