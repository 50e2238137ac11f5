//! Calibrates the fake diagnoser's cost against the real estimator, for the service
//! load benchmark (`bench/service/run.sh`): per-operation time of
//! `doorwatch::estimate::Estimator::estimate_operation` (default settings) and of
//! `FakeDiagnoser` with 1, 2, 4, 8 passes, on operations of two 3 s strokes at 1 ms.
//!
//!     cargo bench -p doorwatch-server --bench diagnose_cost

use doorwatch::diagnose::Diagnoser;
use doorwatch::estimate::{EstimateConfig, Estimator, Scratch};
use doorwatch::{Operation, Stroke, Strokes};
use doorwatch_server::fake::FakeDiagnoser;
use std::time::Instant;

fn stroke(sign: f64, seed: u64) -> Stroke {
    let n = 3001;
    let mut s = Stroke::default();
    let mut x = seed;
    for k in 0..n {
        let t = k as f64 * 1e-3;
        let u = t / 3.0;
        let w = 2.0 * std::f64::consts::PI;
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let noise = ((x >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.04;
        let theta = 40.0 * (u - (w * u).sin() / w);
        let vel = 40.0 * (1.0 - (w * u).cos()) / 3.0;
        let acc = 40.0 * w * (w * u).sin() / 9.0;
        s.time_s.push(t);
        s.angle_rad.push(sign * (theta / 0.006).round() * 0.006);
        s.current_a
            .push(sign * (0.02 * acc + 0.05 * vel + 6.0) + noise);
        s.voltage_v.push(sign * 24.0);
    }
    s
}

fn main() {
    let ops: Vec<Operation> = (0..50)
        .map(|k| Operation {
            operation_id: k.to_string(),
            door_id: "T01-D1".into(),
            profile_s: 3.0,
            label: None,
            started_at: None,
            ambient_c: None,
            strokes: Strokes {
                open: stroke(1.0, k),
                close: stroke(-1.0, k + 1000),
            },
        })
        .collect();
    let reps = 6;
    match Estimator::new(EstimateConfig::default()) {
        Ok(est) => {
            let mut scratch = Scratch::default();
            let t = Instant::now();
            let mut ok = 0;
            for _ in 0..reps {
                for op in &ops {
                    ok += est.estimate_operation(op, &mut scratch).is_ok() as usize;
                }
            }
            let us = t.elapsed().as_secs_f64() * 1e6 / (reps * ops.len()) as f64;
            println!(
                "real estimator (default settings): {us:9.1} µs/operation ({ok} of {} estimated)",
                reps * ops.len()
            );
        }
        Err(e) => println!("real estimator unavailable: {e}"),
    }
    for passes in [1, 2, 4, 8, 16] {
        let f = FakeDiagnoser {
            passes,
            ..FakeDiagnoser::default()
        };
        let t = Instant::now();
        for _ in 0..reps {
            for op in &ops {
                std::hint::black_box(f.diagnose(op));
            }
        }
        let us = t.elapsed().as_secs_f64() * 1e6 / (reps * ops.len()) as f64;
        println!("fake diagnoser, {passes:2} passes:          {us:9.1} µs/operation");
    }
    // Parsing cost of the JSON body, for scale.
    let body = serde_json::to_vec(&ops[0]).unwrap_or_default();
    let t = Instant::now();
    for _ in 0..50 {
        std::hint::black_box(
            doorwatch_server::payload::parse_operation(
                &body,
                &doorwatch_server::payload::PayloadLimits {
                    max_body_bytes: 1 << 26,
                    ..Default::default()
                },
            )
            .is_ok(),
        );
    }
    let us = t.elapsed().as_secs_f64() * 1e6 / 50.0;
    println!(
        "parse + validate one {} kB body:     {us:9.1} µs/operation",
        body.len() / 1000
    );
}
