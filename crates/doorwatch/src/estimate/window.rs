//! Selection of the samples the regression uses: the motion segments of the `whole`
//! window and the time interval of `paper` / `A..B`.

/// The runs of samples where the door moves in the net direction `s` (±1) faster than
/// `threshold × peak speed` and lies at least `end_zone × travel` away from both ends of
/// the travelled range of angles, each shrunk by the speed estimator's half-span `m` at both
/// ends, appended to `out` as half-open index ranges. The speed at `k` is the centred
/// difference `s·(θ_{k+m} − θ_{k−m}) / (2m·Ts)` with `m = max(1, round(span_s/(2Ts)))`,
/// which averages encoder quantization over `2m` samples and is second-order accurate.
/// The erosion by `m` keeps an abrupt event (the breakaway lurch, the end-stop impact)
/// out of every run even though the centred difference smears it over `±m` samples.
///
/// Returns the peak speed (rad/s), 0 when the door does not move in direction `s`.
pub(crate) fn motion_segments(
    theta: &[f64],
    s: f64,
    ts: f64,
    threshold: f64,
    span_s: f64,
    end_zone: f64,
    out: &mut Vec<(usize, usize)>,
) -> f64 {
    out.clear();
    let n = theta.len();
    let m = ((span_s / ts / 2.0).round() as usize).max(1);
    // Checked: a crafted sample period makes `m` near `usize::MAX`.
    match m.checked_mul(2).and_then(|w| w.checked_add(1)) {
        Some(w) if w <= n => {}
        _ => return 0.0,
    }
    // One lane-wise pass (vectorisable) for the peak speed and the travelled range.
    const W: usize = 4;
    let (fwd, back) = (&theta[2 * m..], &theta[..n - 2 * m]);
    let len = fwd.len();
    let mut pk = [f64::NEG_INFINITY; W];
    let mut lo_l = [f64::INFINITY; W];
    let mut hi_l = [f64::NEG_INFINITY; W];
    let c = len / W * W;
    let mut i = 0;
    while i < c {
        for l in 0..W {
            let (a, b) = (fwd[i + l], back[i + l]);
            let d = s * (a - b);
            pk[l] = if d > pk[l] { d } else { pk[l] };
            let p = s * a;
            lo_l[l] = if p < lo_l[l] { p } else { lo_l[l] };
            hi_l[l] = if p > hi_l[l] { p } else { hi_l[l] };
        }
        i += W;
    }
    let (mut peak, mut pmin, mut pmax) = (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for l in 0..W {
        peak = peak.max(pk[l]);
        pmin = pmin.min(lo_l[l]);
        pmax = pmax.max(hi_l[l]);
    }
    for j in c..len {
        peak = peak.max(s * (fwd[j] - back[j]));
    }
    for &a in fwd[c..].iter().chain(&theta[..2 * m]) {
        pmin = pmin.min(s * a);
        pmax = pmax.max(s * a);
    }
    // Also false for NaN.
    if peak.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return 0.0;
    }
    let thr = threshold * peak;
    // The travel band away from both ends of the travelled range [p_min, p_max]
    // (oriented): [p_min + z Δ, p_max − z Δ], Δ = p_max − p_min.
    let travel = pmax - pmin;
    let (lo, hi) = (pmin + end_zone * travel, pmax - end_zone * travel);
    // Runs of `moving`; sample k = j + m sees fwd[j] = θ_{k+m}, back[j] = θ_{k−m}.
    let mid = &theta[m..m + len];
    let test = |f: f64, b: f64, c: f64| {
        let p = s * c;
        (s * (f - b) > thr) & (p >= lo) & (p <= hi)
    };
    // Runs located on a grid of m samples (the speed estimate's half-span), refined to
    // the sample wherever the grid changes state: a dip shorter than m samples between two
    // grid points that agree is ignored (the speed estimate averages over 2m anyway).
    let mut state = false;
    let mut run_start = 0usize;
    let mut last = 0usize; // samples before `last` are classified
    let mut jc = 0usize;
    loop {
        if test(fwd[jc], back[jc], mid[jc]) != state {
            for j in last..=jc {
                let mv = test(fwd[j], back[j], mid[j]);
                if mv != state {
                    let k = j + m;
                    if mv {
                        run_start = k;
                    } else if k > run_start + 2 * m {
                        out.push((run_start + m, k - m));
                    }
                    state = mv;
                }
            }
        }
        last = jc + 1;
        if jc == len - 1 {
            break;
        }
        jc = (jc + m).min(len - 1);
    }
    if state && n - m > run_start + 2 * m {
        out.push((run_start + m, n - 2 * m));
    }
    peak / (2.0 * m as f64 * ts)
}

/// The half-open index range of the samples whose time since the first sample lies in
/// `[start_s, end_s]` (a tolerance of 1e-6 sample periods absorbs rounding).
pub(crate) fn time_segment(time: &[f64], ts: f64, start_s: f64, end_s: f64) -> (usize, usize) {
    let t0 = time.first().copied().unwrap_or(0.0);
    let eps = 1e-6 * ts;
    let a = time.partition_point(|&t| t - t0 < start_s - eps);
    let b = time.partition_point(|&t| t - t0 <= end_s + eps);
    (a, b.max(a))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_moving_run_of_a_trapezoid_with_standstill_and_rebound() {
        let ts = 1e-3;
        // 0.2 s standstill, 1 s at 10 rad/s, 0.2 s standstill, a small rebound, standstill.
        let mut th = Vec::new();
        let mut a = 5.0;
        for k in 0..2000 {
            let v = match k {
                200..1200 => 10.0,
                1400..1450 => -4.0,
                _ => 0.0,
            };
            a += v * ts;
            th.push((a * 1000.0f64).round() / 1000.0); // 1 mrad encoder
        }
        let mut out = Vec::new();
        let peak = motion_segments(&th, 1.0, ts, 0.1, 0.01, 0.0, &mut out);
        assert!((peak - 10.0).abs() < 0.2, "peak {peak}");
        assert_eq!(out.len(), 1, "{out:?}");
        let (s, e) = out[0];
        assert!((200..=215).contains(&s), "start {s}");
        assert!((1185..=1200).contains(&e), "end {e}");
        // Oriented the other way, the rebound is the only forward motion.
        let neg: Vec<f64> = th.iter().map(|x| -x).collect();
        let p2 = motion_segments(&neg, -1.0, ts, 0.1, 0.01, 0.0, &mut out);
        assert!((p2 - 10.0).abs() < 0.2);
        // No motion at all.
        let flat = vec![1.0; 500];
        assert_eq!(
            motion_segments(&flat, 1.0, ts, 0.1, 0.01, 0.0, &mut out),
            0.0
        );
        assert!(out.is_empty());
    }

    #[test]
    fn end_zones_leave_out_the_ends_of_the_travel() {
        let ts = 1e-3;
        // Constant 10 rad/s for 1 s: 10 rad of travel; zones of 10 % = 1 rad = 100 samples.
        let th: Vec<f64> = (0..1400)
            .map(|k| (k.clamp(200, 1200) - 200) as f64 * 10.0 * ts)
            .collect();
        let mut out = Vec::new();
        motion_segments(&th, 1.0, ts, 0.1, 0.01, 0.1, &mut out);
        assert_eq!(out.len(), 1);
        let (a, b) = out[0];
        assert!(th[a] >= 1.0 - 1e-9 && th[a] < 1.1, "start at {}", th[a]);
        assert!(
            th[b - 1] <= 9.0 + 1e-9 && th[b - 1] > 8.9,
            "end at {}",
            th[b - 1]
        );
    }

    #[test]
    fn a_half_span_that_would_overflow_is_no_motion_not_a_panic() {
        // 0.01 s / 2^-70 s / 2 = 2^63.2...: `2m + 1` overflows `usize`.
        let ts = 5.421010862427521e-22;
        let th: Vec<f64> = (0..4097).map(|k| k as f64 * 1e-3).collect();
        let mut out = vec![(1, 2)];
        assert_eq!(motion_segments(&th, 1.0, ts, 0.1, 0.01, 0.0, &mut out), 0.0);
        assert!(out.is_empty());
    }

    #[test]
    fn time_segment_is_inclusive_within_rounding() {
        let ts = 1e-3;
        let t: Vec<f64> = (0..3000).map(|k| 0.5 + k as f64 * ts).collect();
        assert_eq!(time_segment(&t, ts, 0.8, 2.2), (800, 2201));
        assert_eq!(time_segment(&t, ts, 4.0, 5.0), (3000, 3000));
    }
}
