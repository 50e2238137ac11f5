//! Signature features: the order spectrum of the torque residual over the encoder angle.
//!
//! Faults of the door mechanism leave position-periodic friction: a worn roller's flat
//! spot once per roller revolution, worn nut threads once per screw revolution, rough
//! guides at short wavelengths, an obstruction as a local bump. The model
//! `Kt i = J θ'' + α θ' + β d` (eq. 4) does not contain them, so they stay in its
//! residual. For one stroke with the estimated `J, α, β` (oriented frame, see
//! DEVELOPERS.md), on the LIF rows of eq. (6) over the moving part of the stroke:
//!
//! 1. `r(k) = Γ2θ̃(k) − (b1 Γ0ĩ(k) − a1 Γ1θ̃(k) + b2 T²)`, `b1 = Kt/J`, `a1 = α/J`,
//!    `b2 = −β/J` — the residual of eq. (6). Because `Γ2 = Γ0 ∘ d²/dt²`, it equals
//!    `−Γ0[τ_extra](k)/J`: the unmodelled torque averaged by the LIF's triangular
//!    kernel (width `2L·Ts`). It is normalised to `ρ(k) = −J r(k)/(β T²)`, the averaged
//!    unmodelled torque as a fraction of the Coulomb friction `β` — unit-free and
//!    independent of `Kt`.
//! 2. `ρ` is averaged into `bins` uniform bins of the oriented angle at the centre of
//!    each row's support (`θ̃(k − L)`), empty bins interpolated; a straight line is
//!    removed; a Hann window is applied; a radix-2 FFT gives the amplitude spectrum
//!    `A_j = 4|X_j|/bins` (the amplitude of a sinusoid on bin `j`).
//! 3. Bin `j` is `j` cycles per binned angle span; multiplied by `travel/span` it is in
//!    **cycles per stroke** (per net travel of the stroke). This order axis needs no
//!    knowledge of the drive ratio, the screw lead or the encoder's shaft: a roller of
//!    circumference `c` on a leaf stroke `x` shows at `x/c` cycles per stroke whatever
//!    sits between it and the encoder.
//! 4. The features are the RMS amplitudes in `bands` log-spaced bands from `min_order`
//!    to `max_order` (default 10 half-octave bands over 2–64 cycles per stroke); a band
//!    holding no FFT bin takes the amplitude interpolated at its centre.
//!
//! The cost is O(n) per stroke plus a `bins`-point FFT; the caller's
//! [`SignatureScratch`] makes it allocation-free in the steady state.

use super::DiagnoseError;
use super::config::SignatureConfig;
use crate::dataset::Stroke;
use crate::estimate::StrokeEstimate;
use crate::signal::lif::Lif;

/// Reusable buffers of [`Signature::compute_into`].
#[derive(Debug, Clone, Default)]
pub struct SignatureScratch {
    theta: Vec<f64>,
    current: Vec<f64>,
    angle: Vec<f64>,
    rho: Vec<f64>,
    sum: Vec<f64>,
    count: Vec<u32>,
    re: Vec<f64>,
    im: Vec<f64>,
    runs: Vec<(usize, usize)>,
}

/// The order-spectrum feature extractor: a checked [`SignatureConfig`] and its FFT
/// tables.
#[derive(Debug, Clone, PartialEq)]
pub struct Signature {
    config: SignatureConfig,
    edges: Vec<f64>,
    cos: Vec<f64>,
    sin: Vec<f64>,
    window: Vec<f64>,
}

fn sig_err(message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Signature {
        message: message.into(),
    }
}

impl Signature {
    /// Checks the settings and builds the tables.
    pub fn new(config: SignatureConfig) -> Result<Self, DiagnoseError> {
        config.check()?;
        let nb = config.bins;
        let ratio = (config.max_order / config.min_order).powf(1.0 / config.bands as f64);
        let edges = (0..=config.bands)
            .map(|b| config.min_order * ratio.powi(b as i32))
            .collect();
        let tau = std::f64::consts::TAU;
        let cos = (0..nb / 2)
            .map(|k| (tau * k as f64 / nb as f64).cos())
            .collect();
        let sin = (0..nb / 2)
            .map(|k| -(tau * k as f64 / nb as f64).sin())
            .collect();
        let window = (0..nb)
            .map(|j| 0.5 - 0.5 * (tau * j as f64 / nb as f64).cos())
            .collect();
        Ok(Self {
            config,
            edges,
            cos,
            sin,
            window,
        })
    }

    /// The settings.
    pub fn config(&self) -> &SignatureConfig {
        &self.config
    }

    /// Number of bands (features per stroke).
    pub fn len(&self) -> usize {
        self.config.bands
    }

    /// Always false (at least one band).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Band edges, cycles per stroke (`bands + 1` values, ascending).
    pub fn edges(&self) -> &[f64] {
        &self.edges
    }

    /// Feature names for one stroke, e.g. `o2.0-2.8` (band edges in cycles per stroke).
    pub fn band_names(&self) -> Vec<String> {
        self.edges
            .windows(2)
            .map(|w| format!("o{:.1}-{:.1}", w[0], w[1]))
            .collect()
    }

    /// Computes the band amplitudes (fractions of `β`) of one stroke into `out`
    /// (length [`Signature::len`]), from the stroke and its estimate (estimated with
    /// torque constant `kt`).
    pub fn compute_into(
        &self,
        stroke: &Stroke,
        est: &StrokeEstimate,
        kt: f64,
        scratch: &mut SignatureScratch,
        out: &mut [f64],
    ) -> Result<(), DiagnoseError> {
        let nb = self.config.bins;
        let SignatureScratch {
            theta: dth,
            current: dcur,
            angle,
            rho,
            sum,
            count,
            re,
            im,
            runs,
        } = scratch;
        if out.len() != self.config.bands {
            return Err(sig_err(format!(
                "output has {} slots, expected {}",
                out.len(),
                self.config.bands
            )));
        }
        let d = &est.diagnostics;
        let p = &est.params;
        let n0 = stroke.angle_rad.len();
        if n0 < 8 || stroke.current_a.len() != n0 {
            return Err(sig_err("the stroke has too few samples"));
        }
        if !(p.j > 0.0 && p.beta > 0.0 && p.alpha.is_finite() && kt > 0.0) {
            return Err(sig_err(format!(
                "the estimate (J = {}, β = {}) does not allow a residual normalised by β",
                p.j, p.beta
            )));
        }
        // Block means of `dec` samples (the LIF keeps its time span).
        let ts0 = d.sample_period_s;
        let dec = if self.config.resample_s > 0.0 {
            ((self.config.resample_s / ts0).round() as usize).clamp(1, n0 / 8)
        } else {
            1
        };
        let (theta, current): (&[f64], &[f64]) = if dec > 1 {
            let f = 1.0 / dec as f64;
            dth.clear();
            dcur.clear();
            for (a, i) in stroke
                .angle_rad
                .chunks_exact(dec)
                .zip(stroke.current_a.chunks_exact(dec))
            {
                dth.push(a.iter().sum::<f64>() * f);
                dcur.push(i.iter().sum::<f64>() * f);
            }
            (dth, dcur)
        } else {
            (&stroke.angle_rad, &stroke.current_a)
        };
        let ts = ts0 * dec as f64;
        let lw = ((d.lif_window as f64 / dec as f64).round() as usize).max(2);
        let lif = Lif::new(lw, ts).map_err(|e| sig_err(format!("LIF: {e}")))?;
        let l = lif.window();
        let s = d.orientation;
        motion_runs(theta, s, ts, d.peak_speed, 2 * l + 8, runs);
        let t2 = lif.gamma0_d();
        let (jj, al, be) = (p.j, p.alpha, p.beta);
        let scale = 1.0 / (be * t2);
        angle.clear();
        rho.clear();
        // The angle range is tracked here (plain comparisons: `f64::min`'s NaN handling
        // made a separate pass cost as much as the residual itself).
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for &(a, b) in runs.iter() {
            lif.for_each_row(theta, current, a..b, |row| {
                // Oriented frame: θ̃ = sθ, ĩ = s i (the LIF is linear).
                let r = s * (jj * row.g2 - kt * row.g0 + al * row.g1) * scale + 1.0;
                let th = s * theta[row.k - l];
                if th < lo {
                    lo = th;
                }
                if th > hi {
                    hi = th;
                }
                angle.push(th);
                rho.push(r);
            });
        }
        if rho.len() < 2 * nb.min(64) {
            return Err(sig_err(format!(
                "{} residual rows over the moving part of the stroke, at least {} needed",
                rho.len(),
                2 * nb.min(64)
            )));
        }
        let span = hi - lo;
        let travel = (stroke.angle_rad[n0 - 1] - stroke.angle_rad[0]).abs();
        if !(span > 0.0 && travel > 0.0 && span.is_finite()) {
            return Err(sig_err("the moving part of the stroke spans no angle"));
        }
        // Bin averages over the angle.
        sum.clear();
        sum.resize(nb, 0.0);
        count.clear();
        count.resize(nb, 0);
        let k = nb as f64 / span;
        for (&a, &r) in angle.iter().zip(rho.iter()) {
            let b = (((a - lo) * k) as usize).min(nb - 1);
            sum[b] += r;
            count[b] += 1;
        }
        fill_bins(sum, count)?;
        // Remove the least-squares line over the bin index.
        let y = &mut *sum;
        let m = nb as f64;
        let xm = (m - 1.0) / 2.0;
        let ym = y.iter().sum::<f64>() / m;
        let (mut sxy, mut sxx) = (0.0, 0.0);
        for (j, v) in y.iter().enumerate() {
            let dx = j as f64 - xm;
            sxy += dx * (v - ym);
            sxx += dx * dx;
        }
        let slope = sxy / sxx;
        re.clear();
        im.clear();
        for (j, v) in y.iter().enumerate() {
            let detrended = v - ym - slope * (j as f64 - xm);
            re.push(detrended * self.window[j]);
            im.push(0.0);
        }
        fft_in_place(re, im, &self.cos, &self.sin);
        // Amplitudes of bins 1 … nb/2 − 1, at order q_j = j · travel / span.
        let per_bin = travel / span;
        let amp = |j: usize| 4.0 * re[j].hypot(im[j]) / m;
        let jmax = nb / 2 - 1;
        for (b, o) in out.iter_mut().enumerate() {
            let (e0, e1) = (self.edges[b], self.edges[b + 1]);
            let j0 = ((e0 / per_bin).ceil() as usize).max(1);
            let j1 = (e1 / per_bin).ceil() as usize; // exclusive
            let (mut ss, mut cnt) = (0.0, 0usize);
            for j in j0..j1.min(jmax + 1) {
                let a = amp(j);
                ss += a * a;
                cnt += 1;
            }
            *o = if cnt > 0 {
                (ss / cnt as f64).sqrt()
            } else {
                // No bin inside the band: interpolate the amplitude at its centre.
                let c = (e0 * e1).sqrt() / per_bin;
                let j = (c.floor() as usize).clamp(1, jmax);
                let j2 = (j + 1).min(jmax);
                let f = (c - j as f64).clamp(0.0, 1.0);
                amp(j) * (1.0 - f) + amp(j2) * f
            };
            if !o.is_finite() {
                return Err(sig_err("the residual spectrum is not finite"));
            }
        }
        Ok(())
    }
}

/// The runs of samples `[a, b)` (at least `min_len` long) where the door moves in its
/// net direction `s` faster than 10 % of the estimator's peak speed (centred difference
/// over 10 ms) and lies more than 3 % of the travel away from both ends.
fn motion_runs(
    theta: &[f64],
    s: f64,
    ts: f64,
    peak: f64,
    min_len: usize,
    out: &mut Vec<(usize, usize)>,
) {
    out.clear();
    let n = theta.len();
    let m = ((0.005 / ts).round() as usize).max(1);
    if n < 2 * m + 2 {
        return;
    }
    let (mut tmin, mut tmax) = (f64::INFINITY, f64::NEG_INFINITY);
    for &t in theta {
        let v = s * t;
        if v < tmin {
            tmin = v;
        }
        if v > tmax {
            tmax = v;
        }
    }
    let ez = 0.03 * (tmax - tmin);
    let thr = 0.1 * peak * 2.0 * m as f64 * ts;
    let mut start: Option<usize> = None;
    for k in m..n - m {
        let th = s * theta[k];
        let ok = s * (theta[k + m] - theta[k - m]) > thr && th > tmin + ez && th < tmax - ez;
        match (ok, start) {
            (true, None) => start = Some(k),
            (false, Some(a)) => {
                if k - a >= min_len {
                    out.push((a, k));
                }
                start = None;
            }
            _ => {}
        }
    }
    if let Some(a) = start
        && n - m - a >= min_len
    {
        out.push((a, n - m));
    }
}

/// Replaces the empty bins (count 0) by linear interpolation between the nearest
/// filled neighbours (the nearest one at the ends) and turns sums into means.
fn fill_bins(sum: &mut [f64], count: &[u32]) -> Result<(), DiagnoseError> {
    let nb = sum.len();
    let mut prev: Option<usize> = None;
    for j in 0..nb {
        if count[j] == 0 {
            continue;
        }
        sum[j] /= count[j] as f64;
        match prev {
            None => {
                for v in sum.iter_mut().take(j) {
                    *v = f64::NAN;
                }
            }
            Some(p) if j > p + 1 => {
                let (a, b) = (sum[p], sum[j]);
                for (i, v) in sum.iter_mut().enumerate().take(j).skip(p + 1) {
                    let f = (i - p) as f64 / (j - p) as f64;
                    *v = a + (b - a) * f;
                }
            }
            _ => {}
        }
        prev = Some(j);
    }
    let Some(last) = prev else {
        return Err(sig_err("no residual samples fell in the angle bins"));
    };
    let first = count.iter().position(|&c| c > 0).unwrap_or(0);
    let (fv, lv) = (sum[first], sum[last]);
    for v in sum.iter_mut().take(first) {
        *v = fv;
    }
    for v in sum.iter_mut().skip(last + 1) {
        *v = lv;
    }
    Ok(())
}

/// In-place iterative radix-2 FFT (`re.len()` a power of two), `X_k = Σ x_j e^{−2πijk/n}`,
/// with the twiddles `cos`, `sin` (`−sin`) of `2πk/n`, `k < n/2`.
fn fft_in_place(re: &mut [f64], im: &mut [f64], cos: &[f64], sin: &[f64]) {
    let n = re.len();
    let bits = n.trailing_zeros();
    for i in 0..n {
        let j = i.reverse_bits() >> (usize::BITS - bits);
        if j > i {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let half = len / 2;
        let step = n / len;
        for start in (0..n).step_by(len) {
            for k in 0..half {
                let (wr, wi) = (cos[k * step], sin[k * step]);
                let (a, b) = (start + k, start + k + half);
                let tr = re[b] * wr - im[b] * wi;
                let ti = re[b] * wi + im[b] * wr;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
            }
        }
        len *= 2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_matches_a_direct_dft() {
        let n = 64;
        let sig = Signature::new(SignatureConfig {
            bins: n,
            max_order: 30.0,
            ..SignatureConfig::default()
        })
        .unwrap();
        let x: Vec<f64> = (0..n)
            .map(|j| (0.3 * j as f64).sin() + 0.1 * (j as f64).powf(1.3).cos())
            .collect();
        let (mut re, mut im) = (x.clone(), vec![0.0; n]);
        fft_in_place(&mut re, &mut im, &sig.cos, &sig.sin);
        for k in 0..n {
            let (mut dr, mut di) = (0.0, 0.0);
            for (j, v) in x.iter().enumerate() {
                let a = -std::f64::consts::TAU * (j * k) as f64 / n as f64;
                dr += v * a.cos();
                di += v * a.sin();
            }
            assert!(
                (re[k] - dr).abs() < 1e-10 && (im[k] - di).abs() < 1e-10,
                "bin {k}"
            );
        }
    }

    #[test]
    fn empty_bins_are_interpolated() {
        let mut s = vec![0.0, 2.0, 0.0, 0.0, 8.0, 0.0];
        let c = [0, 1, 0, 0, 2, 0];
        fill_bins(&mut s, &c).unwrap();
        let want = [2.0, 2.0, 8.0 / 3.0, 10.0 / 3.0, 4.0, 4.0];
        for (a, b) in s.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{s:?}");
        }
        assert!(fill_bins(&mut [0.0; 3], &[0, 0, 0]).is_err());
    }
}
