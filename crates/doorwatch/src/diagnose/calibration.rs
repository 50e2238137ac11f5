//! Fleet calibration: what a fleet's history teaches the model about doors in general —
//! how the parameters move with the ambient temperature, how much healthy doors differ
//! from each other, and how much one healthy door varies from operation to operation.
//!
//! The unit of every quantity here is the **log ratio** `z = ln(x / x_ref)` of an
//! operation's six parameters `x` (Table 2 order) to the model's healthy reference at the
//! operation's open/close setting. Log ratios make multiplicative door factors and
//! temperature factors additive, and `exp(z) − 1` is the relative offset of Table 2.
//!
//! # The fit ([`fit_calibration`])
//!
//! Input: per door, its commissioning operations (the first operations of its history,
//! taken as healthy) with their ambient temperature when known.
//!
//! 1. **Temperature** (when at least [`MIN_TEMPERATURE_OPERATIONS`] operations of at
//!    least two doors carry `ambient_c`): the pooled *within-door* least-squares slope of
//!    each log ratio on temperature, `c_k = Σ_d Σ_i (T_i − T̄_d)(z_ik − z̄_dk) / Σ_d Σ_i
//!    (T_i − T̄_d)²`. Demeaning per door keeps the door-to-door spread out of the slope
//!    (a cold-running door is not evidence of a temperature effect). The standard error
//!    is `s_k / √(Σ (T − T̄_d)²)`, `s_k` the residual standard deviation with
//!    `N − doors − 1` degrees of freedom. One pass of outlier rejection (|residual| >
//!    4 s_k in any parameter) then a refit. Compensation subtracts `c (T − T0)`, `T0` =
//!    [`REFERENCE_TEMPERATURE_C`].
//! 2. **Between doors**: the door means of the compensated log ratios give a mean `m_B`
//!    and a covariance `Σ_B` (shrunk half-way towards its diagonal, which keeps it
//!    invertible with few doors). A door whose mean lies, in some parameter, further
//!    from the other doors' mean than [`between_quantile`] (Student's t, Bonferroni over
//!    the six, significance 10⁻⁵) of their spread is left out (a door already faulty at
//!    commissioning) and reported.
//! 3. **Within a door**: the door-relative offsets `u = exp(z − z̄_d) − 1` of the kept
//!    doors (each door's own mean removed, variance corrected by `n/(n−1)`) give the
//!    within-door covariance `Σ_W` and a PCA model fitted with the door model's PCA
//!    settings — the detector of the monitoring phase.
//!
//! The calibration is part of the door-model file (format version 2).

use super::DiagnoseError;
use super::OperationParams;
use crate::detect::{Components, DetectError, PcaConfig, PcaModel};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// The temperature the compensated parameters refer to, °C.
pub const REFERENCE_TEMPERATURE_C: f64 = 20.0;
/// Fewest operations with `ambient_c` for a temperature fit.
pub const MIN_TEMPERATURE_OPERATIONS: usize = 12;
/// Shrinkage of the between-door covariance towards its diagonal.
const BETWEEN_SHRINK: f64 = 0.5;
/// Significance of the test that leaves a door out of the calibration.
const EXCLUDE_ALPHA: f64 = 1e-5;

/// The bound of `max_k |v_k| / s_k` for a door (or an operation) among `doors` doors
/// whose spread `s_k` is estimated from those doors: Student's t with `doors − 1`
/// degrees of freedom, two-sided, Bonferroni over the six parameters, significance
/// `alpha`. With few doors the bound is wide, as it must be: the spread itself is
/// uncertain, and a tight bound would refuse healthy doors far from the others.
///
/// From [`NORMAL_DOF`] degrees of freedom on (and for "no calibration", `doors =
/// usize::MAX`) the normal quantile is used: it differs from Student's by less than
/// 1e-4 there, and the t quantile's numerical inversion gets slow without bound as the
/// degrees of freedom grow.
pub fn between_quantile(doors: usize, alpha: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, Normal, StudentsT};
    let p = 1.0 - alpha / 12.0;
    let dof = doors.saturating_sub(1).max(1) as f64;
    if dof >= NORMAL_DOF {
        return Normal::standard().inverse_cdf(p);
    }
    StudentsT::new(0.0, 1.0, dof).map_or(f64::INFINITY, |t| t.inverse_cdf(p))
}

/// Degrees of freedom from which [`between_quantile`] is the normal quantile.
pub const NORMAL_DOF: f64 = 1e5;

type M6 = SMatrix<f64, 6, 6>;
type V6 = SVector<f64, 6>;

/// How the six parameters move with the ambient temperature (fleet-level).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TemperatureModel {
    /// The temperature compensated parameters refer to, °C.
    pub t0_c: f64,
    /// `d ln x / dT` per parameter, 1/°C (Table 2 order).
    pub coef: [f64; 6],
    /// Standard errors of `coef`, 1/°C.
    pub se: [f64; 6],
    /// Operations the fit used (after outlier rejection).
    pub operations: usize,
    /// Doors the fit used.
    pub doors: usize,
    /// Temperature range of the data, °C.
    pub range_c: [f64; 2],
}

impl TemperatureModel {
    /// The log shift to subtract from `z` at temperature `t` (zero when unknown).
    pub fn shift(&self, t: Option<f64>) -> [f64; 6] {
        match t {
            Some(t) if t.is_finite() => std::array::from_fn(|k| self.coef[k] * (t - self.t0_c)),
            _ => [0.0; 6],
        }
    }
}

/// What a fleet history taught the model (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FleetCalibration {
    /// Temperature coefficients, when the history had temperatures.
    pub temperature: Option<TemperatureModel>,
    /// Mean door log ratio (compensated), Table 2 order.
    pub between_mean: [f64; 6],
    /// Between-door covariance of the door mean log ratios, 6 × 6 row-major.
    pub between_cov: Vec<f64>,
    /// Within-door covariance of the door-relative offsets, 6 × 6 row-major.
    pub within_cov: Vec<f64>,
    /// PCA of the door-relative offsets: the monitoring detector.
    pub within: PcaModel,
    /// Doors used.
    pub doors: usize,
    /// Operations used.
    pub operations: usize,
    /// Doors left out (already off the fleet at commissioning), with why.
    pub excluded: Vec<String>,
    /// Where the calibration came from (e.g. the history's path).
    pub source: String,
}

/// One door's commissioning operations for [`fit_calibration`].
#[derive(Debug, Clone, PartialEq)]
pub struct DoorSeries {
    /// The door.
    pub door_id: String,
    /// Per operation: ambient temperature (°C, when known) and log ratios `z`.
    pub rows: Vec<(Option<f64>, [f64; 6])>,
}

fn calib_err(message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Train {
        message: format!("calibration: {}", message.into()),
    }
}

/// 6 × 6 row-major → matrix.
pub(crate) fn mat6(v: &[f64]) -> Option<M6> {
    (v.len() == 36).then(|| M6::from_row_slice(v))
}

fn to_vec(m: &M6) -> Vec<f64> {
    (0..6)
        .flat_map(|i| (0..6).map(move |j| (i, j)))
        .map(|(i, j)| m[(i, j)])
        .collect()
}

/// The pooled within-door temperature fit (step 1 of the [module docs](self)) from the
/// operations of at least `min_doors` doors that carry `ambient_c`, or `None` when the
/// data cannot give one (fewer than [`MIN_TEMPERATURE_OPERATIONS`] such operations, no
/// temperature spread within a door, a non-finite value). `doorwatch train` fits it on
/// its healthy training operations (one rig door is enough: `min_doors = 1`), the fleet
/// calibration on the doors' commissioning operations (`min_doors = 2`).
pub fn fit_temperature(series: &[DoorSeries], min_doors: usize) -> Option<TemperatureModel> {
    if series
        .iter()
        .flat_map(|s| s.rows.iter())
        .any(|(t, z)| t.is_some_and(|t| !t.is_finite()) || z.iter().any(|v| !v.is_finite()))
    {
        return None;
    }
    let min_doors = min_doors.max(1);
    let fit = |keep: &dyn Fn(usize, usize) -> bool| {
        let mut sxx = 0.0;
        let mut sxy = [0.0; 6];
        let mut n = 0usize;
        let mut doors = 0usize;
        let mut range = [f64::INFINITY, f64::NEG_INFINITY];
        let mut groups = Vec::new();
        for (d, s) in series.iter().enumerate() {
            let rows: Vec<(f64, [f64; 6])> = s
                .rows
                .iter()
                .enumerate()
                .filter(|(i, _)| keep(d, *i))
                .filter_map(|(_, (t, z))| t.filter(|t| t.is_finite()).map(|t| (t, *z)))
                .collect();
            if rows.len() < 2 {
                groups.push(None);
                continue;
            }
            let m = rows.len() as f64;
            let tm = rows.iter().map(|r| r.0).sum::<f64>() / m;
            let zm: [f64; 6] =
                std::array::from_fn(|k| rows.iter().map(|r| r.1[k]).sum::<f64>() / m);
            for (t, z) in &rows {
                sxx += (t - tm) * (t - tm);
                for k in 0..6 {
                    sxy[k] += (t - tm) * (z[k] - zm[k]);
                }
                range = [range[0].min(*t), range[1].max(*t)];
            }
            n += rows.len();
            doors += 1;
            groups.push(Some((tm, zm)));
        }
        (sxx, sxy, n, doors, range, groups)
    };
    let residuals = |coef: &[f64; 6],
                     groups: &[Option<(f64, [f64; 6])>],
                     keep: &dyn Fn(usize, usize) -> bool| {
        let mut ss = [0.0; 6];
        let mut out = Vec::new();
        for (d, s) in series.iter().enumerate() {
            let Some((tm, zm)) = groups[d] else { continue };
            for (i, (t, z)) in s.rows.iter().enumerate() {
                let Some(t) = t.filter(|t| t.is_finite()) else {
                    continue;
                };
                let r: [f64; 6] = std::array::from_fn(|k| z[k] - zm[k] - coef[k] * (t - tm));
                if keep(d, i) {
                    for k in 0..6 {
                        ss[k] += r[k] * r[k];
                    }
                }
                out.push((d, i, r));
            }
        }
        (ss, out)
    };
    let all = |_: usize, _: usize| true;
    let (sxx, sxy, n, doors, _, groups) = fit(&all);
    if n < MIN_TEMPERATURE_OPERATIONS || doors < min_doors || sxx <= 0.0 || n <= doors + 1 {
        return None;
    }
    let coef: [f64; 6] = std::array::from_fn(|k| sxy[k] / sxx);
    let (ss, res) = residuals(&coef, &groups, &all);
    let dof = (n - doors - 1) as f64;
    let sd: [f64; 6] = std::array::from_fn(|k| (ss[k] / dof).sqrt());
    let outliers: std::collections::HashSet<(usize, usize)> = res
        .iter()
        .filter(|(_, _, r)| (0..6).any(|k| r[k].abs() > 4.0 * sd[k]))
        .map(|(d, i, _)| (*d, *i))
        .collect();
    let keep = |d: usize, i: usize| !outliers.contains(&(d, i));
    let (sxx, sxy, n, doors, range, groups) = fit(&keep);
    if n < MIN_TEMPERATURE_OPERATIONS || doors < min_doors || sxx <= 0.0 || n <= doors + 1 {
        return None;
    }
    let coef: [f64; 6] = std::array::from_fn(|k| sxy[k] / sxx);
    let (ss, _) = residuals(&coef, &groups, &keep);
    let dof = (n - doors - 1) as f64;
    let se: [f64; 6] = std::array::from_fn(|k| (ss[k] / dof).sqrt() / sxx.sqrt());
    Some(TemperatureModel {
        t0_c: REFERENCE_TEMPERATURE_C,
        coef,
        se,
        operations: n,
        doors,
        range_c: range,
    })
}

/// Fits a [`FleetCalibration`] from the doors' commissioning operations (see the
/// [module docs](self)). `pca` are the PCA settings of the monitoring detector (the door
/// model's). `trained`: the temperature model `doorwatch train` fitted, if any — used
/// (and kept) when the history cannot give a temperature fit of its own, which wins
/// when it can (it is the fleet's, the training set's is the rig's). Needs at least 3
/// doors with at least 3 operations each.
pub fn fit_calibration(
    series: &[DoorSeries],
    pca: &PcaConfig,
    source: &str,
    trained: Option<&TemperatureModel>,
) -> Result<FleetCalibration, DiagnoseError> {
    let usable: Vec<&DoorSeries> = series.iter().filter(|s| s.rows.len() >= 3).collect();
    if usable.len() < 3 {
        return Err(calib_err(format!(
            "needs at least 3 doors with 3 or more healthy operations each, found {}",
            usable.len()
        )));
    }
    if usable
        .iter()
        .flat_map(|s| s.rows.iter())
        .any(|(_, z)| z.iter().any(|v| !v.is_finite()))
    {
        return Err(calib_err("a log ratio is not finite"));
    }
    let owned: Vec<DoorSeries> = usable.iter().map(|s| (*s).clone()).collect();
    let temperature = fit_temperature(&owned, 2).or_else(|| trained.cloned());
    let comp = |t: Option<f64>, z: &[f64; 6]| -> V6 {
        let sh = temperature.as_ref().map_or([0.0; 6], |m| m.shift(t));
        V6::from_fn(|k, _| z[k] - sh[k])
    };
    // Door means of the compensated log ratios.
    let means: Vec<V6> = owned
        .iter()
        .map(|s| {
            let n = s.rows.len() as f64;
            s.rows.iter().map(|(t, z)| comp(*t, z)).sum::<V6>() / n
        })
        .collect();
    // Within-door covariance (pooled, each door's mean removed) — needed for the
    // between-door exclusion test, so computed on all doors first.
    let within_of = |keep: &[bool]| -> (M6, usize, Vec<f64>) {
        let mut cov = M6::zeros();
        let mut dof = 0usize;
        let mut rows = Vec::new();
        for (d, s) in owned.iter().enumerate() {
            if !keep[d] {
                continue;
            }
            let n = s.rows.len();
            let corr = (n as f64 / (n as f64 - 1.0)).sqrt();
            for (t, z) in &s.rows {
                let v = comp(*t, z) - means[d];
                let u = V6::from_fn(|k, _| (v[k].exp() - 1.0) * corr);
                cov += u * u.transpose();
                rows.extend(u.iter().copied());
            }
            dof += n - 1;
        }
        (cov / dof.max(1) as f64, dof, rows)
    };
    let between_of = |keep: &[bool]| -> (V6, M6) {
        let k: Vec<&V6> = means
            .iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(m, _)| m)
            .collect();
        let n = k.len() as f64;
        let mean = k.iter().copied().sum::<V6>() / n;
        let mut cov = M6::zeros();
        for m in &k {
            let d = *m - mean;
            cov += d * d.transpose();
        }
        cov /= (n - 1.0).max(1.0);
        let diag = M6::from_diagonal(&cov.diagonal());
        (mean, cov * (1.0 - BETWEEN_SHRINK) + diag * BETWEEN_SHRINK)
    };
    let mut keep = vec![true; owned.len()];
    let mut excluded = Vec::new();
    for _pass in 0..2 {
        let mut changed = false;
        for d in 0..owned.len() {
            if !keep[d] || keep.iter().filter(|k| **k).count() <= 3 {
                continue;
            }
            // Each door against the others (leave one out: a far door must not widen
            // the spread it is tested against), parameter by parameter with Student's t
            // (the spread is estimated from few doors).
            let mut others = keep.clone();
            others[d] = false;
            let n_o = others.iter().filter(|k| **k).count();
            let (bm, bc) = between_of(&others);
            let q = between_quantile(n_o, EXCLUDE_ALPHA);
            let sd = V6::from_fn(|k, _| (bc[(k, k)] * (1.0 + 1.0 / n_o as f64)).sqrt());
            let v = means[d] - bm;
            let (k, r) = (0..6)
                .map(|k| (k, v[k].abs() / sd[k]))
                .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            if r > q {
                keep[d] = false;
                changed = true;
                excluded.push(format!(
                    "{}: its healthy level is outside the other doors' spread ({} off by {r:.1} \
                     sd > {q:.1})",
                    owned[d].door_id,
                    OperationParams::NAMES[k]
                ));
            }
        }
        if !changed {
            break;
        }
    }
    let (within_cov, _, rows) = within_of(&keep);
    let (between_mean, between_cov) = between_of(&keep);
    let n_rows = rows.len() / 6;
    // The model's PCA settings; door-relative offsets are often less correlated than
    // the rig's, so a variance-fraction rule that would keep all six components falls
    // back to m − 1 = 5 (the most SPE allows).
    let within = match pca.fit(&rows, &OperationParams::NAMES) {
        Err(DetectError::Components { .. }) => PcaConfig {
            components: Components::Fixed(5),
            ..pca.clone()
        }
        .fit(&rows, &OperationParams::NAMES)?,
        other => other?,
    };
    Ok(FleetCalibration {
        temperature,
        between_mean: std::array::from_fn(|k| between_mean[k]),
        between_cov: to_vec(&between_cov),
        within_cov: to_vec(&within_cov),
        within,
        doors: keep.iter().filter(|k| **k).count(),
        operations: n_rows,
        excluded,
        source: source.to_string(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    #[test]
    fn the_between_quantile_is_students_t_and_the_normal_one_for_many_doors() {
        // scipy.stats.t.ppf(1 - 0.001/12, 4) = 13.65312, norm.ppf(1 - 0.001/12) = 3.76482,
        // t.ppf(1 - 0.001/12, 99999) = 3.76497.
        assert!((between_quantile(5, 0.001) - 13.65312).abs() < 1e-3);
        let t0 = std::time::Instant::now();
        let z = between_quantile(usize::MAX, 0.001);
        assert!((z - 3.7648).abs() < 1e-3, "{z}");
        assert!(t0.elapsed().as_millis() < 50, "{:?}", t0.elapsed());
        let below = between_quantile(NORMAL_DOF as usize, 0.001);
        assert!((below - z).abs() < 1e-3, "{below} vs {z}");
    }

    fn fleet(seed: u64, doors: usize, ops: usize, coef: [f64; 6]) -> Vec<DoorSeries> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let door = Normal::new(0.0, 0.15).unwrap_or_else(|_| unreachable!());
        let noise = Normal::new(0.0, 0.02).unwrap_or_else(|_| unreachable!());
        (0..doors)
            .map(|d| {
                let level: [f64; 6] = std::array::from_fn(|_| door.sample(&mut rng));
                let rows = (0..ops)
                    .map(|_| {
                        let t: f64 = rng.random_range(-10.0..30.0);
                        let z = std::array::from_fn(|k| {
                            level[k] + coef[k] * (t - 20.0) + noise.sample(&mut rng)
                        });
                        (Some(t), z)
                    })
                    .collect();
                DoorSeries {
                    door_id: format!("D{d}"),
                    rows,
                }
            })
            .collect()
    }

    #[test]
    fn recovers_temperature_and_spreads() {
        let coef = [0.0, -0.011, -0.002, 0.0, -0.011, -0.002];
        let s = fleet(3, 24, 20, coef);
        let c = fit_calibration(&s, &PcaConfig::default(), "test", None).expect("fit");
        let t = c.temperature.as_ref().expect("temperature");
        for (k, want) in coef.iter().enumerate() {
            let (got, se) = (t.coef[k], t.se[k]);
            assert!(
                (got - want).abs() < 4.0 * se + 1e-12,
                "coef {k}: {got} vs {want} (se {se})"
            );
            assert!(se > 0.0 && se < 5e-4);
        }
        // Within-door sd ≈ 0.02, between-door sd ≈ 0.15 (shrinkage keeps the diagonal).
        for k in 0..6 {
            let w = c.within_cov[k * 7].sqrt();
            let b = c.between_cov[k * 7].sqrt();
            assert!((w - 0.02).abs() < 0.004, "within sd {w}");
            assert!(b > 0.08 && b < 0.25, "between sd {b}");
        }
        assert_eq!(c.doors, 24);
        assert_eq!(c.operations, 480);
    }

    #[test]
    fn a_door_far_off_is_excluded_and_too_few_doors_refused() {
        let mut s = fleet(5, 12, 15, [0.0; 6]);
        for r in &mut s[4].rows {
            r.1[1] += 2.0;
        }
        let c = fit_calibration(&s, &PcaConfig::default(), "test", None).expect("fit");
        assert_eq!(c.doors, 11, "{:?}", c.excluded);
        assert!(c.excluded[0].starts_with("D4"));
        let err = fit_calibration(&s[..2], &PcaConfig::default(), "x", None).expect_err("2 doors");
        assert!(err.to_string().contains("at least 3 doors"), "{err}");
        let mut bad = s.clone();
        bad[0].rows[0].1[0] = f64::NAN;
        assert!(fit_calibration(&bad, &PcaConfig::default(), "x", None).is_err());
    }

    #[test]
    fn no_temperature_without_ambient() {
        let mut s = fleet(7, 6, 10, [0.0; 6]);
        for d in &mut s {
            for r in &mut d.rows {
                r.0 = None;
            }
        }
        let c = fit_calibration(&s, &PcaConfig::default(), "test", None).expect("fit");
        assert!(c.temperature.is_none());
    }
}
