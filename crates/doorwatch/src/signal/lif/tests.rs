use super::*;

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// A deterministic, non-polynomial test signal.
fn signal(n: usize, ts: f64, f: impl Fn(f64) -> f64) -> Vec<f64> {
    (0..n).map(|k| f(k as f64 * ts)).collect()
}

#[test]
fn running_sums_equal_direct_trapezoid() {
    for (l, ts, a) in [(1usize, 1e-3, 0usize), (7, 2.56e-4, 3), (40, 1e-3, 11)] {
        let n = a + 6 * l + 57;
        let th = signal(n, ts, |t| {
            300.0 + 40.0 * t + 3.0 * (7.0 * t).sin() + t * t * t
        });
        let cur = signal(n, ts, |t| 1.5 + 0.3 * (23.0 * t).cos() - 0.2 * t);
        let lif = Lif::new(l, ts).unwrap();
        let mut count = 0;
        lif.for_each_row(&th, &cur, a..n, |r| {
            count += 1;
            let (d2, d1, d0) = (
                lif.direct_gamma2(&th, r.k),
                lif.direct_gamma1(&th, r.k),
                lif.direct_gamma0(&cur, r.k),
            );
            assert!(
                (r.g2 - d2).abs() <= 1e-12 * d2.abs().max(1e-6),
                "Γ2 at {}",
                r.k
            );
            assert!(rel(r.g1, d1) < 1e-11, "Γ1 at {}: {} vs {}", r.k, r.g1, d1);
            assert!(rel(r.g0, d0) < 1e-11, "Γ0 at {}: {} vs {}", r.k, r.g0, d0);
        });
        assert_eq!(count, n - a - 2 * l);
        assert_eq!(lif.rows_in(n - a), count);
    }
}

#[test]
fn long_stroke_running_sums_do_not_drift() {
    // 3 s at 256 µs, a large angle offset: the O(1) recursions stay at rounding level.
    let (ts, l) = (2.56e-4, 60);
    let n = 11_720;
    let th = signal(n, ts, |t| 1.0e3 + 60.0 * t - 25.0 * (1.3 * t).cos());
    let cur = signal(n, ts, |t| 2.0 + (5.0 * t).sin());
    let lif = Lif::new(l, ts).unwrap();
    let mut worst = 0.0f64;
    lif.for_each_row(&th, &cur, 0..n, |r| {
        if r.k % 97 == 0 || r.k == n - 1 {
            worst = worst
                .max(rel(r.g1, lif.direct_gamma1(&th, r.k)))
                .max(rel(r.g0, lif.direct_gamma0(&cur, r.k)));
        }
    });
    assert!(worst < 1e-9, "drift {worst}");
}

#[test]
fn discrete_identities_are_exact_for_low_degree_polynomials() {
    let (ts, l) = (1e-3, 25);
    let n = 400;
    let lif = Lif::new(l, ts).unwrap();
    // Cubic θ: the trapezoidal double integral of θ'' equals Γ2 θ exactly.
    let th = signal(n, ts, |t| 2.0 - 3.0 * t + 5.0 * t * t + 7.0 * t * t * t);
    let acc = signal(n, ts, |t| 10.0 + 42.0 * t);
    // Quadratic θ: the double integral of θ' equals Γ1 θ exactly.
    let th_q = signal(n, ts, |t| 1.0 + 4.0 * t - 6.0 * t * t);
    let vel_q = signal(n, ts, |t| 4.0 - 12.0 * t);
    let ones = vec![1.0; n];
    lif.for_each_row(&th, &acc, 0..n, |r| {
        assert!(rel(r.g0, r.g2) < 1e-11, "Γ0 θ'' vs Γ2 θ at {}", r.k);
    });
    let mut g1 = vec![0.0; n];
    lif.for_each_row(&th_q, &vel_q, 0..n, |r| {
        g1[r.k] = r.g1;
        assert!(rel(r.g0, r.g1) < 1e-11, "Γ0 θ' vs Γ1 θ at {}", r.k);
    });
    lif.for_each_row(&th_q, &ones, 0..n, |r| {
        assert!(rel(r.g0, lif.gamma0_d()) < 1e-12, "Γ0 1 vs T²");
    });
    // And not exact for a quartic (the test can fail): θ = t⁴.
    let th4 = signal(n, ts, |t| t.powi(4));
    let acc4 = signal(n, ts, |t| 12.0 * t * t);
    let mut worst = 0.0f64;
    lif.for_each_row(&th4, &acc4, 0..n, |r| worst = worst.max(rel(r.g0, r.g2)));
    assert!(
        worst > 1e-6,
        "quartic should show the trapezoidal error, got {worst}"
    );
}

#[test]
fn trapezoidal_error_is_second_order() {
    // Γ0 of θ'' vs Γ2 θ for a smooth non-polynomial θ at fixed window span T.
    let err = |ts: f64| {
        let l = (0.05 / ts).round() as usize;
        let n = (0.4 / ts) as usize;
        let th = signal(n, ts, |t| (9.0 * t).sin());
        let acc = signal(n, ts, |t| -81.0 * (9.0 * t).sin());
        let lif = Lif::new(l, ts).unwrap();
        let mut e = 0.0f64;
        lif.for_each_row(&th, &acc, 0..n, |r| e = e.max((r.g0 - r.g2).abs()));
        e
    };
    let ratio = err(1e-3) / err(5e-4);
    assert!((3.8..4.2).contains(&ratio), "ratio {ratio}");
}

#[test]
fn segment_rows_do_not_depend_on_samples_outside() {
    let (ts, l) = (1e-3, 10);
    let n = 200;
    let mut th = signal(n, ts, |t| 5.0 + 20.0 * t * t + t.sin());
    let mut cur = signal(n, ts, |t| 1.0 + t);
    let lif = Lif::new(l, ts).unwrap();
    let mut first = Vec::new();
    lif.for_each_row(&th, &cur, 50..150, |r| first.push(r));
    for k in (0..50).chain(150..n) {
        th[k] = 1e6;
        cur[k] = -1e6;
    }
    let mut second = Vec::new();
    lif.for_each_row(&th, &cur, 50..150, |r| second.push(r));
    assert_eq!(first.len(), 100 - 2 * l);
    assert_eq!(first, second);
    assert_eq!(first[0].k, 50 + 2 * l);
}

#[test]
fn fill_rows_equals_the_row_callback() {
    let (ts, l) = (2.56e-4, 37);
    for n in [2 * l + 10, 2 * l + 64, 2 * l + 65, 3001] {
        let th = signal(n, ts, |t| 20.0 * t + (9.0 * t).sin());
        let cur = signal(n, ts, |t| 1.0 + (4.0 * t).cos());
        let lif = Lif::new(l, ts).unwrap();
        let rows = lif.rows_in(n - 3);
        let (mut a, mut b, mut c) = (vec![0.0; rows], vec![0.0; rows], vec![0.0; rows]);
        let mut work = Vec::new();
        lif.fill_rows(&th, &cur, 3..n, &mut work, &mut a, &mut b, &mut c);
        // With a reference signal too (here the angle itself).
        let (mut a2, mut b2, mut c2, mut h2, mut h1) = (
            vec![0.0; rows],
            vec![0.0; rows],
            vec![0.0; rows],
            vec![0.0; rows],
            vec![0.0; rows],
        );
        lif.fill_rows_with_reference(
            &th,
            &cur,
            &th,
            3..n,
            &mut work,
            [&mut a2, &mut b2, &mut c2],
            [&mut h2, &mut h1],
        );
        assert_eq!((&a, &b, &c), (&a2, &b2, &c2));
        assert_eq!((&a, &b), (&h2, &h1));
        let mut j = 0;
        lif.for_each_row(&th, &cur, 3..n, |r| {
            assert!(
                (a[j] - r.g2).abs() <= 1e-12 * r.g2.abs().max(1e-9),
                "Γ2 row {j}"
            );
            assert!((b[j] - r.g1).abs() <= 1e-10 * r.g1.abs(), "Γ1 row {j}");
            assert!((c[j] - r.g0).abs() <= 1e-10 * r.g0.abs(), "Γ0 row {j}");
            j += 1;
        });
        assert_eq!(j, rows);
    }
}

#[test]
fn fold_row_sums_equals_the_sums_of_the_stored_rows() {
    let (ts, l) = (2.56e-4, 37);
    for n in [2 * l + 10, 2 * l + 64, 2 * l + 65, 3001] {
        let th = signal(n, ts, |t| 20.0 * t + (9.0 * t).sin());
        let cur = signal(n, ts, |t| 1.0 + (4.0 * t).cos());
        let lif = Lif::new(l, ts).unwrap();
        let rows = lif.rows_in(n - 3);
        let (mut y, mut v, mut x) = (vec![0.0; rows], vec![0.0; rows], vec![0.0; rows]);
        let mut work = Vec::new();
        lif.fill_rows(&th, &cur, 3..n, &mut work, &mut y, &mut v, &mut x);
        for (first, period) in [(1, 1), (5, 7), (rows, rows), (3 * l, 4 * l), (9, 4 * l)] {
            let mut groups = Vec::new();
            lif.fold_row_sums(&th, &cur, 3..n, &mut work, first, period, |g| {
                groups.push(*g)
            });
            let mut at = 0;
            for (gi, g) in groups.iter().enumerate() {
                let want = if gi == 0 { first } else { period }.min(rows - at);
                assert_eq!(g.n, want, "group {gi} size");
                let r = at..at + g.n;
                let sum = |f: &dyn Fn(usize) -> f64| r.clone().map(f).sum::<f64>();
                let close = |a: f64, b: f64| (a - b).abs() <= 1e-11 * b.abs().max(1e-300);
                for (got, want, what) in [
                    (g.xx, sum(&|j| x[j] * x[j]), "xx"),
                    (g.xv, sum(&|j| x[j] * v[j]), "xv"),
                    (g.x, sum(&|j| x[j]), "x"),
                    (g.vv, sum(&|j| v[j] * v[j]), "vv"),
                    (g.v, sum(&|j| v[j]), "v"),
                    (g.xy, sum(&|j| x[j] * y[j]), "xy"),
                    (g.vy, sum(&|j| v[j] * y[j]), "vy"),
                    (g.yy, sum(&|j| y[j] * y[j]), "yy"),
                ] {
                    assert!(close(got, want), "n {n} group {gi} {what}: {got} vs {want}");
                }
                // Σy (= ΣΓ2θ) sums terms of both signs: compare on the scale of Σ|y|.
                let scale = sum(&|j| y[j].abs());
                assert!((g.y - sum(&|j| y[j])).abs() <= 1e-12 * scale, "Σy");
                at += g.n;
            }
            assert_eq!(at, rows, "every row in one group");
        }
    }
}

#[test]
fn row_sums_kernel_gives_the_same_bits_with_and_without_avx2() {
    let (ts, l) = (2.56e-4, 11);
    let n = 2 * l + 203;
    let th = signal(n, ts, |t| 5.0 * t + (90.0 * t).sin());
    let bb = signal(n, ts, |t| 3.0 * t * t + (70.0 * t).cos());
    let dd = signal(n, ts, |t| t * t * t - (50.0 * t).sin());
    for rows in [0..203, 3..200, 0..2, 7..8] {
        let mut a = RowSums::default();
        let mut b = RowSums::default();
        a.add_rows(&th, &bb, &dd, l, rows.clone(), ts, ts * ts, 0.3);
        b.add_rows_any(&th, &bb, &dd, l, rows.clone(), ts, ts * ts, 0.3);
        assert_eq!(a, b, "rows {rows:?}");
        assert_eq!(a.n, rows.len());
    }
}

#[test]
fn short_segment_gives_no_rows() {
    let lif = Lif::new(10, 1e-3).unwrap();
    let x = vec![1.0; 30];
    let mut n = 0;
    lif.for_each_row(&x, &x, 5..25, |_| n += 1);
    assert_eq!(n, 0);
    lif.for_each_row(&x, &x, 5..26, |_| n += 1);
    assert_eq!(n, 1);
}

#[test]
fn uniform_period_accepts_jitter_and_rejects_gaps() {
    let ts = 2.56e-4;
    let mut t: Vec<f64> = (0..1000).map(|k| k as f64 * ts).collect();
    assert!((uniform_period(&t, 0.1).unwrap() - ts).abs() < 1e-15);
    // Timestamp jitter of ±5 % of a period is accepted.
    for (k, v) in t.iter_mut().enumerate().skip(1).take(998) {
        *v += if k % 2 == 0 { 0.05 } else { -0.05 } * ts;
    }
    assert!((uniform_period(&t, 0.1).unwrap() - ts).abs() < 1e-12);
    // A clock running 1 % fast over the second half drifts off the grid.
    let drift: Vec<f64> = (0..1000usize)
        .map(|k| k as f64 * ts + (k.saturating_sub(500)) as f64 * 0.01 * ts)
        .collect();
    assert!(matches!(
        uniform_period(&drift, 0.1),
        Err(LifError::NonUniform { .. })
    ));
    // A dropped sample is not.
    let mut gap: Vec<f64> = (0..1000).map(|k| k as f64 * ts).collect();
    gap.remove(400);
    match uniform_period(&gap, 0.1) {
        Err(LifError::NonUniform { index, .. }) => assert_eq!(index, 400),
        other => panic!("expected NonUniform, got {other:?}"),
    }
    assert_eq!(uniform_period(&[0.0], 0.1), Err(LifError::TooFewSamples(1)));
    assert!(matches!(
        uniform_period(&[0.0, f64::NAN, 1.0], 0.1),
        Err(LifError::NonFiniteTime { index: 1, .. })
    ));
    assert!(matches!(
        uniform_period(&[1.0, 1.0], 0.1),
        Err(LifError::SamplePeriod(_))
    ));
    assert_eq!(Lif::new(0, 1e-3), Err(LifError::Window));
    assert!(Lif::new(3, 0.0).is_err());
}
