use super::*;
use crate::estimate::EstimateError;
use std::f64::consts::PI;

/// Noise-free stroke from the model itself: raised-cosine speed ramps (accelerate
/// over `ta`, cruise, decelerate over `ta`), standstill before and after, current
/// `i = (J θ'' + α θ' + β)/Kt` while moving (0 at standstill).
fn model_stroke(ts: f64, v: f64, ta: f64, cruise: f64, p: [f64; 4]) -> Stroke {
    let [j, alpha, beta, kt] = p;
    let t1 = 0.2;
    let tm = 2.0 * ta + cruise;
    let n = ((t1 + tm + 0.2) / ts) as usize;
    let ramp = |tau: f64| -> (f64, f64, f64) {
        // distance, speed, acceleration of the raised-cosine ramp at tau ∈ [0, ta]
        let x = tau / ta;
        (
            v * ta * 0.5 * (x - (PI * x).sin() / PI),
            v * 0.5 * (1.0 - (PI * x).cos()),
            v * PI / (2.0 * ta) * (PI * x).sin(),
        )
    };
    let (d_ramp, _, _) = ramp(ta);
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
        let i = if w > 0.0 {
            (j * a + alpha * w + beta) / kt
        } else {
            0.0
        };
        s.time_s.push(t);
        s.current_a.push(i);
        s.voltage_v.push(0.0);
        s.angle_rad.push(3.0 + th);
    }
    s
}

const P: [f64; 4] = [0.0064, 0.005, 1.28, 0.2];

fn cfg(solver: Solver) -> EstimateConfig {
    EstimateConfig {
        torque_constant: P[3],
        solver,
        lif_window: Some(40),
        ..EstimateConfig::default()
    }
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

#[test]
fn rls_with_lambda_one_equals_batch_ls() {
    let st = model_stroke(1e-3, 40.0, 0.5, 1.0, P);
    let mut noisy = st.clone();
    // Deterministic "noise" so that the fit is not exact.
    for (k, (i, a)) in noisy
        .current_a
        .iter_mut()
        .zip(noisy.angle_rad.iter_mut())
        .enumerate()
    {
        *i += 0.02 * ((k * 7919 % 1000) as f64 / 1000.0 - 0.5);
        *a = (*a / 1.5e-3).round() * 1.5e-3;
    }
    let mut sc = Scratch::new();
    for s in [&st, &noisy] {
        let ls = Estimator::new(cfg(Solver::Ls))
            .unwrap()
            .estimate(s, &mut sc)
            .unwrap();
        let rls = Estimator::new(cfg(Solver::Rls))
            .unwrap()
            .estimate(s, &mut sc)
            .unwrap();
        for (a, b) in [
            (rls.params.j, ls.params.j),
            (rls.params.alpha, ls.params.alpha),
            (rls.params.beta, ls.params.beta),
        ] {
            assert!(rel(a, b) < 1e-7, "RLS {a} vs LS {b}");
        }
        assert_eq!(rls.diagnostics.rows, ls.diagnostics.rows);
    }
    // Forgetting changes the answer on the noisy stroke (the test can fail).
    let c = EstimateConfig {
        forgetting: 0.99,
        ..cfg(Solver::Rls)
    };
    let f = Estimator::new(c)
        .unwrap()
        .estimate(&noisy, &mut sc)
        .unwrap();
    let ls = Estimator::new(cfg(Solver::Ls))
        .unwrap()
        .estimate(&noisy, &mut sc)
        .unwrap();
    assert!(rel(f.params.alpha, ls.params.alpha) > 1e-4);
}

#[test]
fn orientation_offset_and_torque_constant_do_not_matter() {
    let st = model_stroke(1e-3, 40.0, 0.5, 1.0, P);
    let mut sc = Scratch::new();
    for solver in [Solver::Ls, Solver::Iv] {
        let e = Estimator::new(cfg(solver)).unwrap();
        let base = e.estimate(&st, &mut sc).unwrap();
        let mut flipped = st.clone();
        flipped.angle_rad.iter_mut().for_each(|a| *a = 250.0 - *a);
        flipped.current_a.iter_mut().for_each(|i| *i = -*i);
        let f = e.estimate(&flipped, &mut sc).unwrap();
        assert_eq!(base.diagnostics.orientation, 1.0);
        assert_eq!(f.diagnostics.orientation, -1.0);
        for (a, b) in [
            (f.params.j, base.params.j),
            (f.params.alpha, base.params.alpha),
            (f.params.beta, base.params.beta),
        ] {
            assert!(rel(a, b) < 1e-9, "{solver}: {a} vs {b}");
        }
        let e2 = Estimator::new(EstimateConfig {
            torque_constant: 2.0 * P[3],
            ..cfg(solver)
        })
        .unwrap();
        let d = e2.estimate(&st, &mut sc).unwrap();
        assert!(rel(d.params.j, 2.0 * base.params.j) < 1e-12);
        assert!(rel(d.params.beta, 2.0 * base.params.beta) < 1e-12);
    }
}

#[test]
fn bad_strokes_get_typed_errors() {
    let e = Estimator::new(cfg(Solver::Ls)).unwrap();
    let mut sc = Scratch::new();
    let st = model_stroke(1e-3, 40.0, 0.5, 1.0, P);
    // No motion.
    let mut still = st.clone();
    still.angle_rad.iter_mut().for_each(|a| *a = 1.0);
    assert!(matches!(
        e.estimate(&still, &mut sc),
        Err(EstimateError::NoMotion { .. })
    ));
    // NaN.
    let mut nan = st.clone();
    nan.current_a[77] = f64::NAN;
    match e.estimate(&nan, &mut sc) {
        Err(EstimateError::Input { message }) => {
            assert!(message.contains("sample 77") && message.contains("current_a"))
        }
        other => panic!("{other:?}"),
    }
    // Lengths.
    let mut short = st.clone();
    short.angle_rad.pop();
    assert!(matches!(
        e.estimate(&short, &mut sc),
        Err(EstimateError::Input { .. })
    ));
    // A dropped sample.
    let mut gap = st.clone();
    gap.time_s.remove(900);
    gap.current_a.remove(900);
    gap.angle_rad.remove(900);
    assert!(matches!(
        e.estimate(&gap, &mut sc),
        Err(EstimateError::Sampling(_))
    ));
    // Too short for the LIF window.
    let long = Estimator::new(EstimateConfig {
        lif_window: Some(2000),
        ..cfg(Solver::Ls)
    })
    .unwrap();
    assert!(matches!(
        long.estimate(&st, &mut sc),
        Err(EstimateError::TooShort { .. })
    ));
    // A window past the end of the stroke.
    let late = Estimator::new(EstimateConfig {
        window: "10..12".parse().unwrap(),
        ..cfg(Solver::Ls)
    })
    .unwrap();
    assert!(matches!(
        late.estimate(&st, &mut sc),
        Err(EstimateError::TooShort { .. })
    ));
    // Zero current everywhere: the regression cannot hold.
    let mut dead = st.clone();
    dead.current_a.iter_mut().for_each(|i| *i = 0.0);
    assert!(e.estimate(&dead, &mut sc).is_err());
}

#[test]
fn constant_speed_window_is_not_identifiable() {
    // Noise-free: exactly collinear regressors (singular or flagged, never confident).
    let st = model_stroke(1e-3, 40.0, 0.4, 2.2, P);
    let e = Estimator::new(EstimateConfig {
        window: Window::Paper,
        ..cfg(Solver::Ls)
    })
    .unwrap();
    let mut sc = Scratch::new();
    match e.estimate(&st, &mut sc) {
        Ok(r) => assert!(!r.diagnostics.identifiable, "{:?}", r.diagnostics),
        Err(EstimateError::Singular { .. } | EstimateError::NotPhysical { .. }) => {}
        Err(other) => panic!("unexpected {other}"),
    }
    // The whole stroke is identifiable and exact.
    let w = Estimator::new(cfg(Solver::Ls))
        .unwrap()
        .estimate(&st, &mut sc)
        .unwrap();
    assert!(w.diagnostics.identifiable, "{:?}", w.diagnostics);
}

#[test]
fn a_stroke_that_stops_and_restarts_gives_two_segments() {
    let a = model_stroke(1e-3, 40.0, 0.4, 0.5, P);
    let b = model_stroke(1e-3, 30.0, 0.3, 0.6, P);
    let mut st = a.clone();
    let (t_end, th_end) = (a.time_s[a.len() - 1], a.angle_rad[a.len() - 1]);
    for k in 1..b.len() {
        st.time_s.push(t_end + b.time_s[k]);
        st.current_a.push(b.current_a[k]);
        st.voltage_v.push(0.0);
        st.angle_rad.push(th_end + b.angle_rad[k] - b.angle_rad[0]);
    }
    let e = Estimator::new(cfg(Solver::Ls))
        .unwrap()
        .estimate(&st, &mut Scratch::new())
        .unwrap();
    assert_eq!(e.diagnostics.segments, 2, "{:?}", e.diagnostics);
    assert!(rel(e.params.j, P[0]) < 1e-4, "J {}", e.params.j);
    assert!(rel(e.params.alpha, P[1]) < 1e-3, "alpha {}", e.params.alpha);
    assert!(rel(e.params.beta, P[2]) < 1e-4, "beta {}", e.params.beta);
}

#[test]
fn fused_ls_sums_equal_the_sums_of_the_stored_rows() {
    // Two segments (stop and restart), so that blocks straddle a segment boundary.
    let a = model_stroke(1e-3, 40.0, 0.4, 0.5, P);
    let b = model_stroke(1e-3, 30.0, 0.3, 0.6, P);
    let mut st = a.clone();
    let (t_end, th_end) = (a.time_s[a.len() - 1], a.angle_rad[a.len() - 1]);
    for k in 1..b.len() {
        st.time_s.push(t_end + b.time_s[k]);
        st.current_a
            .push(b.current_a[k] + 0.01 * ((k * 7919 % 1000) as f64 / 1e3));
        st.voltage_v.push(0.0);
        st.angle_rad.push(th_end + b.angle_rad[k] - b.angle_rad[0]);
    }
    let lif = Lif::new(40, 1e-3).unwrap();
    let mut sc = Scratch::new();
    motion_segments(&st.angle_rad, 1.0, 1e-3, 0.1, 0.01, 0.01, &mut sc.segments);
    assert_eq!(sc.segments.len(), 2, "{:?}", sc.segments);
    for s in [1.0, -1.0] {
        for block in [1, 37, 160, 100_000] {
            let (th, cur) = (&st.angle_rad, &st.current_a);
            let old = accumulate(&lif, th, cur, s, block, false, &mut sc);
            let old_blocks = sc.blocks.clone();
            let new = accumulate_ls(&lif, th, cur, s, block, &mut sc);
            assert_eq!(old_blocks.len(), sc.blocks.len(), "block {block}");
            let close = |x: f64, y: f64, scale: f64| (x - y).abs() <= 1e-11 * scale;
            for (bo, bn) in old_blocks.iter().zip(&sc.blocks) {
                let scale = bo.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (x, y) in bo.iter().zip(bn) {
                    assert!(close(*x, *y, scale), "block {block}: {bo:?} vs {bn:?}");
                }
            }
            assert_eq!(
                (old.rows, old.first_k, old.last_k, old.segments),
                (new.rows, new.first_k, new.last_k, new.segments)
            );
            assert!(close(old.yy, new.yy, old.yy));
            for (x, y) in old.ata.iter().zip(new.ata.iter()) {
                assert!(close(*x, *y, old.ata.amax()));
            }
            for (x, y) in old.aty.iter().zip(new.aty.iter()) {
                assert!(close(*x, *y, old.aty.amax()));
            }
            // The same estimate and standard errors, to rounding.
            let e = Estimator::new(cfg(Solver::Ls)).unwrap();
            let ts = 1e-3;
            let solve =
                |t: &Totals, sc: &Scratch| e.solve(&lif, ts, s, 1.0, &st.time_s, t, sc).unwrap();
            let rn = solve(&new, &sc);
            accumulate(&lif, th, cur, s, block, false, &mut sc);
            let ro = solve(&old, &sc);
            let (po, pn, dgo, dgn) = (ro.params, rn.params, ro.diagnostics, rn.diagnostics);
            for (x, y) in [(po.j, pn.j), (po.alpha, pn.alpha), (po.beta, pn.beta)] {
                assert!(rel(x, y) < 1e-9, "block {block}: {x} vs {y}");
            }
            // Standard errors: relative with the block sandwich; with one block the
            // textbook σ² fallback of this noise-free stroke is rounding noise (RSS by
            // cancellation), so compare it on the scale of the parameter.
            for (x, y, p) in [
                (dgo.se_j, dgn.se_j, po.j),
                (dgo.se_alpha, dgn.se_alpha, po.alpha),
                (dgo.se_beta, dgn.se_beta, po.beta),
            ] {
                let tol = if block < 100_000 {
                    1e-9 * x.abs()
                } else {
                    1e-9 * p.abs()
                };
                assert!((x - y).abs() <= tol, "block {block}: SE {x} vs {y}");
            }
        }
    }
}

#[test]
fn scratch_is_reused_without_growing() {
    let st = model_stroke(1e-3, 40.0, 0.5, 1.0, P);
    let mut sc = Scratch::new();
    for solver in [Solver::Ls, Solver::Iv, Solver::Rls] {
        let e = Estimator::new(cfg(solver)).unwrap();
        e.estimate(&st, &mut sc).unwrap();
        let caps = |sc: &Scratch| {
            (
                sc.segments.capacity(),
                sc.smooth.capacity(),
                sc.blocks.capacity(),
                sc.rows.iter().map(|r| r.capacity()).collect::<Vec<_>>(),
            )
        };
        let ptrs = |sc: &Scratch| {
            (
                sc.smooth.as_ptr(),
                sc.blocks.as_ptr(),
                sc.rows.iter().map(|r| r.as_ptr()).collect::<Vec<_>>(),
            )
        };
        let (c0, p0) = (caps(&sc), ptrs(&sc));
        e.estimate(&st, &mut sc).unwrap();
        assert_eq!(c0, caps(&sc));
        assert_eq!(p0, ptrs(&sc));
    }
}
