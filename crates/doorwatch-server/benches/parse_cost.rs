//! Parse time per operation, JSON vs CBOR, for docs/scaling.md: one operation of two
//! 3.2 s strokes at 256 µs (12,500 samples per stroke, four columns), read and checked by
//! `payload::parse_operation_as` (the service's parse: format rules and service limits)
//! from its JSON body (as `replay` sends it), its CBOR body with RFC 8746 typed float64
//! arrays (as `replay --cbor` sends it), with typed float32 arrays, and with plain CBOR
//! arrays of float64. One thread; the best of 7 rounds of 20 parses each (the machine is
//! shared, the best round is the least disturbed one).
//!
//!     cargo bench -p doorwatch-server --bench parse_cost

use doorwatch::{Operation, Stroke, Strokes};
use doorwatch_server::cbor::encode;
use doorwatch_server::payload::{Encoding, PayloadLimits, parse_operation_as};
use std::time::Instant;

fn stroke(sign: f64, seed: u64) -> Stroke {
    let (n, ts) = (12_500, 256e-6);
    let mut s = Stroke::default();
    let mut x = seed;
    for k in 0..n {
        let t = k as f64 * ts;
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let noise = ((x >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.04;
        let w = 2.0 * std::f64::consts::PI;
        let u = t / 3.2;
        s.time_s.push(t);
        s.angle_rad
            .push(sign * (40.0 * (u - (w * u).sin() / w) / 0.006).round() * 0.006);
        s.current_a.push(sign * (0.8 * (w * u).sin() + 6.0) + noise);
        s.voltage_v.push(sign * 24.0 + noise);
    }
    s
}

/// The same operation with its columns written by `col`.
fn cbor_with(op: &Operation, col: &dyn Fn(&mut Vec<u8>, &[f64])) -> Vec<u8> {
    let mut s = Vec::new();
    encode::head(&mut s, 5, 2);
    for (name, st) in [("open", &op.strokes.open), ("close", &op.strokes.close)] {
        encode::text(&mut s, name);
        encode::head(&mut s, 5, 4);
        for (k, c) in [
            ("time_s", &st.time_s),
            ("current_a", &st.current_a),
            ("voltage_v", &st.voltage_v),
            ("angle_rad", &st.angle_rad),
        ] {
            encode::text(&mut s, k);
            col(&mut s, c);
        }
    }
    let h = encode::Header {
        operation_id: &op.operation_id,
        door_id: &op.door_id,
        profile_s: op.profile_s,
        label: op.label.as_deref(),
        started_at: op.started_at,
        ambient_c: op.ambient_c,
    };
    encode::operation_with(&h, &s)
}

fn main() {
    let op = Operation {
        operation_id: "op-1".into(),
        door_id: "T01-D1".into(),
        profile_s: 3.0,
        label: None,
        started_at: None,
        ambient_c: None,
        strokes: Strokes {
            open: stroke(1.0, 7),
            close: stroke(-1.0, 1007),
        },
    };
    let mut op32 = op.clone();
    for st in [&mut op32.strokes.open, &mut op32.strokes.close] {
        for c in [
            &mut st.time_s,
            &mut st.current_a,
            &mut st.voltage_v,
            &mut st.angle_rad,
        ] {
            c.iter_mut().for_each(|v| *v = f64::from(*v as f32));
        }
    }
    let limits = PayloadLimits {
        max_body_bytes: 1 << 26,
        ..PayloadLimits::default()
    };
    let bodies: Vec<(&str, Encoding, Vec<u8>, &Operation)> = vec![
        (
            "JSON (replay)",
            Encoding::Json,
            serde_json::to_vec(&op).unwrap_or_default(),
            &op,
        ),
        (
            "CBOR typed float64 (replay --cbor)",
            Encoding::Cbor,
            encode::operation(&op),
            &op,
        ),
        (
            "CBOR typed float32",
            Encoding::Cbor,
            cbor_with(&op32, &|s, c| {
                encode::head(s, 6, 85);
                encode::head(s, 2, 4 * c.len() as u64);
                c.iter()
                    .for_each(|v| s.extend_from_slice(&(*v as f32).to_le_bytes()));
            }),
            &op32,
        ),
        (
            "CBOR plain arrays of float64",
            Encoding::Cbor,
            cbor_with(&op, &|s, c| {
                encode::head(s, 4, c.len() as u64);
                c.iter().for_each(|v| encode::float(s, *v));
            }),
            &op,
        ),
    ];
    println!(
        "one operation, 2 × 12,500 samples at 256 µs; best of 7 rounds × 20 parses, one thread"
    );
    for (name, enc, body, want) in &bodies {
        match parse_operation_as(body, *enc, &limits) {
            Ok(got) if &got == *want => {}
            Ok(_) => {
                println!("{name}: parsed to a different operation");
                continue;
            }
            Err(e) => {
                println!("{name}: {e}");
                continue;
            }
        }
        let mut best = f64::INFINITY;
        for _ in 0..7 {
            let t = Instant::now();
            for _ in 0..20 {
                std::hint::black_box(parse_operation_as(body, *enc, &limits).is_ok());
            }
            best = best.min(t.elapsed().as_secs_f64() / 20.0);
        }
        println!(
            "{name:<36} {:>8.0} kB  {:>9.1} µs/operation  {:>6.0} MB/s",
            body.len() as f64 / 1e3,
            best * 1e6,
            body.len() as f64 / best / 1e6
        );
    }
}
