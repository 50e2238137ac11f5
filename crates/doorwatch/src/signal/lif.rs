//! The linear integral filter (LIF) of paper eq. (6), for the second-order door model.
//!
//! # The model and the filter
//!
//! The door model (paper eq. 4, with the corrections of `NOTES.md`) is
//!
//! ```text
//! J θ'' = Kt i − α θ' − β d            θ the shaft angle, i the motor current, d = ±1
//! θ''   = b1 i − a1 θ' + b2 d          b1 = Kt/J,  a1 = α/J,  b2 = −β/J
//! ```
//!
//! (mind the sign of the `d` term: eq. 5 has `−β/J`). Integrating twice over a window of
//! `L` samples, `T = L·Ts`, with the window integral `I f(t) = ∫_{t−T}^{t} f(τ) dτ`, removes
//! every derivative:
//!
//! ```text
//! I² θ'' (t) = θ(t) − 2θ(t−T) + θ(t−2T)          =: Γ2 θ
//! I² θ'  (t) = I[θ(τ) − θ(τ−T)] (t)               =: Γ1 θ
//! I² u   (t) = the double (nested-window) integral =: Γ0 u
//! I² d       = d·T²                               =: Γ0 d   (d constant)
//! ```
//!
//! so that eq. (6) reads `Γ2 θ(k) = b1 Γ0 i(k) − a1 Γ1 θ(k) + b2 Γ0 d(k)`, linear in the
//! unknowns (eq. 7: `φ = (Γ0 i, Γ1 θ, Γ0 d)`, parameters `(b1, −a1, b2)`).
//!
//! # Discrete form (trapezoidal rule)
//!
//! Sampled at `t_k = t_0 + k·Ts`, with the trapezoidal window sum
//! `S x(k) = Ts·(x_{k−L}/2 + x_{k−L+1} + … + x_{k−1} + x_k/2)`:
//!
//! - `Γ2 θ(k) = θ_k − 2θ_{k−L} + θ_{k−2L}` — exact, no integration;
//! - `Γ1 θ(k) = S u(k)` with `u_j = θ_j − θ_{j−L}`;
//! - `Γ0 x(k) = S (S x)(k)` (two nested windows, support `x_{k−2L} … x_k`);
//! - `Γ0 d = d·(L·Ts)²` — exact.
//!
//! Every row `k` depends only on the samples `k−2L … k` (the *support* of the row).
//! Discrete identities, checked in the tests below to rounding error:
//! `Γ0 θ'' = Γ2 θ` exactly when `θ` is a polynomial of degree ≤ 3 (the trapezoidal rule is
//! exact for the linear `θ''` and for its linear window integral); `Γ0 θ' = Γ1 θ` exactly
//! for quadratic `θ`; `Γ0 1 = T²`. For smooth signals the trapezoidal error is
//! `O(Ts²)` relative.
//!
//! # O(1) per sample
//!
//! Nothing is convolved. With the running sums `R_k = Σ_{j=k−L+1}^{k} x_j`:
//!
//! - `S x(k)/Ts = R_k − (x_k − x_{k−L})/2`, and `R_k = R_{k−1} + x_k − x_{k−L}`;
//! - `Γ0 x(k)/Ts² = Q_k − (s_k − s_{k−L})/2` with `s = S x/Ts`, `Q_k = Q_{k−1} + s_k − s_{k−L}`,
//!   where `s_{k−L}` comes from a lagged running sum `R_{k−L}` (no history buffer);
//! - `Σ_{j=k−L+1}^{k} u_j = Σ_{j≤k} Γ2 θ(j)` (telescoping), so
//!   `Γ1 θ(k) = Ts·(P_k − Γ2 θ(k)/2)` with `P_k = P_{k−1} + Γ2 θ(k)`.
//!
//! A filter over a segment `[a, b)` of the samples reads the samples before `a` as a
//! constant extension (`θ_a`) or zero (current) during its first `2L` steps and emits rows
//! `k = a+2L … b−1`; those rows do not depend on the padding.
//!
//! # Sample times
//!
//! The filter assumes uniform sampling: every window spans the same time `T`. Exports of
//! real recorders carry timestamp jitter (rounded or late-stamped times of a uniform
//! sample clock). [`uniform_period`] accepts a stroke whose times stay within a fraction
//! (`max_jitter`, e.g. 0.1) of a sample period of the uniform grid
//! `t_0 + k·Ts`, `Ts = (t_last − t_0)/(n − 1)`, and treats it as uniform; anything else
//! (a dropped sample, a gap, a changed rate) is an error that names the first offending
//! sample, so that the user can resample the stroke deliberately rather than have the
//! filter integrate over windows of unequal length.

// Negated comparisons (`!(x <= tol)`) are deliberate throughout: they treat NaN as failing.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::ops::Range;

/// Errors of the linear integral filter.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LifError {
    /// The window length is zero.
    #[error("LIF window must be at least 1 sample")]
    Window,
    /// The sample period is not a positive finite number.
    #[error("sample period {0} s is not a positive finite number")]
    SamplePeriod(f64),
    /// Too few samples to define a sample period.
    #[error("{0} samples: at least 2 are needed to define a sample period")]
    TooFewSamples(usize),
    /// A sample time is not finite.
    #[error("sample {index}: time {time} is not a finite number")]
    NonFiniteTime {
        /// 0-based sample index.
        index: usize,
        /// The time read.
        time: f64,
    },
    /// The sample times are not uniform within the tolerance.
    #[error(
        "sample {index}: time {time} s is {deviation:.3} sample periods off the uniform grid \
         (period {period} s, tolerance {tolerance} periods per sample); the LIF needs uniform \
         sampling: resample the stroke or raise the jitter tolerance"
    )]
    NonUniform {
        /// 0-based index of the first sample off the grid.
        index: usize,
        /// Its time, s.
        time: f64,
        /// The mean sample period, s.
        period: f64,
        /// Distance from the grid in sample periods.
        deviation: f64,
        /// The tolerance in sample periods.
        tolerance: f64,
    },
}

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

/// One row of the LIF regression at sample `k` (paper eq. 6): the filtered angle and
/// current. `Γ0 d` is the constant [`Lif::gamma0_d`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LifRow {
    /// The sample index the row belongs to (its support is `k−2L … k`).
    pub k: usize,
    /// `Γ2 θ(k) = θ_k − 2θ_{k−L} + θ_{k−2L}`, rad.
    pub g2: f64,
    /// `Γ1 θ(k)`, rad·s.
    pub g1: f64,
    /// `Γ0 i(k)`, A·s².
    pub g0: f64,
}

/// Running state of `Γ2 θ` and `Γ1 θ` (O(1) per sample, see the module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AngleFilter {
    p: f64,
}

impl AngleFilter {
    /// One step with `θ_k`, `θ_{k−L}`, `θ_{k−2L}`; returns `(Γ2 θ(k), Γ1 θ(k)/Ts)`.
    #[inline(always)]
    pub fn step(&mut self, th: f64, th_l: f64, th_2l: f64) -> (f64, f64) {
        let g2 = (th - th_l) - (th_l - th_2l);
        self.p += g2;
        (g2, self.p - 0.5 * g2)
    }
}

/// Running state of the double window integral `Γ0 x` (O(1) per sample).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DoubleIntegral {
    r: f64,
    r_lag: f64,
    q: f64,
}

impl DoubleIntegral {
    /// One step with `x_k`, `x_{k−L}`, `x_{k−2L}`; returns `Γ0 x(k)/Ts²`.
    #[inline(always)]
    pub fn step(&mut self, x: f64, x_l: f64, x_2l: f64) -> f64 {
        let d1 = x - x_l;
        let d2 = x_l - x_2l;
        self.r += d1;
        self.r_lag += d2;
        let ds = (self.r - 0.5 * d1) - (self.r_lag - 0.5 * d2);
        self.q += ds;
        self.q - 0.5 * ds
    }
}

/// `out[j] = scale·(f[j+2L] − 2 f[j+L] + f[j]) + add` for every row `j` (vectorises).
#[inline]
fn second_difference(f: &[f64], l: usize, scale: f64, add: f64, out: &mut [f64]) {
    let m = out.len();
    let (f0, f1, f2) = (&f[..m], &f[l..l + m], &f[2 * l..2 * l + m]);
    for j in 0..m {
        out[j] = scale * ((f2[j] - f1[j]) - (f1[j] - f0[j])) + add;
    }
}

/// The cumulative sums of [`Lif::fill_rows`] over one or two segments.
struct Cum<'a> {
    theta: &'a [f64],
    current: &'a [f64],
    reference: Option<&'a [f64]>,
}

impl<'a> Cum<'a> {
    fn new(theta: &'a [f64], current: &'a [f64], reference: Option<&'a [f64]>) -> Self {
        Self {
            theta,
            current,
            reference,
        }
    }

    /// One segment `[a, a + len)`: `w = [B; D; (R)]`, `B = Cθ − θ/2`, `D = C2 − C1 + i/4`,
    /// `R = Cr − r/2`, all with the segment's first sample removed.
    fn sums1(&self, a: usize, len: usize, w: &mut [f64]) {
        let (th, x) = (&self.theta[a..a + len], &self.current[a..a + len]);
        let (bb, rest) = w.split_at_mut(len);
        let (dd, rr) = rest.split_at_mut(len);
        let (t0, x0) = (th[0], x[0]);
        let (mut ct, mut c1, mut c2) = (0.0, 0.0, 0.0);
        for k in 0..len {
            let u = th[k] - t0;
            let v = x[k] - x0;
            ct += u;
            c1 += v;
            c2 += c1;
            bb[k] = ct - 0.5 * u;
            dd[k] = (c2 - c1) + 0.25 * v;
        }
        if let Some(r) = self.reference {
            let r = &r[a..a + len];
            let (r0, mut cr) = (r[0], 0.0);
            for k in 0..len {
                let u = r[k] - r0;
                cr += u;
                rr[k] = cr - 0.5 * u;
            }
        }
    }

    /// Two segments, their serial sums interleaved (independent dependency chains).
    fn sums2(&self, a: usize, la: usize, wa: &mut [f64], b: usize, lb: usize, wb: &mut [f64]) {
        let (tha, xa) = (&self.theta[a..a + la], &self.current[a..a + la]);
        let (thb, xb) = (&self.theta[b..b + lb], &self.current[b..b + lb]);
        let (ba, rest) = wa.split_at_mut(la);
        let (da, ra) = rest.split_at_mut(la);
        let (bbb, rest) = wb.split_at_mut(lb);
        let (db, rb) = rest.split_at_mut(lb);
        let (ta0, xa0, tb0, xb0) = (tha[0], xa[0], thb[0], xb[0]);
        let (mut cta, mut c1a, mut c2a) = (0.0, 0.0, 0.0);
        let (mut ctb, mut c1b, mut c2b) = (0.0, 0.0, 0.0);
        let m = la.min(lb);
        let (ba, da) = (&mut ba[..la], &mut da[..la]);
        let (bbb, db) = (&mut bbb[..lb], &mut db[..lb]);
        for k in 0..m {
            let u = tha[k] - ta0;
            let v = xa[k] - xa0;
            cta += u;
            c1a += v;
            c2a += c1a;
            ba[k] = cta - 0.5 * u;
            da[k] = (c2a - c1a) + 0.25 * v;
            let u = thb[k] - tb0;
            let v = xb[k] - xb0;
            ctb += u;
            c1b += v;
            c2b += c1b;
            bbb[k] = ctb - 0.5 * u;
            db[k] = (c2b - c1b) + 0.25 * v;
        }
        for k in m..la {
            let u = tha[k] - ta0;
            let v = xa[k] - xa0;
            cta += u;
            c1a += v;
            c2a += c1a;
            ba[k] = cta - 0.5 * u;
            da[k] = (c2a - c1a) + 0.25 * v;
        }
        for k in m..lb {
            let u = thb[k] - tb0;
            let v = xb[k] - xb0;
            ctb += u;
            c1b += v;
            c2b += c1b;
            bbb[k] = ctb - 0.5 * u;
            db[k] = (c2b - c1b) + 0.25 * v;
        }
        if let Some(r) = self.reference {
            for (seg, len, out) in [(a, la, ra), (b, lb, rb)] {
                let r = &r[seg..seg + len];
                let (r0, mut cr) = (r[0], 0.0);
                for k in 0..len {
                    let u = r[k] - r0;
                    cr += u;
                    out[k] = cr - 0.5 * u;
                }
            }
        }
    }
}

/// Least-squares sums of a group of LIF rows `(y, v, x) = (Γ2 θ, Γ1 θ, Γ0 i)`, from
/// [`Lif::fold_row_sums`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RowSums {
    /// `Σ x²`.
    pub xx: f64,
    /// `Σ x v`.
    pub xv: f64,
    /// `Σ x`.
    pub x: f64,
    /// `Σ v²`.
    pub vv: f64,
    /// `Σ v`.
    pub v: f64,
    /// `Σ x y`.
    pub xy: f64,
    /// `Σ v y`.
    pub vy: f64,
    /// `Σ y`.
    pub y: f64,
    /// `Σ y²`.
    pub yy: f64,
    /// Number of rows.
    pub n: usize,
}

/// The first `c` values of `f` as whole chunks of [`SUM_LANES`].
#[inline(always)]
fn ch(f: &[f64], c: usize) -> &[[f64; SUM_LANES]] {
    f[..c].as_chunks::<SUM_LANES>().0
}

/// Independent partial sums per quantity of [`RowSums::add_rows`] (one 256-bit vector
/// each with AVX2). The summation order is the same with and without AVX2: the same bits
/// on every machine.
const SUM_LANES: usize = 4;

/// The three taps `x[r..r+m]`, `x[r+L..r+L+m]`, `x[r+2L..r+2L+m]` of a second
/// difference `Δ²x(k) = x(k+2L) − 2x(k+L) + x(k)` over the rows `r..r+m`.
#[inline(always)]
fn taps(x: &[f64], r: usize, l: usize, m: usize) -> (&[f64], &[f64], &[f64]) {
    (
        &x[r..r + m],
        &x[r + l..r + l + m],
        &x[r + 2 * l..r + 2 * l + m],
    )
}

impl RowSums {
    /// [`RowSums::add_rows_any`], compiled for AVX2 when the CPU has it (checked at run
    /// time; no fused multiply-add, so the same roundings as the baseline build).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn add_rows(
        &mut self,
        th: &[f64],
        bb: &[f64],
        dd: &[f64],
        l: usize,
        rows: Range<usize>,
        ts: f64,
        ts2: f64,
        add: f64,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2 (checked just above).
            return unsafe { self.add_rows_avx2(th, bb, dd, l, rows, ts, ts2, add) };
        }
        self.add_rows_any(th, bb, dd, l, rows, ts, ts2, add)
    }

    /// [`RowSums::add_rows_any`] compiled with AVX2 enabled.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    unsafe fn add_rows_avx2(
        &mut self,
        th: &[f64],
        bb: &[f64],
        dd: &[f64],
        l: usize,
        rows: Range<usize>,
        ts: f64,
        ts2: f64,
        add: f64,
    ) {
        let m = rows.len();
        let r = rows.start;
        let c = m / SUM_LANES * SUM_LANES;
        let sl = |f: &[f64], o: usize| -> *const f64 { f[r + o..r + o + c].as_ptr() };
        let p = [
            sl(th, 0),
            sl(th, l),
            sl(th, 2 * l),
            sl(bb, 0),
            sl(bb, l),
            sl(bb, 2 * l),
            sl(dd, 0),
            sl(dd, l),
            sl(dd, 2 * l),
        ];
        use std::arch::x86_64::*;
        let (vts2, vadd) = (_mm256_set1_pd(ts2), _mm256_set1_pd(add));
        let mut a = [_mm256_setzero_pd(); 9];
        let mut i = 0;
        while i < c {
            // SAFETY: every pointer starts a slice of `c` values (bounds checked by `sl`)
            // and `i + SUM_LANES ≤ c`.
            let ld = |q: *const f64| unsafe { _mm256_loadu_pd(q.add(i)) };
            let d2 = |f0: __m256d, f1: __m256d, f2: __m256d| {
                _mm256_sub_pd(_mm256_sub_pd(f2, f1), _mm256_sub_pd(f1, f0))
            };
            let y = d2(ld(p[0]), ld(p[1]), ld(p[2]));
            let v = d2(ld(p[3]), ld(p[4]), ld(p[5]));
            let x = _mm256_add_pd(_mm256_mul_pd(vts2, d2(ld(p[6]), ld(p[7]), ld(p[8]))), vadd);
            a[0] = _mm256_add_pd(a[0], _mm256_mul_pd(x, x));
            a[1] = _mm256_add_pd(a[1], _mm256_mul_pd(x, v));
            a[2] = _mm256_add_pd(a[2], x);
            a[3] = _mm256_add_pd(a[3], _mm256_mul_pd(v, v));
            a[4] = _mm256_add_pd(a[4], v);
            a[5] = _mm256_add_pd(a[5], _mm256_mul_pd(x, y));
            a[6] = _mm256_add_pd(a[6], _mm256_mul_pd(v, y));
            a[7] = _mm256_add_pd(a[7], y);
            a[8] = _mm256_add_pd(a[8], _mm256_mul_pd(y, y));
            i += SUM_LANES;
        }
        let mut lanes = [[0.0f64; SUM_LANES]; 9];
        for (o, v) in lanes.iter_mut().zip(a) {
            // SAFETY: `o` is four writable f64.
            unsafe { _mm256_storeu_pd(o.as_mut_ptr(), v) };
        }
        self.finish(th, bb, dd, l, rows, ts, ts2, add, lanes, c)
    }

    /// Adds the rows `rows` of one half-segment: row `j` is `y = Δ²th`, `v = ts Δ²bb`,
    /// `x = ts2 Δ²dd + add` at `j + 2L` (`Δ² f(j) = f(j+2L) − 2f(j+L) + f(j)`).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn add_rows_any(
        &mut self,
        th: &[f64],
        bb: &[f64],
        dd: &[f64],
        l: usize,
        rows: Range<usize>,
        ts: f64,
        ts2: f64,
        add: f64,
    ) {
        let m = rows.len();
        let r = rows.start;
        let (t0, t1, t2) = taps(th, r, l, m);
        let (b0, b1, b2) = taps(bb, r, l, m);
        let (d0, d1, d2) = taps(dd, r, l, m);
        // `v` is summed unscaled (`Δ²bb`) and `ts` applied to the sums once.
        let mut a = [[0.0f64; SUM_LANES]; 9];
        let c = m / SUM_LANES * SUM_LANES;
        // Whole chunks of SUM_LANES rows, zipped: no bounds checks, vector loads.
        let th3 = ch(t0, c).iter().zip(ch(t1, c)).zip(ch(t2, c));
        let bb3 = ch(b0, c).iter().zip(ch(b1, c)).zip(ch(b2, c));
        let dd3 = ch(d0, c).iter().zip(ch(d1, c)).zip(ch(d2, c));
        for (((tc0, tc1), tc2), (((bc0, bc1), bc2), ((dc0, dc1), dc2))) in th3.zip(bb3.zip(dd3)) {
            let (mut y, mut v, mut x) = ([0.0; SUM_LANES], [0.0; SUM_LANES], [0.0; SUM_LANES]);
            for ln in 0..SUM_LANES {
                y[ln] = (tc2[ln] - tc1[ln]) - (tc1[ln] - tc0[ln]);
                v[ln] = (bc2[ln] - bc1[ln]) - (bc1[ln] - bc0[ln]);
                x[ln] = ts2 * ((dc2[ln] - dc1[ln]) - (dc1[ln] - dc0[ln])) + add;
            }
            for ln in 0..SUM_LANES {
                let (y, v, x) = (y[ln], v[ln], x[ln]);
                a[0][ln] += x * x;
                a[1][ln] += x * v;
                a[2][ln] += x;
                a[3][ln] += v * v;
                a[4][ln] += v;
                a[5][ln] += x * y;
                a[6][ln] += v * y;
                a[7][ln] += y;
                a[8][ln] += y * y;
            }
        }
        self.finish(th, bb, dd, l, rows, ts, ts2, add, a, c)
    }

    /// Adds the lane sums `a` of the first `c` rows and the remaining rows `c..` scalar
    /// (in [`RowSums::add_rows_any`]'s order), then the counts.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn finish(
        &mut self,
        th: &[f64],
        bb: &[f64],
        dd: &[f64],
        l: usize,
        rows: Range<usize>,
        ts: f64,
        ts2: f64,
        add: f64,
        a: [[f64; SUM_LANES]; 9],
        c: usize,
    ) {
        let m = rows.len();
        let r = rows.start;
        let (t0, t1, t2) = taps(th, r, l, m);
        let (b0, b1, b2) = taps(bb, r, l, m);
        let (d0, d1, d2) = taps(dd, r, l, m);
        let mut s = [0.0f64; 9];
        for (o, lanes) in s.iter_mut().zip(&a) {
            *o = lanes.iter().sum();
        }
        for k in c..m {
            let y = (t2[k] - t1[k]) - (t1[k] - t0[k]);
            let v = (b2[k] - b1[k]) - (b1[k] - b0[k]);
            let x = ts2 * ((d2[k] - d1[k]) - (d1[k] - d0[k])) + add;
            for (o, t) in s
                .iter_mut()
                .zip([x * x, x * v, x, v * v, v, x * y, v * y, y, y * y])
            {
                *o += t;
            }
        }
        let (s1, s3, s4, s6) = (ts * s[1], ts * ts * s[3], ts * s[4], ts * s[6]);
        s[1] = s1;
        s[3] = s3;
        s[4] = s4;
        s[6] = s6;
        self.xx += s[0];
        self.xv += s[1];
        self.x += s[2];
        self.vv += s[3];
        self.v += s[4];
        self.xy += s[5];
        self.vy += s[6];
        self.y += s[7];
        self.yy += s[8];
        self.n += m;
    }
}

/// The linear integral filter: window `L` samples at sample period `Ts`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lif {
    window: usize,
    ts: f64,
}

impl Lif {
    /// A filter with window `window` samples (`L ≥ 1`) at sample period `ts` seconds.
    pub fn new(window: usize, ts: f64) -> Result<Self, LifError> {
        if window == 0 {
            return Err(LifError::Window);
        }
        if !(ts.is_finite() && ts > 0.0) {
            return Err(LifError::SamplePeriod(ts));
        }
        Ok(Self { window, ts })
    }

    /// The window `L`, samples.
    pub fn window(&self) -> usize {
        self.window
    }

    /// The sample period `Ts`, s.
    pub fn sample_period(&self) -> f64 {
        self.ts
    }

    /// The window span `T = L·Ts`, s.
    pub fn span(&self) -> f64 {
        self.window as f64 * self.ts
    }

    /// `Γ0 d` for `d = 1`: `T² = (L·Ts)²`, s².
    pub fn gamma0_d(&self) -> f64 {
        let t = self.span();
        t * t
    }

    /// Number of rows the filter emits over a segment of `len` samples: `len − 2L`, or 0.
    pub fn rows_in(&self, len: usize) -> usize {
        len.saturating_sub(2 * self.window)
    }

    /// Runs the filter over the samples `range` of `theta` (angle) and `current`, calling
    /// `f` with every row `k = range.start + 2L … range.end − 1`, in order. O(1) work per
    /// sample, no allocation. Panics only if `range` is out of bounds of either slice.
    pub fn for_each_row(
        &self,
        theta: &[f64],
        current: &[f64],
        range: Range<usize>,
        mut f: impl FnMut(LifRow),
    ) {
        let (a, b) = (range.start, range.end);
        assert!(
            b <= theta.len() && b <= current.len(),
            "LIF range out of bounds"
        );
        if b <= a + 2 * self.window {
            return;
        }
        let l = self.window;
        let ts = self.ts;
        let ts2 = ts * ts;
        let mut ang = AngleFilter::default();
        let mut cur = DoubleIntegral::default();
        let th0 = theta[a];
        // Warm-up: samples before `a` read as θ_a (angle) and 0 (current).
        for k in a..a + 2 * l {
            let th_l = if k >= a + l { theta[k - l] } else { th0 };
            let x_l = if k >= a + l { current[k - l] } else { 0.0 };
            ang.step(theta[k], th_l, th0);
            cur.step(current[k], x_l, 0.0);
        }
        let (th, th_l, th_2l) = (
            &theta[a + 2 * l..b],
            &theta[a + l..b - l],
            &theta[a..b - 2 * l],
        );
        let (x, x_l, x_2l) = (
            &current[a + 2 * l..b],
            &current[a + l..b - l],
            &current[a..b - 2 * l],
        );
        for j in 0..th.len() {
            let (g2, g1) = ang.step(th[j], th_l[j], th_2l[j]);
            let g0 = cur.step(x[j], x_l[j], x_2l[j]);
            f(LifRow {
                k: a + 2 * l + j,
                g2,
                g1: g1 * ts,
                g0: g0 * ts2,
            });
        }
    }

    /// Like [`Lif::for_each_row`], and also filters a second angle signal `reference`
    /// (same samples): `f` gets each row and `(Γ2 r(k), Γ1 r(k))` of the reference. The
    /// instrumental-variable solver uses it for the smoothed angle.
    pub fn for_each_row_with_reference(
        &self,
        theta: &[f64],
        current: &[f64],
        reference: &[f64],
        range: Range<usize>,
        mut f: impl FnMut(LifRow, f64, f64),
    ) {
        let (a, b) = (range.start, range.end);
        assert!(
            b <= theta.len() && b <= current.len() && b <= reference.len(),
            "LIF range out of bounds"
        );
        if b <= a + 2 * self.window {
            return;
        }
        let l = self.window;
        let ts = self.ts;
        let ts2 = ts * ts;
        let mut ang = AngleFilter::default();
        let mut rf = AngleFilter::default();
        let mut cur = DoubleIntegral::default();
        let (th0, r0) = (theta[a], reference[a]);
        for k in a..a + 2 * l {
            let late = k >= a + l;
            let th_l = if late { theta[k - l] } else { th0 };
            let r_l = if late { reference[k - l] } else { r0 };
            let x_l = if late { current[k - l] } else { 0.0 };
            ang.step(theta[k], th_l, th0);
            rf.step(reference[k], r_l, r0);
            cur.step(current[k], x_l, 0.0);
        }
        let n = b - a - 2 * l;
        let (th, th_l, th_2l) = (
            &theta[a + 2 * l..b],
            &theta[a + l..b - l],
            &theta[a..b - 2 * l],
        );
        let (r, r_l, r_2l) = (
            &reference[a + 2 * l..b],
            &reference[a + l..b - l],
            &reference[a..b - 2 * l],
        );
        let (x, x_l, x_2l) = (
            &current[a + 2 * l..b],
            &current[a + l..b - l],
            &current[a..b - 2 * l],
        );
        for j in 0..n {
            let (g2, g1) = ang.step(th[j], th_l[j], th_2l[j]);
            let (h2, h1) = rf.step(r[j], r_l[j], r_2l[j]);
            let g0 = cur.step(x[j], x_l[j], x_2l[j]);
            f(
                LifRow {
                    k: a + 2 * l + j,
                    g2,
                    g1: g1 * ts,
                    g0: g0 * ts2,
                },
                h2,
                h1 * ts,
            );
        }
    }

    /// Writes the rows of the samples `range` into `g2`, `g1`, `g0` (each of length
    /// [`Lif::rows_in`]`(range.len())`, row `j` belonging to sample `range.start + 2L + j`),
    /// using `work` as scratch (grown as needed, reused: no allocation once large enough).
    ///
    /// Same values as [`Lif::for_each_row`] (to rounding), computed in the equivalent
    /// prefix-sum form, with `Δ² f(k) = f(k) − 2f(k−L) + f(k−2L)` and the cumulative sums
    /// `Cθ`, `C1 = Σ i`, `C2 = Σ C1` from the segment's first sample:
    ///
    /// ```text
    /// Γ2 θ = Δ² θ,   Γ1 θ = Ts Δ²(Cθ − θ/2),   Γ0 i = Ts² Δ²(C2 − C1 + i/4)
    /// ```
    ///
    /// (the running sums of the module docs, telescoped). Only the cumulative sums are
    /// serial — two halves of the segment run interleaved, each from its own `2L`-sample
    /// start, which is exact because `Δ²` cancels constant and linear offsets — and the
    /// second differences vectorise. Offsets are removed first (`θ − θ_a`, `i − i_a`, and
    /// `i_a T²` added back) so that the cumulative sums stay small.
    #[allow(clippy::too_many_arguments)]
    pub fn fill_rows(
        &self,
        theta: &[f64],
        current: &[f64],
        range: Range<usize>,
        work: &mut Vec<f64>,
        g2: &mut [f64],
        g1: &mut [f64],
        g0: &mut [f64],
    ) {
        self.fill(theta, current, None, range, work, [g2, g1, g0], None);
    }

    /// Like [`Lif::fill_rows`], also writing `Γ2 r` and `Γ1 r` of a second angle signal
    /// `reference` into `h[0]`, `h[1]`.
    #[allow(clippy::too_many_arguments)]
    pub fn fill_rows_with_reference(
        &self,
        theta: &[f64],
        current: &[f64],
        reference: &[f64],
        range: Range<usize>,
        work: &mut Vec<f64>,
        g: [&mut [f64]; 3],
        h: [&mut [f64]; 2],
    ) {
        self.fill(theta, current, Some(reference), range, work, g, Some(h));
    }

    #[allow(clippy::too_many_arguments)]
    fn fill(
        &self,
        theta: &[f64],
        current: &[f64],
        reference: Option<&[f64]>,
        range: Range<usize>,
        work: &mut Vec<f64>,
        g: [&mut [f64]; 3],
        h: Option<[&mut [f64]; 2]>,
    ) {
        let (a, b) = (range.start, range.end);
        let n = self.rows_in(b.saturating_sub(a));
        let [g2, g1, g0] = g;
        assert!(
            g2.len() == n && g1.len() == n && g0.len() == n,
            "LIF output length"
        );
        assert!(
            b <= theta.len() && b <= current.len(),
            "LIF range out of bounds"
        );
        if let Some(r) = reference {
            assert!(b <= r.len(), "LIF range out of bounds");
        }
        if let Some([h2, h1]) = &h {
            assert!(h2.len() == n && h1.len() == n, "LIF output length");
        }
        if n == 0 {
            return;
        }
        let l = self.window;
        let len = b - a;
        let arrays = if reference.is_some() { 3 } else { 2 };
        // Two halves: rows [0, hr) from samples [a, a + 2L + hr), rows [hr, n) from
        // samples [a + hr, b). Work layout per half: B, D (and R) arrays of its length.
        let hr = if n >= 64 { n / 2 } else { n };
        let len_a = 2 * l + hr;
        let len_b = len - hr;
        let need = arrays * (len_a + if hr < n { len_b } else { 0 });
        if work.len() < need {
            work.resize(need, 0.0);
        }
        let (wa, wb) = work[..need].split_at_mut(arrays * len_a);
        let c = Cum::new(theta, current, reference);
        if hr < n {
            c.sums2(a, len_a, wa, a + hr, len_b, wb);
        } else {
            c.sums1(a, len_a, wa);
        }
        let (ts, ts2, t2) = (self.ts, self.ts * self.ts, self.gamma0_d());
        let mut emit = |seg: usize, seg_len: usize, w: &[f64], rows: Range<usize>| {
            let (bb, dd) = (&w[..seg_len], &w[seg_len..2 * seg_len]);
            let xa = current[seg];
            let th = &theta[seg..seg + seg_len];
            second_difference(th, l, 1.0, 0.0, &mut g2[rows.clone()]);
            second_difference(bb, l, ts, 0.0, &mut g1[rows.clone()]);
            second_difference(dd, l, ts2, xa * t2, &mut g0[rows]);
        };
        emit(a, len_a, wa, 0..hr);
        if hr < n {
            emit(a + hr, len_b, wb, hr..n);
        }
        if let (Some(r), Some([h2, h1])) = (reference, h) {
            let mut ref_rows = |seg: usize, seg_len: usize, w: &[f64], rows: Range<usize>| {
                let rr = &w[2 * seg_len..3 * seg_len];
                second_difference(&r[seg..seg + seg_len], l, 1.0, 0.0, &mut h2[rows.clone()]);
                second_difference(rr, l, ts, 0.0, &mut h1[rows]);
            };
            ref_rows(a, len_a, wa, 0..hr);
            if hr < n {
                ref_rows(a + hr, len_b, wb, hr..n);
            }
        }
    }

    /// The least-squares sums of the rows of `range`, without storing the rows: the rows
    /// (same values as [`Lif::fill_rows`], to rounding) are cut into consecutive groups —
    /// the first of `first` rows, then groups of `period` rows, the last one shorter — and
    /// `f` gets each group's [`RowSums`] in order. One fused pass: the second differences
    /// of the prefix sums feed the sums directly, so nothing is written per row. Used by
    /// the `ls` solver, whose block-sandwich standard errors need only per-block sums
    /// (`g_b = Σ_b φ y − (Σ_b φ φᵀ) x`). `first` and `period` must be ≥ 1.
    #[allow(clippy::too_many_arguments)]
    pub fn fold_row_sums(
        &self,
        theta: &[f64],
        current: &[f64],
        range: Range<usize>,
        work: &mut Vec<f64>,
        first: usize,
        period: usize,
        mut f: impl FnMut(&RowSums),
    ) {
        let (a, b) = (range.start, range.end);
        assert!(
            b <= theta.len() && b <= current.len(),
            "LIF range out of bounds"
        );
        assert!(
            first >= 1 && period >= 1,
            "LIF row groups must be non-empty"
        );
        let n = self.rows_in(b.saturating_sub(a));
        if n == 0 {
            return;
        }
        let l = self.window;
        let len = b - a;
        let hr = if n >= 64 { n / 2 } else { n };
        let len_a = 2 * l + hr;
        let len_b = len - hr;
        let need = 2 * (len_a + if hr < n { len_b } else { 0 });
        if work.len() < need {
            work.resize(need, 0.0);
        }
        let (wa, wb) = work[..need].split_at_mut(2 * len_a);
        let c = Cum::new(theta, current, None);
        if hr < n {
            c.sums2(a, len_a, wa, a + hr, len_b, wb);
        } else {
            c.sums1(a, len_a, wa);
        }
        let (ts, ts2, t2) = (self.ts, self.ts * self.ts, self.gamma0_d());
        // Half h covers rows [h0, h1) from samples starting at `seg`, work `w`.
        let halves: [(usize, usize, usize, usize, &[f64]); 2] =
            [(0, hr, a, len_a, wa), (hr, n, a + hr, len_b, wb)];
        let mut acc = RowSums::default();
        let mut cut = first.min(n);
        let mut j = 0;
        while j < n {
            let end = cut.min(n);
            // Rows [j, end) may straddle the two halves.
            for &(h0, h1, seg, seg_len, w) in &halves {
                let (r0, r1) = (j.max(h0), end.min(h1));
                if r0 >= r1 {
                    continue;
                }
                let (bb, dd) = (&w[..seg_len], &w[seg_len..2 * seg_len]);
                let th = &theta[seg..seg + seg_len];
                let add = current[seg] * t2;
                acc.add_rows(th, bb, dd, l, (r0 - h0)..(r1 - h0), ts, ts2, add);
            }
            f(&acc);
            acc = RowSums::default();
            j = end;
            cut = end + period;
        }
    }

    /// `Γ2 θ(k)` evaluated directly (reference for tests). Needs `k ≥ 2L`.
    pub fn direct_gamma2(&self, theta: &[f64], k: usize) -> f64 {
        let l = self.window;
        theta[k] - 2.0 * theta[k - l] + theta[k - 2 * l]
    }

    /// `Γ1 θ(k)`: the trapezoidal window integral of `θ_j − θ_{j−L}`, evaluated directly
    /// in O(L) (reference for tests). Needs `k ≥ 2L`.
    pub fn direct_gamma1(&self, theta: &[f64], k: usize) -> f64 {
        let l = self.window;
        self.direct_window(k, |j| theta[j] - theta[j - l])
    }

    /// `Γ0 x(k)`: the trapezoidal double (nested-window) integral, evaluated directly in
    /// O(L²) (reference for tests). Needs `k ≥ 2L`.
    pub fn direct_gamma0(&self, x: &[f64], k: usize) -> f64 {
        self.direct_window(k, |j| self.direct_window(j, |m| x[m]))
    }

    /// Trapezoidal integral of `g` over the window `k−L … k`.
    fn direct_window(&self, k: usize, g: impl Fn(usize) -> f64) -> f64 {
        let l = self.window;
        let mut s = 0.5 * (g(k - l) + g(k));
        for j in k - l + 1..k {
            s += g(j);
        }
        s * self.ts
    }
}

#[cfg(test)]
mod tests {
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
}
