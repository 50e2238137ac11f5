//! Power-change-rate angle features: the rough-set condition attributes `A0 … A(D−1)`
//! of one stroke (paper section 4, steps 1–4; eqs. 3 and 18).
//!
//! For a stroke with time `t`, motor current `i` and encoder angle `θ`:
//!
//! 1. **Orientation** (DEVELOPERS.md): `s = sign(θ_end − θ_start)`, `θ̃ = s θ`, `ĩ = s i`.
//!    The power below is a product of two oriented signals, so it does not depend on
//!    `s`; orienting keeps every stage on the same convention. A stroke without net
//!    motion is an error.
//! 2. **Speed** `ω = θ̃'` and its derivative `ω'` from a *local quadratic least-squares
//!    fit* of the angle over a sliding window of half-width `speed_window_s` (at least 2
//!    samples each side; one-sided at the ends). The angle comes from a quantizing
//!    encoder: differentiating an interpolating spline of it (twice, for `ω'`) turns
//!    quantization steps into spikes, while the windowed fit averages them (a
//!    Savitzky–Golay differentiator on the real sample times).
//! 3. **Current derivatives** `i'`, `i''` from a natural cubic spline through the current
//!    samples ([`crate::signal::spline`], the paper's step 2), optionally after smoothing
//!    the current with the same local quadratic fit (`current_window_s`, 0 = raw).
//! 4. **Power** (eq. 3, third line) `P'(t) = La ĩ ĩ' + Ke ω ĩ`, and its **rate** (eq. 18)
//!    `dP'/dt = La (ĩ'² + ĩ ĩ'') + Ke (ω' ĩ + ω ĩ')`. The printed eq. (18) drops the
//!    `Ke ω' ĩ` term (and writes `Ke ω di/dt` only); [`RateForm::Paper`] keeps that
//!    variant, the default [`RateForm::Full`] is the exact derivative.
//! 5. **Normalisation** (as the paper's Figs. 7–8): over the chosen part of the stroke
//!    (`segment`, fractions of its duration), time and power are mapped to `[0, 1]`:
//!    `τ = (t − t_a)/(t_b − t_a)`, `p = (P' − min P')/(max P' − min P')`, so the slope is
//!    `dp/dτ = (dP'/dt) (t_b − t_a)/(max P' − min P')` and the angles below do not depend
//!    on units, `Ke`, or the stroke duration. With `normalise = false` the raw rate in
//!    W/s is used (the paper taken literally; unit-dependent). A stroke whose power is
//!    constant over the segment cannot be normalised: error.
//! 6. **Angles** `φ_k = arctan |dp/dτ|` per sample, in `[0, π/2)`, histogrammed into `D`
//!    equal bins of width `π/(2D)` (`D` = "discrete degree", default 10); attribute `A_b`
//!    is the share of the segment's samples in bin `b` (the shares sum to 1).
//!
//! Only the ratio `La/Ke` matters after normalisation. The dataset does not record
//! `La`; the default `inductance_h = 0` uses `P' = Ke ω i`, which is exact when the
//! inductive term is negligible (it is, for door motors, by two orders of magnitude at
//! steady speed). Set `inductance_h` together with `torque_constant` to include it.
//!
//! **Defaults measured.** On the simulator (`doorwatch simulate -n 120 --profiles 3
//! --seed 11 --severity 0.3..0.7`, 1 ms sampling, 1024-line encoder, 0.02 A current
//! noise), leave-one-out nearest-centroid accuracy of the three classes from the
//! opening-stroke features was 0.72–0.75 with the raw current (the paper's interpolating
//! spline, any speed window 0.005–0.05 s), 0.85–0.89 with 0.005 s of current
//! smoothing, and 0.93–0.975 with 0.02 s; closing strokes 0.75–0.79 raw, 0.91–0.95 at
//! 0.02 s. The speed window mattered little (0.005–0.05 s); 0.02 s is kept. The script
//! is `bench/roughset/feature_windows.py`.
//!
//! Per-stroke work does not allocate once a [`FeatureScratch`] has grown to the stroke
//! length.

use super::IdentifyError;
use crate::dataset::Stroke;
use crate::signal::spline::NaturalCubicSpline;
use serde::{Deserialize, Serialize};

/// Which form of eq. (18) to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum RateForm {
    /// The exact derivative of eq. (3): `La (i'² + i i'') + Ke (ω' i + ω i')`.
    #[default]
    Full,
    /// The paper's printed eq. (18): `La (i'' i + i'²) + Ke ω i'`.
    Paper,
}

/// Settings of the power-change-rate features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PowerRateConfig {
    /// Armature inductance `La`, H (with `torque_constant` in the same per-unit system).
    /// Default 0 (inductive term left out; see the module docs).
    pub inductance_h: f64,
    /// Torque / back-EMF constant `Ke` (= the pipeline's `Kt`), N m/A. Default 1.0.
    pub torque_constant: f64,
    /// Discrete degree `D`: number of angle bins and attributes. Default 10 (the
    /// paper's best value); 1 … 64.
    pub discrete_degree: usize,
    /// The part of the stroke used, as fractions `[start, end]` of its duration.
    /// Default `[0, 1]` (the whole stroke).
    pub segment: [f64; 2],
    /// Half-width of the local quadratic fit giving `ω`, `ω'` from the angle, s.
    /// Default 0.02 s (never fewer than 2 samples each side).
    pub speed_window_s: f64,
    /// Half-width of the local quadratic smoothing of the current before the spline, s;
    /// 0 = spline through the raw samples (the paper). Default 0.02 s (see the module
    /// docs for the measurement).
    pub current_window_s: f64,
    /// Normalise time and power to `[0, 1]` before taking angles. Default `true`.
    pub normalise: bool,
    /// Form of eq. (18). Default `full`.
    pub rate: RateForm,
}

impl Default for PowerRateConfig {
    fn default() -> Self {
        Self {
            inductance_h: 0.0,
            torque_constant: 1.0,
            discrete_degree: 10,
            segment: [0.0, 1.0],
            speed_window_s: 0.02,
            current_window_s: 0.02,
            normalise: true,
            rate: RateForm::Full,
        }
    }
}

/// Minimum number of samples in the used segment.
pub const MIN_SEGMENT_SAMPLES: usize = 8;

impl PowerRateConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), IdentifyError> {
        if !(self.inductance_h.is_finite() && self.inductance_h >= 0.0) {
            return Err(IdentifyError::config(
                "inductance_h",
                format!("{} must be a finite number ≥ 0", self.inductance_h),
            ));
        }
        if !(self.torque_constant.is_finite() && self.torque_constant > 0.0) {
            return Err(IdentifyError::config(
                "torque_constant",
                format!("{} must be a finite number > 0", self.torque_constant),
            ));
        }
        if !(1..=64).contains(&self.discrete_degree) {
            return Err(IdentifyError::config(
                "discrete_degree",
                format!("{} must be between 1 and 64", self.discrete_degree),
            ));
        }
        let [a, b] = self.segment;
        if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b && b <= 1.0) {
            return Err(IdentifyError::config(
                "segment",
                format!("[{a}, {b}] must satisfy 0 ≤ start < end ≤ 1"),
            ));
        }
        if !(self.speed_window_s.is_finite() && self.speed_window_s >= 0.0) {
            return Err(IdentifyError::config(
                "speed_window_s",
                "must be a finite number ≥ 0",
            ));
        }
        if !(self.current_window_s.is_finite() && self.current_window_s >= 0.0) {
            return Err(IdentifyError::config(
                "current_window_s",
                "must be a finite number ≥ 0",
            ));
        }
        Ok(())
    }

    /// Attribute names `A0 … A(D−1)`.
    pub fn attribute_names(&self) -> Vec<String> {
        (0..self.discrete_degree).map(|b| format!("A{b}")).collect()
    }
}

/// Reusable buffers for [`PowerRate::compute_into`].
#[derive(Debug, Clone, Default)]
pub struct FeatureScratch {
    spline: NaturalCubicSpline,
    current: Vec<f64>,
    omega: Vec<f64>,
    domega: Vec<f64>,
    di: Vec<f64>,
    power: Vec<f64>,
    rate: Vec<f64>,
    segment: (usize, usize),
    factor: f64,
}

impl FeatureScratch {
    /// Sample indices `[start, end)` of the segment used by the last stroke.
    pub fn segment(&self) -> std::ops::Range<usize> {
        self.segment.0..self.segment.1
    }
    /// Power rate `dP'/dt` (eq. 18) of the last stroke over its segment, W/s.
    pub fn rate(&self) -> &[f64] {
        &self.rate[self.segment.0..self.segment.1]
    }
    /// Power `P'` (eq. 3) of the last stroke over its segment, W.
    pub fn power(&self) -> &[f64] {
        &self.power[self.segment.0..self.segment.1]
    }
    /// The factor turning the rate into the normalised slope `dp/dτ` (1 without
    /// normalisation).
    pub fn normalisation(&self) -> f64 {
        self.factor
    }
}

/// What else was learned while computing one stroke's features.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StrokeSummary {
    /// Samples in the used segment (the histogram's total).
    pub samples: usize,
    /// Smallest power `P'` in the segment, W (per unit `Ke`).
    pub power_min: f64,
    /// Largest power `P'` in the segment.
    pub power_max: f64,
    /// Duration of the segment, s.
    pub duration_s: f64,
}

/// One stroke's features.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrokeFeatures {
    /// `A0 … A(D−1)`: shares of samples per angle bin.
    pub attributes: Vec<f64>,
    /// Side information.
    pub summary: StrokeSummary,
}

/// The feature extractor: a checked [`PowerRateConfig`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PowerRate {
    config: PowerRateConfig,
}

fn stroke_err(message: impl Into<String>) -> IdentifyError {
    IdentifyError::Stroke {
        message: message.into(),
    }
}

/// Local quadratic least-squares fit of `y` around every sample `k` of `range`: writes
/// the fitted value, slope and second derivative (any output may be skipped).
fn local_quadratic(
    t: &[f64],
    y: &[f64],
    half: usize,
    range: std::ops::Range<usize>,
    mut value: Option<&mut [f64]>,
    mut slope: Option<&mut [f64]>,
    mut curv: Option<&mut [f64]>,
) -> Result<(), IdentifyError> {
    let n = t.len();
    let width = (2 * half + 1).min(n);
    for k in range {
        // Window of `width` samples centred on k, shifted inside [0, n).
        let lo = k.saturating_sub(half).min(n - width);
        let hi = lo + width;
        let scale = (t[hi - 1] - t[lo]).max(f64::MIN_POSITIVE);
        let (mut s0, mut s1, mut s2, mut s3, mut s4) = (0.0, 0.0, 0.0, 0.0, 0.0);
        let (mut r0, mut r1, mut r2) = (0.0, 0.0, 0.0);
        for j in lo..hi {
            let u = (t[j] - t[k]) / scale;
            let u2 = u * u;
            s0 += 1.0;
            s1 += u;
            s2 += u2;
            s3 += u2 * u;
            s4 += u2 * u2;
            r0 += y[j];
            r1 += y[j] * u;
            r2 += y[j] * u2;
        }
        // Solve [[s0 s1 s2][s1 s2 s3][s2 s3 s4]] c = r by Cramer's rule.
        let det = s0 * (s2 * s4 - s3 * s3) - s1 * (s1 * s4 - s3 * s2) + s2 * (s1 * s3 - s2 * s2);
        if det.is_nan() || det.abs() <= 1e-12 * s0 * s0 * s0 {
            return Err(stroke_err(format!(
                "sample {k}: the local fit window of {width} samples is degenerate"
            )));
        }
        let c0 =
            (r0 * (s2 * s4 - s3 * s3) - s1 * (r1 * s4 - s3 * r2) + s2 * (r1 * s3 - s2 * r2)) / det;
        let c1 =
            (s0 * (r1 * s4 - r2 * s3) - r0 * (s1 * s4 - s3 * s2) + s2 * (s1 * r2 - r1 * s2)) / det;
        let c2 =
            (s0 * (s2 * r2 - s3 * r1) - s1 * (s1 * r2 - s2 * r1) + r0 * (s1 * s3 - s2 * s2)) / det;
        if let Some(v) = value.as_deref_mut() {
            v[k] = c0;
        }
        if let Some(v) = slope.as_deref_mut() {
            v[k] = c1 / scale;
        }
        if let Some(v) = curv.as_deref_mut() {
            v[k] = 2.0 * c2 / (scale * scale);
        }
    }
    Ok(())
}

impl PowerRate {
    /// Checks the configuration.
    pub fn new(config: PowerRateConfig) -> Result<Self, IdentifyError> {
        config.check()?;
        Ok(Self { config })
    }

    /// The configuration.
    pub fn config(&self) -> &PowerRateConfig {
        &self.config
    }

    /// Number of attributes `D`.
    pub fn len(&self) -> usize {
        self.config.discrete_degree
    }

    /// Always false (`D ≥ 1`).
    pub fn is_empty(&self) -> bool {
        false
    }

    /// Computes the features of one stroke (allocating convenience form).
    pub fn compute(&self, stroke: &Stroke) -> Result<StrokeFeatures, IdentifyError> {
        let mut scratch = FeatureScratch::default();
        let mut out = vec![0.0; self.config.discrete_degree];
        let summary = self.compute_into(stroke, &mut scratch, &mut out)?;
        Ok(StrokeFeatures {
            attributes: out,
            summary,
        })
    }

    /// Computes the features of one stroke into `out` (length `D`), reusing `scratch`.
    pub fn compute_into(
        &self,
        stroke: &Stroke,
        scratch: &mut FeatureScratch,
        out: &mut [f64],
    ) -> Result<StrokeSummary, IdentifyError> {
        let c = &self.config;
        let d = c.discrete_degree;
        if out.len() != d {
            return Err(stroke_err(format!(
                "output has {} slots, expected D = {d}",
                out.len()
            )));
        }
        stroke.validate(MIN_SEGMENT_SAMPLES).map_err(stroke_err)?;
        let t = &stroke.time_s;
        let n = t.len();
        let (t0, t1) = (t[0], t[n - 1]);
        let net = stroke.angle_rad[n - 1] - stroke.angle_rad[0];
        if net == 0.0 {
            return Err(stroke_err("no net motion (the angle ends where it starts)"));
        }
        let s = net.signum();
        let dt = (t1 - t0) / (n - 1) as f64;
        // Segment [ta, tb] of the stroke.
        let ta = t0 + c.segment[0] * (t1 - t0);
        let tb = t0 + c.segment[1] * (t1 - t0);
        let k0 = t.partition_point(|&v| v < ta);
        let k1 = t.partition_point(|&v| v <= tb);
        if k1 <= k0 || k1 - k0 < MIN_SEGMENT_SAMPLES {
            return Err(stroke_err(format!(
                "{} samples in the segment [{:.3}, {:.3}] s, at least {MIN_SEGMENT_SAMPLES} needed",
                k1.saturating_sub(k0),
                ta - t0,
                tb - t0
            )));
        }
        let half_of = |w: f64| ((w / dt).round() as usize).max(2);
        let sc = scratch;
        for v in [
            &mut sc.current,
            &mut sc.omega,
            &mut sc.domega,
            &mut sc.di,
            &mut sc.power,
            &mut sc.rate,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
        sc.segment = (0, 0);
        sc.factor = 1.0;
        // Oriented current, optionally smoothed.
        if c.current_window_s > 0.0 {
            for (o, &i) in sc.omega.iter_mut().zip(&stroke.current_a) {
                *o = s * i; // temporary: oriented raw current
            }
            local_quadratic(
                t,
                &sc.omega,
                half_of(c.current_window_s),
                0..n,
                Some(&mut sc.current),
                None,
                None,
            )?;
        } else {
            for (o, &i) in sc.current.iter_mut().zip(&stroke.current_a) {
                *o = s * i;
            }
        }
        // Oriented angle → ω, ω' (temporarily keep θ̃ in `power`).
        for (o, &a) in sc.power.iter_mut().zip(&stroke.angle_rad) {
            *o = s * a;
        }
        local_quadratic(
            t,
            &sc.power,
            half_of(c.speed_window_s),
            k0..k1,
            None,
            Some(&mut sc.omega),
            Some(&mut sc.domega),
        )?;
        // Current spline → i', i''.
        sc.spline
            .refit(t, &sc.current)
            .map_err(|e| stroke_err(format!("current spline: {e}")))?;
        sc.spline.knot_first_derivatives(&mut sc.di);
        let d2 = sc.spline.knot_second_derivatives();
        let (la, ke) = (c.inductance_h, c.torque_constant);
        let mut pmin = f64::INFINITY;
        let mut pmax = f64::NEG_INFINITY;
        #[allow(clippy::needless_range_loop)] // six parallel arrays
        for k in k0..k1 {
            let (i, i1, i2) = (sc.current[k], sc.di[k], d2[k]);
            let (w, w1) = (sc.omega[k], sc.domega[k]);
            let p = la * i * i1 + ke * w * i;
            let r = match c.rate {
                RateForm::Full => la * (i1 * i1 + i * i2) + ke * (w1 * i + w * i1),
                RateForm::Paper => la * (i2 * i + i1 * i1) + ke * w * i1,
            };
            if !(p.is_finite() && r.is_finite()) {
                return Err(stroke_err(format!(
                    "sample {k}: power or its rate is not finite"
                )));
            }
            sc.power[k] = p;
            sc.rate[k] = r;
            pmin = pmin.min(p);
            pmax = pmax.max(p);
        }
        let duration = t[k1 - 1] - t[k0];
        let factor = if c.normalise {
            let range = pmax - pmin;
            if !(range > 1e-12 * pmax.abs().max(pmin.abs()) && range > 0.0) {
                return Err(stroke_err(format!(
                    "power is constant over the segment ({pmin}), it cannot be normalised"
                )));
            }
            duration / range
        } else {
            1.0
        };
        sc.segment = (k0, k1);
        sc.factor = factor;
        out.iter_mut().for_each(|o| *o = 0.0);
        let width = std::f64::consts::FRAC_PI_2 / d as f64;
        for k in k0..k1 {
            let phi = (sc.rate[k] * factor).abs().atan();
            let b = ((phi / width) as usize).min(d - 1);
            out[b] += 1.0;
        }
        let total = (k1 - k0) as f64;
        out.iter_mut().for_each(|o| *o /= total);
        Ok(StrokeSummary {
            samples: k1 - k0,
            power_min: pmin,
            power_max: pmax,
            duration_s: duration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stroke(n: usize, f: impl Fn(f64) -> (f64, f64)) -> Stroke {
        let time_s: Vec<f64> = (0..n).map(|k| k as f64 * 0.004).collect();
        let (current_a, angle_rad): (Vec<f64>, Vec<f64>) = time_s.iter().map(|&t| f(t)).unzip();
        Stroke {
            voltage_v: vec![0.0; n],
            time_s,
            current_a,
            angle_rad,
        }
    }

    #[test]
    fn local_quadratic_is_exact_on_quadratics() {
        let t: Vec<f64> = (0..40)
            .map(|k| 0.01 * k as f64 + 0.001 * (k % 3) as f64)
            .collect();
        let y: Vec<f64> = t.iter().map(|&x| 1.0 - 2.0 * x + 3.0 * x * x).collect();
        let (mut v, mut s, mut c) = (vec![0.0; 40], vec![0.0; 40], vec![0.0; 40]);
        local_quadratic(&t, &y, 3, 0..40, Some(&mut v), Some(&mut s), Some(&mut c)).unwrap();
        for k in 0..40 {
            assert!((v[k] - y[k]).abs() < 1e-10);
            assert!((s[k] - (-2.0 + 6.0 * t[k])).abs() < 1e-8, "{k} {}", s[k]);
            assert!((c[k] - 6.0).abs() < 1e-6);
        }
    }

    #[test]
    fn shares_sum_to_one_and_orientation_does_not_matter() {
        let pr = PowerRate::new(PowerRateConfig::default()).unwrap();
        let f = |t: f64| (1.0 + (3.0 * t).sin() * 0.3, 10.0 * t * t + t);
        let a = pr.compute(&stroke(500, f)).unwrap();
        assert!((a.attributes.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        let b = pr
            .compute(&stroke(500, |t| {
                let (i, th) = f(t);
                (-i, 5.0 - th)
            }))
            .unwrap();
        assert_eq!(a.attributes, b.attributes);
        // Units do not matter: scaling current by 7 and Ke by 3 leaves the angles.
        let pr3 = PowerRate::new(PowerRateConfig {
            torque_constant: 3.0,
            ..Default::default()
        })
        .unwrap();
        let c = pr3
            .compute(&stroke(500, |t| {
                let (i, th) = f(t);
                (7.0 * i, th)
            }))
            .unwrap();
        for (x, y) in a.attributes.iter().zip(&c.attributes) {
            assert!((x - y).abs() < 1e-12);
        }
    }

    #[test]
    fn odd_strokes_are_typed_errors() {
        let pr = PowerRate::new(PowerRateConfig::default()).unwrap();
        assert!(pr.compute(&stroke(5, |t| (1.0, t))).is_err());
        assert!(pr.compute(&stroke(100, |_| (1.0, 2.0))).is_err());
        // Constant power: constant current at constant speed.
        assert!(pr.compute(&stroke(100, |t| (1.0, t))).is_err());
        let mut s = stroke(100, |t| (t, t * t));
        s.current_a[50] = f64::NAN;
        assert!(pr.compute(&s).is_err());
        let bad = PowerRateConfig {
            segment: [0.5, 0.5],
            ..Default::default()
        };
        assert!(bad.check().is_err());
        assert!(
            PowerRateConfig {
                discrete_degree: 0,
                ..Default::default()
            }
            .check()
            .is_err()
        );
    }
}
