//! Scoring observations with a fitted [`PcaModel`]: SPE, T², φ, the fault flag and the
//! contributions (paper eqs. 13, 14, 17 corrected; Yue & Qin 2001; Alcala & Qin 2009).

use super::{AlarmRule, DetectError, PcaModel};
use serde::{Deserialize, Serialize};

/// Per-observation working memory, owned by the caller so that scoring does not allocate
/// (make one with [`PcaModel::scratch`] and reuse it).
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    z: Vec<f64>,
    t: Vec<f64>,
    r: Vec<f64>,
    e: Vec<f64>,
}

/// Statistics of one observation and their verdicts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stats {
    /// `SPE = ‖(I − P Pᵀ) z‖²` (eq. 13).
    pub spe: f64,
    /// `T² = zᵀ P Λ⁻¹ Pᵀ z` (eq. 14, corrected).
    pub t2: f64,
    /// `φ = SPE/δ² + T²/τ²`.
    pub phi: f64,
    /// `SPE > δ²`.
    pub spe_exceeded: bool,
    /// `T² > τ²`.
    pub t2_exceeded: bool,
    /// `φ > ζ²`.
    pub phi_exceeded: bool,
    /// The verdict of the model's [`AlarmRule`].
    pub fault: bool,
}

/// The statistic a contribution refers to.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Statistic {
    /// SPE.
    #[default]
    Spe,
    /// Hotelling T².
    T2,
    /// Combined index φ.
    Phi,
}

impl Statistic {
    /// `"spe"`, `"t2"` or `"phi"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Statistic::Spe => "spe",
            Statistic::T2 => "t2",
            Statistic::Phi => "phi",
        }
    }
}

/// Contributions of each model variable ([`PcaModel::variables`] order) to one
/// observation's statistics.
///
/// Reconstruction-based contributions (Alcala & Qin 2009) of an index `zᵀ M z`:
/// `RBC_i = (ξ_iᵀ M z)² / m_ii`; they sum to more than the index in general, but the
/// variable with the largest RBC is the best single-variable explanation of the alarm.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Contributions {
    /// Plain SPE contributions `e_i²` (they sum to SPE).
    pub spe: Vec<f64>,
    /// SPE RBC, `M = I − P Pᵀ`: `e_i² / (1 − c_ii)`.
    pub spe_rbc: Vec<f64>,
    /// T² RBC, `M = P Λ⁻¹ Pᵀ`.
    pub t2_rbc: Vec<f64>,
    /// φ RBC, `M = Φ = P Λ⁻¹ Pᵀ/τ² + (I − P Pᵀ)/δ²`.
    pub phi_rbc: Vec<f64>,
    /// The statistic whose RBC names the top contributor: SPE for rule `spe`, φ for rule
    /// `phi`; for `spe-or-t2`, SPE when `SPE/δ² ≥ T²/τ²`, else T².
    pub basis: Statistic,
    /// Index (into the model variables) of the largest RBC of `basis` (first on ties).
    pub top: usize,
}

impl Contributions {
    /// The RBC vector of `basis`.
    pub fn basis_rbc(&self) -> &[f64] {
        match self.basis {
            Statistic::Spe => &self.spe_rbc,
            Statistic::T2 => &self.t2_rbc,
            Statistic::Phi => &self.phi_rbc,
        }
    }
}

/// One observation scored with contributions (the allocating convenience form).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Score {
    /// The statistics and verdicts.
    pub stats: Stats,
    /// The contributions.
    pub contributions: Contributions,
    /// Name of the top contributing variable.
    pub top_contributor: String,
}

#[inline]
fn rbc(num: f64, diag: f64) -> f64 {
    if diag < 1e-12 { 0.0 } else { num * num / diag }
}

impl PcaModel {
    /// Scratch space for [`score_into`](Self::score_into).
    pub fn scratch(&self) -> Scratch {
        let m = self.kept.len();
        Scratch {
            z: vec![0.0; m],
            t: vec![0.0; self.inv_lambda.len()],
            r: vec![0.0; m - self.inv_lambda.len()],
            e: vec![0.0; m],
        }
    }

    /// Contribution buffers for [`score_with_contributions_into`](Self::score_with_contributions_into).
    pub fn contributions_buffer(&self) -> Contributions {
        let m = self.kept.len();
        Contributions {
            spe: vec![0.0; m],
            spe_rbc: vec![0.0; m],
            t2_rbc: vec![0.0; m],
            phi_rbc: vec![0.0; m],
            basis: Statistic::Spe,
            top: 0,
        }
    }

    fn ensure_scratch(&self, s: &mut Scratch) {
        let (m, l) = (self.kept.len(), self.inv_lambda.len());
        if s.z.len() != m || s.t.len() != l || s.r.len() != m - l || s.e.len() != m {
            *s = self.scratch();
        }
    }

    /// Fills `s` (z, t, e) and returns the statistics of `x`; `row` only labels errors.
    fn score_row(
        &self,
        x: &[f64],
        s: &mut Scratch,
        row: Option<usize>,
    ) -> Result<Stats, DetectError> {
        let width = self.input_variables().len();
        if x.len() != width {
            return Err(DetectError::Dimension {
                message: format!(
                    "observation{} has {} values, the model expects {width} ({})",
                    row.map(|r| format!(" {r}")).unwrap_or_default(),
                    x.len(),
                    self.input_variables().join(", ")
                ),
            });
        }
        self.ensure_scratch(s);
        let (m, l) = (self.kept.len(), self.inv_lambda.len());
        let nr = m - l;
        let mean = self.mean();
        let std = self.std();
        let (z, t, r, e) = (&mut s.z[..m], &mut s.t[..l], &mut s.r[..nr], &mut s.e[..m]);
        for (i, zi) in z.iter_mut().enumerate() {
            let v = x[self.kept[i]];
            if !v.is_finite() {
                return Err(DetectError::NonFinite {
                    row,
                    variable: self.variables()[i].clone(),
                    value: v,
                });
            }
            *zi = (v - mean[i]) / std[i];
        }
        // t = P_pcᵀ z and r = P_resᵀ z; T² = Σ t_k² / λ_k.
        t.fill(0.0);
        r.fill(0.0);
        for (i, &zi) in z.iter().enumerate() {
            for (tk, &p) in t.iter_mut().zip(&self.p[i * l..(i + 1) * l]) {
                *tk += p * zi;
            }
            for (rj, &p) in r.iter_mut().zip(&self.pres[i * nr..(i + 1) * nr]) {
                *rj += p * zi;
            }
        }
        let t2: f64 = t
            .iter()
            .zip(&self.inv_lambda)
            .map(|(t, il)| t * t * il)
            .sum();
        // e = (I − P Pᵀ) z = P_res P_resᵀ z (no cancellation when e is small); SPE = ‖e‖².
        let mut spe = 0.0;
        for (i, ei) in e.iter_mut().enumerate() {
            let v: f64 = self.pres[i * nr..(i + 1) * nr]
                .iter()
                .zip(r.iter())
                .map(|(p, r)| p * r)
                .sum();
            *ei = v;
            spe += v * v;
        }
        if !(spe.is_finite() && t2.is_finite()) {
            return Err(DetectError::Degenerate {
                message: format!(
                    "statistics overflow for observation{} (values far outside the training range)",
                    row.map(|r| format!(" {r}")).unwrap_or_default()
                ),
            });
        }
        let lim = self.limits();
        let phi = spe / lim.spe + t2 / lim.t2;
        let spe_exceeded = spe > lim.spe;
        let t2_exceeded = t2 > lim.t2;
        let phi_exceeded = phi > lim.phi;
        let fault = match self.rule() {
            AlarmRule::Spe => spe_exceeded,
            AlarmRule::SpeOrT2 => spe_exceeded || t2_exceeded,
            AlarmRule::Phi => phi_exceeded,
        };
        Ok(Stats {
            spe,
            t2,
            phi,
            spe_exceeded,
            t2_exceeded,
            phi_exceeded,
            fault,
        })
    }

    /// Scores one observation `x` (one value per [`input_variables`](Self::input_variables)
    /// entry; dropped columns are ignored) without allocating once `scratch` has the
    /// model's size.
    pub fn score_into(&self, x: &[f64], scratch: &mut Scratch) -> Result<Stats, DetectError> {
        self.score_row(x, scratch, None)
    }

    /// Scores `x` and fills `out` with its contributions, without allocating once
    /// `scratch` and `out` have the model's size ([`contributions_buffer`](Self::contributions_buffer)).
    pub fn score_with_contributions_into(
        &self,
        x: &[f64],
        scratch: &mut Scratch,
        out: &mut Contributions,
    ) -> Result<Stats, DetectError> {
        let stats = self.score_row(x, scratch, None)?;
        self.fill_contributions(&stats, scratch, out);
        Ok(stats)
    }

    fn fill_contributions(&self, stats: &Stats, s: &Scratch, out: &mut Contributions) {
        let (m, l) = (self.kept.len(), self.inv_lambda.len());
        if out.spe.len() != m
            || out.spe_rbc.len() != m
            || out.t2_rbc.len() != m
            || out.phi_rbc.len() != m
        {
            *out = self.contributions_buffer();
        }
        let lim = self.limits();
        for i in 0..m {
            let prow = &self.p[i * l..(i + 1) * l];
            // (P Λ⁻¹ Pᵀ z)_i = Σ_k p_ik t_k / λ_k.
            let mut dz = 0.0;
            for ((p, t), il) in prow.iter().zip(&s.t).zip(&self.inv_lambda) {
                dz += p * t * il;
            }
            let e = s.e[i];
            out.spe[i] = e * e;
            out.spe_rbc[i] = rbc(e, self.res_diag[i]);
            out.t2_rbc[i] = rbc(dz, self.t2_diag[i]);
            out.phi_rbc[i] = rbc(dz / lim.t2 + e / lim.spe, self.phi_diag[i]);
        }
        out.basis = match self.rule() {
            AlarmRule::Spe => Statistic::Spe,
            AlarmRule::Phi => Statistic::Phi,
            AlarmRule::SpeOrT2 => {
                if stats.spe / lim.spe >= stats.t2 / lim.t2 {
                    Statistic::Spe
                } else {
                    Statistic::T2
                }
            }
        };
        let v = out.basis_rbc();
        let mut top = 0;
        for i in 1..m {
            if v[i] > v[top] {
                top = i;
            }
        }
        out.top = top;
    }

    /// Scores one observation with its contributions (allocates; see
    /// [`score_with_contributions_into`](Self::score_with_contributions_into) for the
    /// hot path).
    pub fn score(&self, x: &[f64]) -> Result<Score, DetectError> {
        let mut s = self.scratch();
        let mut c = self.contributions_buffer();
        let stats = self.score_with_contributions_into(x, &mut s, &mut c)?;
        let top_contributor = self.variables()[c.top].clone();
        Ok(Score {
            stats,
            contributions: c,
            top_contributor,
        })
    }

    /// Scores the rows of `data` (row-major, [`input_variables`](Self::input_variables)
    /// wide) into `out` (cleared first). Errors name the 1-based row.
    pub fn score_batch_into(
        &self,
        data: &[f64],
        scratch: &mut Scratch,
        out: &mut Vec<Stats>,
    ) -> Result<(), DetectError> {
        let width = self.input_variables().len();
        if !data.len().is_multiple_of(width) {
            return Err(DetectError::Dimension {
                message: format!(
                    "data has {} values, not a whole number of rows of {width} variables",
                    data.len()
                ),
            });
        }
        out.clear();
        out.reserve(data.len() / width);
        for (r, row) in data.chunks_exact(width).enumerate() {
            out.push(self.score_row(row, scratch, Some(r + 1))?);
        }
        Ok(())
    }

    /// Scores the rows of `data` (row-major); see [`score_batch_into`](Self::score_batch_into).
    pub fn score_batch(&self, data: &[f64]) -> Result<Vec<Stats>, DetectError> {
        let mut out = Vec::new();
        self.score_batch_into(data, &mut self.scratch(), &mut out)?;
        Ok(out)
    }

    /// Scores the rows of `data` with contributions (allocates per row); errors name the
    /// 1-based row.
    pub fn score_batch_full(&self, data: &[f64]) -> Result<Vec<Score>, DetectError> {
        let width = self.input_variables().len();
        if !data.len().is_multiple_of(width) {
            return Err(DetectError::Dimension {
                message: format!(
                    "data has {} values, not a whole number of rows of {width} variables",
                    data.len()
                ),
            });
        }
        let mut s = self.scratch();
        data.chunks_exact(width)
            .enumerate()
            .map(|(r, row)| {
                let stats = self.score_row(row, &mut s, Some(r + 1))?;
                let mut c = self.contributions_buffer();
                self.fill_contributions(&stats, &s, &mut c);
                let top_contributor = self.variables()[c.top].clone();
                Ok(Score {
                    stats,
                    contributions: c,
                    top_contributor,
                })
            })
            .collect()
    }
}
