//! What every door's state is judged against: the model and its fleet calibration,
//! prepared once per run ([`Fleet::new`]). It holds no door's state — a door's state
//! depends only on its own operations and this.

use super::{DoorError, HistoryConfig};
use crate::detect::PcaModel;
use crate::detect::limits::chi2_quantile;
use crate::diagnose::calibration::between_quantile;
use crate::diagnose::{DirectionalTest, DoorModel, FaultDirection, TemperatureModel};
use nalgebra::{SMatrix, SVector};

pub(crate) type M6 = SMatrix<f64, 6, 6>;
pub(crate) type V6 = SVector<f64, 6>;

/// Between-door standard deviation of each log parameter assumed when the model has no
/// fleet calibration: generous, so that no healthy door is refused at commissioning.
pub const DEFAULT_BETWEEN_SD: f64 = 0.3;

/// A trained fault class as the health index sees it.
#[derive(Debug, Clone)]
pub(crate) struct HealthDirection {
    pub(crate) name: String,
    /// `W⁻¹ d / (dᵀ W⁻¹ d)`: the projection giving the estimated magnitude along `d`.
    pub(crate) proj: V6,
    /// Standard deviation of that magnitude for a healthy door, `1/√(dᵀ W⁻¹ d)`.
    pub(crate) sigma: f64,
}

/// The model and calibration, prepared for per-door diagnosis.
#[derive(Debug)]
pub struct Fleet<'m> {
    pub(crate) model: &'m DoorModel,
    pub(crate) cfg: HistoryConfig,
    pub(crate) temperature: Option<TemperatureModel>,
    pub(crate) between_mean: V6,
    /// Per parameter, the spread of an operation of a healthy door around the fleet's
    /// mean door: `√(σ²_B (1 + 1/n) + σ²_W)`.
    pub(crate) accept_sd: V6,
    pub(crate) accept_limit: f64,
    pub(crate) within_inv: M6,
    pub(crate) consistency_limit: f64,
    pub(crate) pca: &'m PcaModel,
    /// The directional test on a door's own offsets, against the within-door covariance
    /// (when the model has a static one: its rate and fault directions).
    pub(crate) directional: Option<DirectionalTest>,
    pub(crate) directions: Vec<HealthDirection>,
    pub(crate) calibrated: bool,
}

/// The covariance of the six relative offsets a PCA model was fitted on,
/// `D (Σ_k λ_k v_k v_kᵀ) D` with `D` the training standard deviations; a dropped
/// (zero-variance) column gets a tiny variance.
pub(crate) fn pca_covariance(pca: &PcaModel) -> M6 {
    let names = pca.input_variables();
    let kept: Vec<usize> = pca
        .variables()
        .iter()
        .filter_map(|v| names.iter().position(|n| n == v))
        .collect();
    let mut c = M6::identity() * 1e-12;
    let (ev, lo, sd) = (pca.eigenvalues(), pca.loadings(), pca.std());
    for (a, &ia) in kept.iter().enumerate() {
        for (b, &ib) in kept.iter().enumerate() {
            let r: f64 = ev.iter().zip(lo).map(|(l, v)| l * v[a] * v[b]).sum();
            if ia < 6 && ib < 6 {
                c[(ia, ib)] = r * sd[a] * sd[b];
            }
        }
    }
    c
}

impl<'m> Fleet<'m> {
    /// Prepares the model (and its calibration, if any) for per-door diagnosis.
    pub fn new(model: &'m DoorModel, cfg: HistoryConfig) -> Result<Self, DoorError> {
        cfg.check()?;
        let cal = model.calibration();
        let (within, pca) = match cal {
            Some(c) => (
                crate::diagnose::calibration::mat6(&c.within_cov).ok_or_else(|| {
                    DoorError::Model("within-door covariance is not 6 × 6".into())
                })?,
                &c.within,
            ),
            None => (pca_covariance(model.pca()), model.pca()),
        };
        let (between_mean, between_var, doors) = match cal {
            Some(c) => {
                let b = crate::diagnose::calibration::mat6(&c.between_cov).ok_or_else(|| {
                    DoorError::Model("between-door covariance is not 6 × 6".into())
                })?;
                let n = c.doors.max(1) as f64;
                (
                    V6::from_column_slice(&c.between_mean),
                    V6::from_fn(|k, _| b[(k, k)] * (1.0 + 1.0 / n)),
                    c.doors,
                )
            }
            None => (
                V6::zeros(),
                V6::repeat(DEFAULT_BETWEEN_SD * DEFAULT_BETWEEN_SD),
                usize::MAX,
            ),
        };
        let accept_sd = V6::from_fn(|k, _| (between_var[k] + within[(k, k)]).sqrt());
        let inv = |m: M6, what: &str| {
            m.try_inverse()
                .filter(|i| i.iter().all(|v| v.is_finite()))
                .ok_or_else(|| DoorError::Model(format!("the {what} covariance is singular")))
        };
        let within_inv = inv(within, "within-door")?;
        let mut directions = Vec::new();
        for (name, d) in model.fault_directions() {
            let d = V6::from_column_slice(&d);
            let wd = within_inv * d;
            let dwd = d.dot(&wd);
            if dwd.is_finite() && dwd > 0.0 {
                directions.push(HealthDirection {
                    name,
                    proj: wd / dwd,
                    sigma: 1.0 / dwd.sqrt(),
                });
            }
        }
        // The static directional test's rate and directions, on a door's own offsets:
        // `w = W⁻¹d/√(dᵀW⁻¹d)`; its limit widened by `√(1 + 1/n)` for the door's reference,
        // the mean of its `n` commissioning operations.
        let directional = model.directional().and_then(|t| {
            let filters: Vec<FaultDirection> = t
                .directions
                .iter()
                .filter_map(|f| {
                    let u = V6::from_column_slice(&f.direction);
                    let wu = within_inv * u;
                    let q = u.dot(&wu);
                    (q.is_finite() && q > 0.0).then(|| FaultDirection {
                        class: f.class.clone(),
                        direction: f.direction,
                        weights: std::array::from_fn(|k| wu[k] / q.sqrt()),
                    })
                })
                .collect();
            let n = cfg.commissioning_ops as f64;
            DirectionalTest::from_filters(
                t.alpha,
                [0.0; 6],
                filters,
                (1.0 + 1.0 / n).sqrt(),
                cfg.commissioning_ops,
            )
            .ok()
        });
        Ok(Fleet {
            model,
            directional,
            temperature: model.temperature().cloned(),
            between_mean,
            accept_sd,
            accept_limit: between_quantile(doors, 1.0 - cfg.accept_alpha),
            within_inv,
            consistency_limit: chi2_quantile(6.0, cfg.consistency_alpha)
                .map_err(DoorError::from)?,
            pca,
            directions,
            calibrated: cal.is_some(),
            cfg,
        })
    }

    /// The settings.
    pub fn config(&self) -> &HistoryConfig {
        &self.cfg
    }

    /// The model.
    pub fn model(&self) -> &DoorModel {
        self.model
    }

    /// Whether the model carries a fleet calibration.
    pub fn is_calibrated(&self) -> bool {
        self.calibrated
    }

    /// The fault classes the health index is measured along.
    pub fn health_classes(&self) -> Vec<&str> {
        self.directions.iter().map(|d| d.name.as_str()).collect()
    }

    /// Log ratios of `params` to the fleet reference at `profile_s`, temperature
    /// compensated at `ambient_c`.
    pub(crate) fn log_ratios(
        &self,
        params: &[f64; 6],
        profile_s: f64,
        ambient_c: Option<f64>,
    ) -> V6 {
        let r = self.model.reference_params(profile_s);
        let sh = self
            .temperature
            .as_ref()
            .map_or([0.0; 6], |t| t.shift(ambient_c));
        V6::from_fn(|k, _| (params[k] / r[k]).ln() - sh[k])
    }
}
