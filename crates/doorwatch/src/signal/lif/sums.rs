//! Least-squares sums folded straight from the LIF rows ([`RowSums`]), with a portable
//! kernel and its AVX2 build (the same summation order, so the same bits).

use std::ops::Range;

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
pub(super) fn ch(f: &[f64], c: usize) -> &[[f64; SUM_LANES]] {
    f[..c].as_chunks::<SUM_LANES>().0
}

/// Independent partial sums per quantity of [`RowSums::add_rows`] (one 256-bit vector
/// each with AVX2). The summation order is the same with and without AVX2: the same bits
/// on every machine.
pub(super) const SUM_LANES: usize = 4;

/// The three taps `x[r..r+m]`, `x[r+L..r+L+m]`, `x[r+2L..r+2L+m]` of a second
/// difference `Δ²x(k) = x(k+2L) − 2x(k+L) + x(k)` over the rows `r..r+m`.
#[inline(always)]
pub(super) fn taps(x: &[f64], r: usize, l: usize, m: usize) -> (&[f64], &[f64], &[f64]) {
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
    pub(super) fn add_rows(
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
    pub(super) unsafe fn add_rows_avx2(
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
    pub(super) fn add_rows_any(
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
    pub(super) fn finish(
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
