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

mod period;
mod sums;

pub use period::uniform_period;
pub use sums::RowSums;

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
pub(super) fn second_difference(f: &[f64], l: usize, scale: f64, add: f64, out: &mut [f64]) {
    let m = out.len();
    let (f0, f1, f2) = (&f[..m], &f[l..l + m], &f[2 * l..2 * l + m]);
    for j in 0..m {
        out[j] = scale * ((f2[j] - f1[j]) - (f1[j] - f0[j])) + add;
    }
}

/// The cumulative sums of [`Lif::fill_rows`] over one or two segments.
pub(super) struct Cum<'a> {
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
mod tests;
