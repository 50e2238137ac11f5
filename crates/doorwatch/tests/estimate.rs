//! Integration tests: `estimate`.
//!
//! - golden values of the NumPy implementation (`fixtures/estimate/make_golden.py`, which
//!   uses `bench/estimate/lif_numpy.py`) on a committed stroke;
//! - exactness (to the trapezoidal rule's O(Ts²)) on noise-free strokes generated from the
//!   model itself;
//! - a small closed-loop rig (speed PI, quantized encoder, noisy current) for the whole
//!   window's accuracy, the paper window's unidentifiability and RLS = LS.

use doorwatch::Stroke;
use doorwatch::estimate::{EstimateConfig, EstimateError, Estimator, Scratch, Solver, Window};
use doorwatch::signal::lif::Lif;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use std::f64::consts::PI;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/estimate")
        .join(name)
}

fn read_stroke_csv(text: &str) -> Stroke {
    let mut s = Stroke::default();
    for (n, line) in text.lines().enumerate().skip(1) {
        let v: Vec<f64> = line
            .split(',')
            .map(|x| x.parse().unwrap_or_else(|_| panic!("line {}: {x}", n + 1)))
            .collect();
        s.time_s.push(v[0]);
        s.current_a.push(v[1]);
        s.voltage_v.push(v[2]);
        s.angle_rad.push(v[3]);
    }
    s
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

#[test]
fn matches_numpy_golden_values() {
    let stroke = read_stroke_csv(&std::fs::read_to_string(fixture("stroke.csv")).unwrap());
    let golden: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("golden.json")).unwrap()).unwrap();
    let g = |path: &[&str]| -> f64 {
        let mut v = &golden;
        for p in path {
            v = &v[*p];
        }
        v.as_f64().unwrap_or_else(|| panic!("golden {path:?}"))
    };
    let l = g(&["lif_window"]) as usize;
    let ts = g(&["sample_period_s"]);
    // The filter rows (raw, not oriented), over the whole stroke.
    let lif = Lif::new(l, ts).unwrap();
    let want: Vec<(usize, f64, f64, f64)> = golden["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["k"].as_u64().unwrap() as usize,
                r["g2"].as_f64().unwrap(),
                r["g1"].as_f64().unwrap(),
                r["g0"].as_f64().unwrap(),
            )
        })
        .collect();
    let mut seen = 0;
    lif.for_each_row(&stroke.angle_rad, &stroke.current_a, 0..stroke.len(), |r| {
        for &(k, g2, g1, g0) in &want {
            if r.k == k {
                seen += 1;
                assert!((r.g2 - g2).abs() <= 1e-12 * g2.abs().max(1e-3), "Γ2 at {k}");
                assert!(
                    (r.g1 - g1).abs() <= 1e-10 * g1.abs() + 1e-15,
                    "Γ1 at {k}: {} vs {g1}",
                    r.g1
                );
                assert!(
                    (r.g0 - g0).abs() <= 1e-10 * g0.abs() + 1e-15,
                    "Γ0 at {k}: {} vs {g0}",
                    r.g0
                );
            }
        }
    });
    assert_eq!(seen, want.len());
    // The estimates and their diagnostics.
    let seg = &golden["segments"][0];
    let (a, b) = (
        seg[0].as_u64().unwrap() as usize,
        seg[1].as_u64().unwrap() as usize,
    );
    let mut sc = Scratch::new();
    for (key, solver, window) in [
        ("ls", Solver::Ls, Window::Whole),
        ("iv", Solver::Iv, Window::Whole),
        ("ls_range", Solver::Ls, "0.3..1.9".parse().unwrap()),
    ] {
        let cfg = EstimateConfig {
            torque_constant: g(&["torque_constant"]),
            lif_window: Some(l),
            solver,
            window,
            ..EstimateConfig::default()
        };
        let e = Estimator::new(cfg)
            .unwrap()
            .estimate(&stroke, &mut sc)
            .unwrap();
        let d = &e.diagnostics;
        assert_eq!(d.rows as f64, g(&[key, "rows"]), "{key} rows");
        assert_eq!(d.orientation, -1.0);
        for (name, got, tol) in [
            ("J", e.params.j, 1e-9),
            ("alpha", e.params.alpha, 1e-9),
            ("beta", e.params.beta, 1e-9),
            ("residual_rms", d.residual_rms, 1e-6),
            ("r2", d.r2, 1e-12),
            ("condition", d.condition, 1e-9),
            ("se_j", d.se_j, 1e-6),
            ("se_alpha", d.se_alpha, 1e-6),
            ("se_beta", d.se_beta, 1e-6),
        ] {
            let want = g(&[key, name]);
            assert!(rel(got, want) < tol, "{key} {name}: {got} vs numpy {want}");
        }
        if window == Window::Whole {
            assert!((d.start_s - stroke.time_s[a]).abs() < 1e-12, "{key} start");
            assert!((d.end_s - stroke.time_s[b - 1]).abs() < 1e-12, "{key} end");
            assert_eq!(d.segments, 1);
        }
    }
}

/// Noise-free stroke from the model: raised-cosine speed ramps over `ta`, cruise,
/// standstill before and after; `i = (J θ'' + α θ' + β)/Kt` while moving.
fn model_stroke(ts: f64, p: [f64; 4]) -> Stroke {
    let [j, alpha, beta, kt] = p;
    let (v, ta, cruise, t1) = (40.0, 0.5, 1.0, 0.2);
    let tm = 2.0 * ta + cruise;
    let n = ((t1 + tm + 0.2) / ts).round() as usize;
    let ramp = |tau: f64| {
        let x = tau / ta;
        (
            v * ta * 0.5 * (x - (PI * x).sin() / PI),
            v * 0.5 * (1.0 - (PI * x).cos()),
            v * PI / (2.0 * ta) * (PI * x).sin(),
        )
    };
    let d_ramp = v * ta * 0.5;
    let mut s = Stroke::default();
    for k in 0..n {
        let t = k as f64 * ts;
        let tt = t - t1;
        let (th, w, a) = if tt <= 0.0 {
            (0.0, 0.0, 0.0)
        } else if tt < ta {
            ramp(tt)
        } else if tt < ta + cruise {
            (d_ramp + v * (tt - ta), v, 0.0)
        } else if tt < tm {
            let (d, w, a) = ramp(tm - tt);
            (2.0 * d_ramp + v * cruise - d, w, -a)
        } else {
            (2.0 * d_ramp + v * cruise, 0.0, 0.0)
        };
        s.time_s.push(t);
        s.current_a.push(if w > 0.0 {
            (j * a + alpha * w + beta) / kt
        } else {
            0.0
        });
        s.voltage_v.push(0.0);
        s.angle_rad.push(-12.0 + th);
    }
    s
}

#[test]
fn exact_on_noise_free_model_data_to_second_order() {
    let p = [0.0064, 0.005, 1.28, 0.2];
    let worst = |ts: f64| {
        let st = model_stroke(ts, p);
        let cfg = EstimateConfig {
            torque_constant: p[3],
            lif_window: Some((0.03 / ts).round() as usize),
            ..EstimateConfig::default()
        };
        let e = Estimator::new(cfg)
            .unwrap()
            .estimate(&st, &mut Scratch::new())
            .unwrap();
        assert!(e.diagnostics.identifiable);
        assert!(e.diagnostics.r2 > 1.0 - 1e-9, "r2 {}", e.diagnostics.r2);
        [
            rel(e.params.j, p[0]),
            rel(e.params.alpha, p[1]),
            rel(e.params.beta, p[2]),
        ]
    };
    let coarse = worst(1e-3);
    let fine = worst(5e-4);
    for k in 0..3 {
        assert!(
            coarse[k] < 2e-5,
            "parameter {k}: relative error {} at 1 ms",
            coarse[k]
        );
        assert!(
            fine[k] < coarse[k] / 3.0,
            "parameter {k}: {} at 0.5 ms vs {} at 1 ms — not O(Ts²)",
            fine[k],
            coarse[k]
        );
    }
}

/// A small closed-loop rig: raised-cosine speed reference, speed PI on the encoder
/// speed (one-sample difference, first-order filter), current = controller output plus
/// a first-order current loop; Coulomb friction with stiction; quantized encoder
/// (`counts` per revolution), current noise `sigma_i` and a 10 mA ADC step. Returns the
/// stroke and the true (J, α, β).
fn closed_loop_stroke(seed: u64, ts: f64, counts: f64, sigma_i: f64, profile: f64) -> Stroke {
    let (j, alpha, beta, kt) = (0.0064, 0.005, 1.28, 0.2);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma_i).unwrap();
    let nsub = 10;
    let h = ts / nsub as f64;
    let (t1, ta) = (0.1, profile / 5.0);
    let v = 80.0 / (profile - ta);
    let vref = |t: f64| {
        let tt = t - t1;
        if tt <= 0.0 || tt >= profile {
            0.0
        } else if tt < ta {
            v * 0.5 * (1.0 - (PI * tt / ta).cos())
        } else if tt > profile - ta {
            v * 0.5 * (1.0 - (PI * (profile - tt) / ta).cos())
        } else {
            v
        }
    };
    let q = 2.0 * PI / counts;
    let (mut th, mut w, mut i, mut integ, mut wf, mut prev, mut pref) =
        (0.0f64, 0.0f64, 0.0f64, 0.0, 0.0, 0.0, 0.0);
    let mut stuck = true;
    let mut s = Stroke::default();
    let n = ((profile + 0.4) / ts) as usize;
    for k in 0..n {
        let t = k as f64 * ts;
        let th_m = (th / q).floor() * q;
        s.time_s.push(t);
        s.current_a
            .push(((i + noise.sample(&mut rng)) / 0.01).round() * 0.01);
        s.voltage_v.push(0.0);
        s.angle_rad.push(th_m);
        let wm = (th_m - prev) / ts;
        prev = th_m;
        wf += (ts / 0.004).min(1.0) * (wm - wf);
        let r = vref(t);
        pref += r * ts;
        let e = r + 4.0 * (pref - th_m) - wf;
        integ += e * ts;
        let ff = if r > 0.0 { beta / kt } else { 0.0 };
        let iref = (0.4 * e + 6.0 * integ + ff).clamp(-15.0, 15.0);
        for _ in 0..nsub {
            i += (iref - i) * (h / 5e-4);
            let tm = kt * i;
            if stuck {
                if tm.abs() > 1.2 * beta {
                    stuck = false;
                } else {
                    continue;
                }
            }
            let acc = (tm - alpha * w - beta * w.signum()) / j;
            let w_new = w + acc * h;
            if w_new <= 0.0 && tm.abs() <= 1.2 * beta {
                w = 0.0;
                stuck = true;
            } else {
                w = w_new;
            }
            th += w * h;
        }
    }
    s
}

const TRUE: [f64; 3] = [0.0064, 0.005, 1.28];

fn errors(e: &doorwatch::estimate::StrokeEstimate) -> [f64; 3] {
    [
        rel(e.params.j, TRUE[0]),
        rel(e.params.alpha, TRUE[1]),
        rel(e.params.beta, TRUE[2]),
    ]
}

#[test]
fn closed_loop_whole_stroke_is_accurate_and_paper_window_is_flagged() {
    let base = EstimateConfig {
        torque_constant: 0.2,
        ..EstimateConfig::default()
    };
    let mut sc = Scratch::new();
    for (seed, ts) in [(1u64, 1e-3), (2, 2.56e-4)] {
        // 3.5 s profile: the paper's 0.8–2.2 s lies at constant speed.
        let st = closed_loop_stroke(seed, ts, 4096.0, 0.02, 3.5);
        for solver in [Solver::Ls, Solver::Iv] {
            let e = Estimator::new(EstimateConfig {
                solver,
                ..base.clone()
            })
            .unwrap()
            .estimate(&st, &mut sc)
            .unwrap();
            let err = errors(&e);
            assert!(
                e.diagnostics.identifiable,
                "{solver} {ts}: {:?}",
                e.diagnostics
            );
            assert!(
                err[0] < 0.01 && err[1] < 0.05 && err[2] < 0.005,
                "{solver} at {ts}: errors {err:?}"
            );
        }
        let paper = Estimator::new(EstimateConfig {
            window: Window::Paper,
            ..base.clone()
        })
        .unwrap();
        match paper.estimate(&st, &mut sc) {
            Ok(e) => {
                assert!(
                    !e.diagnostics.identifiable,
                    "paper window: {:?}",
                    e.diagnostics
                );
                assert!(e.diagnostics.condition > 1e4);
            }
            Err(EstimateError::Singular { .. } | EstimateError::NotPhysical { .. }) => {}
            Err(other) => panic!("paper window: unexpected {other}"),
        }
    }
}

#[test]
fn rls_with_lambda_one_equals_ls_on_closed_loop_data() {
    let st = closed_loop_stroke(3, 1e-3, 1024.0, 0.05, 3.0);
    let mut sc = Scratch::new();
    let run = |solver, forgetting, sc: &mut Scratch| {
        Estimator::new(EstimateConfig {
            torque_constant: 0.2,
            solver,
            forgetting,
            ..EstimateConfig::default()
        })
        .unwrap()
        .estimate(&st, sc)
        .unwrap()
    };
    let ls = run(Solver::Ls, 1.0, &mut sc);
    let rls = run(Solver::Rls, 1.0, &mut sc);
    for (a, b) in [
        (rls.params.j, ls.params.j),
        (rls.params.alpha, ls.params.alpha),
        (rls.params.beta, ls.params.beta),
    ] {
        assert!(rel(a, b) < 1e-7, "RLS {a} vs LS {b}");
    }
    let forget = run(Solver::Rls, 0.995, &mut sc);
    assert!(rel(forget.params.alpha, ls.params.alpha) > 1e-5);
}

#[test]
fn standard_errors_cover_the_noise_spread() {
    // Over noise seeds (no model error), the spread of the estimates is of the order of
    // the reported standard errors (block sandwich): neither tiny nor huge.
    let cfg = EstimateConfig {
        torque_constant: 0.2,
        ..EstimateConfig::default()
    };
    let est = Estimator::new(cfg).unwrap();
    let mut sc = Scratch::new();
    let mut alphas = Vec::new();
    let mut ses = Vec::new();
    for seed in 0..16 {
        let st = closed_loop_stroke(100 + seed, 1e-3, 512.0, 0.2, 3.0);
        let e = est.estimate(&st, &mut sc).unwrap();
        alphas.push(e.params.alpha);
        ses.push(e.diagnostics.se_alpha);
    }
    let mean = alphas.iter().sum::<f64>() / alphas.len() as f64;
    let sd =
        (alphas.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (alphas.len() - 1) as f64).sqrt();
    let se = ses.iter().sum::<f64>() / ses.len() as f64;
    let ratio = sd / se;
    assert!(
        (0.3..3.0).contains(&ratio),
        "spread {sd:.3e} vs mean SE {se:.3e}"
    );
}

/// A crafted sample period (4,097 samples 5.421010862427521e-22 s apart) makes the
/// LIF window and the speed span overflow `usize`: a typed error, not a panic.
#[test]
fn an_absurd_sample_period_is_a_typed_error_not_an_overflow() {
    let ts = 5.421010862427521e-22;
    let mut s = Stroke::default();
    for k in 0..4097 {
        s.time_s.push(k as f64 * ts);
        s.current_a.push(1.0 + (k % 7) as f64);
        s.voltage_v.push(24.0);
        s.angle_rad.push(k as f64 * 1e-3);
    }
    let est = Estimator::new(EstimateConfig::default()).unwrap();
    let e = est.estimate(&s, &mut Scratch::new()).unwrap_err();
    assert!(matches!(e, EstimateError::SpanTooLong { .. }), "{e:?}");
    assert!(e.to_string().contains("sample period"), "{e}");
}
