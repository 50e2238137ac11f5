//! The uniform-sampling check of the LIF: the mean sample period and the distance of
//! every sample from the uniform grid (an AVX2 build of the lane-wise scan when the CPU
//! has it; the answer does not depend on the vector width).

use super::LifError;

/// The mean sample period `Ts = (t_last − t_0)/(n − 1)` of `time`, checking that every
/// sample lies within `max_jitter·Ts` of the uniform grid `t_0 + k·Ts` (see the module
/// docs). `max_jitter` is in sample periods (0.1 = a tenth of a period).
pub fn uniform_period(time: &[f64], max_jitter: f64) -> Result<f64, LifError> {
    let n = time.len();
    if n < 2 {
        return Err(LifError::TooFewSamples(n));
    }
    let t0 = time[0];
    let ts = (time[n - 1] - t0) / (n - 1) as f64;
    let tol = max_jitter * ts;
    // Fast path: one branch-free pass (vectorisable); the slow path below locates the
    // first offending sample only when something is wrong. `!(x <= tol)` also catches NaN.
    // Fast path: the grid deviation alone (|t_k − t_0 − k Ts| ≤ tol bounds every step by
    // 2 tol), counted lane-wise without branches so that it vectorises; NaN counts as bad.
    // The slow path below locates the first offending sample only when something is wrong.
    let mut bad = !(ts.is_finite() && ts > 0.0 && tol >= 0.0);
    bad |= !on_grid(time, t0, ts, tol);
    if !bad {
        return Ok(ts);
    }
    if let Some(index) = time.iter().position(|t| !t.is_finite()) {
        return Err(LifError::NonFiniteTime {
            index,
            time: time[index],
        });
    }
    if !(ts.is_finite() && ts > 0.0) {
        return Err(LifError::SamplePeriod(ts));
    }
    // Each interval first (locates a gap or a dropped sample exactly), then the grid
    // (catches a slowly drifting clock).
    for k in 1..n {
        let dev = (time[k] - time[k - 1] - ts).abs();
        if !(dev <= 2.0 * tol) {
            return Err(LifError::NonUniform {
                index: k,
                time: time[k],
                period: ts,
                deviation: dev / ts,
                tolerance: max_jitter,
            });
        }
    }
    for (k, &t) in time.iter().enumerate() {
        let dev = (t - (t0 + k as f64 * ts)).abs();
        if !(dev <= tol) {
            return Err(LifError::NonUniform {
                index: k,
                time: t,
                period: ts,
                deviation: dev / ts,
                tolerance: max_jitter,
            });
        }
    }
    // Only a NaN tolerance gets here.
    Err(LifError::NonUniform {
        index: 0,
        time: t0,
        period: ts,
        deviation: 0.0,
        tolerance: max_jitter,
    })
}

/// True when every `|t_k − t_0 − k Ts| ≤ tol` (NaN counts as off the grid): the fast
/// path of [`uniform_period`], compiled for AVX2 when the CPU has it (the answer does not
/// depend on the vector width).
fn on_grid(time: &[f64], t0: f64, ts: f64, tol: f64) -> bool {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { on_grid_avx2(time, t0, ts, tol) };
    }
    on_grid_any(time, t0, ts, tol)
}

/// [`on_grid_any`] compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn on_grid_avx2(time: &[f64], t0: f64, ts: f64, tol: f64) -> bool {
    on_grid_any(time, t0, ts, tol)
}

/// Lane-wise count without branches, so that it vectorises.
#[inline(always)]
fn on_grid_any(time: &[f64], t0: f64, ts: f64, tol: f64) -> bool {
    const W: usize = 4;
    let n = time.len();
    let mut count = [0.0f64; W];
    let mut kf = [0.0, 1.0, 2.0, 3.0];
    let (chunks, rest) = time.as_chunks::<W>();
    for c in chunks {
        for l in 0..W {
            let g = (c[l] - (t0 + kf[l] * ts)).abs();
            count[l] += if g <= tol { 0.0 } else { 1.0 };
            kf[l] += W as f64;
        }
    }
    let base = n - rest.len();
    let mut bad = false;
    for (j, &t) in rest.iter().enumerate() {
        let g = (t - (t0 + (base + j) as f64 * ts)).abs();
        bad |= !(g <= tol);
    }
    !(bad || count.iter().sum::<f64>() > 0.0)
}
