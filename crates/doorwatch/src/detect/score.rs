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

/// The verdicts of one observation's `SPE` and `T²`: `φ = SPE/δ² + T²/τ²` (with
/// `inv = [1/δ², 1/τ²]`, see [`inv_limits`]) and the exceedances, combined by `rule`
/// (eq. 17 for `spe-or-t2`).
#[inline(always)]
fn judge(lim: super::Limits, inv: [f64; 2], rule: AlarmRule, spe: f64, t2: f64) -> Stats {
    let phi = spe * inv[0] + t2 * inv[1];
    let spe_exceeded = spe > lim.spe;
    let t2_exceeded = t2 > lim.t2;
    let phi_exceeded = phi > lim.phi;
    let fault = match rule {
        AlarmRule::Spe => spe_exceeded,
        AlarmRule::SpeOrT2 => spe_exceeded || t2_exceeded,
        AlarmRule::Phi => phi_exceeded,
    };
    Stats {
        spe,
        t2,
        phi,
        spe_exceeded,
        t2_exceeded,
        phi_exceeded,
        fault,
    }
}

/// `[1/δ², 1/τ²]`, the factors of `φ` (computed the same way on every scoring path).
#[inline(always)]
fn inv_limits(lim: super::Limits) -> [f64; 2] {
    [1.0 / lim.spe, 1.0 / lim.t2]
}

/// The batch scoring kernel for `M` model variables and `L` retained components, with
/// every size known at compile time (unrolled, vectorised across components).
///
/// It performs exactly the floating-point operations of [`PcaModel::score_row`], in the
/// same order, so that [`PcaModel::score_batch_into`] and [`PcaModel::score_into`] give
/// the same bits: `z_i = (x_i − μ_i)·(1/σ_i)` (eq. 8), `q = [P_pc P_res]ᵀ z` accumulated
/// over `i` in order, `T² = Σ_{k<L} q_k²/λ_k` (eq. 14, corrected) and
/// `SPE = Σ_{k≥L} q_k²` (eq. 13; `P_res` has orthonormal columns).
/// Rows scored together by [`Kernel::stats_lanes`], one SIMD lane each.
const LANES: usize = 4;

struct Kernel<const M: usize, const L: usize> {
    kept: [usize; M],
    mean: [f64; M],
    inv_std: [f64; M],
    /// `w[i][k]`: `P_pc[i][k]` for `k < L`, `P_res[i][k − L]` otherwise.
    w: [[f64; M]; M],
    inv_lambda: [f64; L],
}

impl<const M: usize, const L: usize> Kernel<M, L> {
    fn new(model: &PcaModel) -> Option<Self> {
        let (m, l) = (model.kept.len(), model.inv_lambda.len());
        if m != M || l != L || L >= M {
            return None;
        }
        let nr = M - L;
        let mut k = Kernel {
            kept: [0; M],
            mean: [0.0; M],
            inv_std: [0.0; M],
            w: [[0.0; M]; M],
            inv_lambda: [0.0; L],
        };
        for i in 0..M {
            k.kept[i] = model.kept[i];
            k.mean[i] = model.mean()[i];
            k.inv_std[i] = 1.0 / model.std()[i];
            for c in 0..L {
                k.w[i][c] = model.p[i * L + c];
            }
            for j in 0..nr {
                k.w[i][L + j] = model.pres[i * nr + j];
            }
        }
        k.inv_lambda.copy_from_slice(&model.inv_lambda);
        Some(k)
    }

    /// `(SPE, T²)` of one row (`x` at least as wide as the input).
    #[inline(always)]
    #[allow(clippy::needless_range_loop)] // the kernel reads as the maths: q_k = Σ_i w_ik z_i
    fn stats(&self, x: &[f64]) -> (f64, f64) {
        let mut q = [0.0f64; M];
        for i in 0..M {
            let zi = (x[self.kept[i]] - self.mean[i]) * self.inv_std[i];
            let wi = &self.w[i];
            for k in 0..M {
                q[k] += wi[k] * zi;
            }
        }
        let mut t2 = 0.0;
        for k in 0..L {
            t2 += q[k] * q[k] * self.inv_lambda[k];
        }
        let mut spe = 0.0;
        for &qk in &q[L..] {
            spe += qk * qk;
        }
        (spe, t2)
    }

    /// [`Kernel::stats`] of four consecutive rows without dropped columns
    /// (`block.len() == 4 M`), lane `j` for row `j`.
    #[inline(always)]
    #[allow(clippy::needless_range_loop)]
    fn stats_lanes(&self, block: &[f64]) -> ([f64; LANES], [f64; LANES]) {
        let mut q = [[0.0f64; LANES]; M];
        for i in 0..M {
            let mut z = [0.0f64; LANES];
            for (j, zj) in z.iter_mut().enumerate() {
                *zj = (block[j * M + i] - self.mean[i]) * self.inv_std[i];
            }
            let wi = &self.w[i];
            for k in 0..M {
                for j in 0..LANES {
                    q[k][j] += wi[k] * z[j];
                }
            }
        }
        let mut t2 = [0.0f64; LANES];
        for k in 0..L {
            for j in 0..LANES {
                t2[j] += q[k][j] * q[k][j] * self.inv_lambda[k];
            }
        }
        let mut spe = [0.0f64; LANES];
        for qk in &q[L..] {
            for j in 0..LANES {
                spe[j] += qk[j] * qk[j];
            }
        }
        (spe, t2)
    }

    /// Scores the rows of `data` (`width` values each) into `out`; a row whose
    /// statistics are not finite is handed to `slow` (which returns its error).
    #[inline(always)]
    fn run(
        &self,
        model: &PcaModel,
        data: &[f64],
        width: usize,
        out: &mut Vec<Stats>,
        mut slow: impl FnMut(usize, &[f64]) -> Result<Stats, DetectError>,
    ) -> Result<(), DetectError> {
        let (lim, rule) = (model.limits(), model.rule());
        let inv = inv_limits(lim);
        let identity = width == M && self.kept.iter().enumerate().all(|(i, &k)| i == k);
        if identity {
            // No dropped column: rows are `[f64; M]`, no gather, no bounds checks; four
            // rows at a time, one SIMD lane per row (the same operations per lane).
            let mut blocks = data.chunks_exact(LANES * M);
            let mut r0 = 0;
            for block in &mut blocks {
                let (spe, t2) = self.stats_lanes(block);
                for j in 0..LANES {
                    if spe[j].is_finite() && t2[j].is_finite() {
                        out.push(judge(lim, inv, rule, spe[j], t2[j]));
                    } else {
                        out.push(slow(r0 + j, &block[j * M..(j + 1) * M])?);
                    }
                }
                r0 += LANES;
            }
            for (j, row) in blocks.remainder().chunks_exact(M).enumerate() {
                let (spe, t2) = self.stats(row);
                if spe.is_finite() && t2.is_finite() {
                    out.push(judge(lim, inv, rule, spe, t2));
                } else {
                    out.push(slow(r0 + j, row)?);
                }
            }
            return Ok(());
        }
        for (r, row) in data.chunks_exact(width).enumerate() {
            let (spe, t2) = self.stats(row);
            if spe.is_finite() && t2.is_finite() {
                out.push(judge(lim, inv, rule, spe, t2));
            } else {
                out.push(slow(r, row)?);
            }
        }
        Ok(())
    }
}

/// Runs the kernel for the model's `(m, l)` if one is compiled for it (`m ≤ 8`); returns
/// `None` otherwise. On x86-64 with AVX2 (checked at run time) the same kernel is
/// compiled for 256-bit vectors: four rows per instruction instead of two. No fused
/// multiply-add is enabled, so every operation rounds as in the baseline build and as in
/// [`PcaModel::score_row`]: the same bits on every machine.
fn run_kernel(
    model: &PcaModel,
    data: &[f64],
    width: usize,
    out: &mut Vec<Stats>,
    slow: impl FnMut(usize, &[f64]) -> Result<Stats, DetectError>,
) -> Option<Result<(), DetectError>> {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU supports AVX2 (checked just above).
        return unsafe { run_kernel_avx2(model, data, width, out, slow) };
    }
    run_kernel_any(model, data, width, out, slow)
}

/// [`run_kernel_any`] compiled with AVX2 enabled.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn run_kernel_avx2(
    model: &PcaModel,
    data: &[f64],
    width: usize,
    out: &mut Vec<Stats>,
    slow: impl FnMut(usize, &[f64]) -> Result<Stats, DetectError>,
) -> Option<Result<(), DetectError>> {
    run_kernel_any(model, data, width, out, slow)
}

#[inline(always)]
fn run_kernel_any(
    model: &PcaModel,
    data: &[f64],
    width: usize,
    out: &mut Vec<Stats>,
    slow: impl FnMut(usize, &[f64]) -> Result<Stats, DetectError>,
) -> Option<Result<(), DetectError>> {
    macro_rules! dispatch {
        ($(($m:literal, $l:literal)),* $(,)?) => {
            match (model.kept.len(), model.inv_lambda.len()) {
                $(($m, $l) => Kernel::<$m, $l>::new(model).map(|k| k.run(model, data, width, out, slow)),)*
                _ => None,
            }
        };
    }
    dispatch!(
        (2, 1),
        (3, 1),
        (3, 2),
        (4, 1),
        (4, 2),
        (4, 3),
        (5, 1),
        (5, 2),
        (5, 3),
        (5, 4),
        (6, 1),
        (6, 2),
        (6, 3),
        (6, 4),
        (6, 5),
        (7, 1),
        (7, 2),
        (7, 3),
        (7, 4),
        (7, 5),
        (7, 6),
        (8, 1),
        (8, 2),
        (8, 3),
        (8, 4),
        (8, 5),
        (8, 6),
        (8, 7),
    )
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
            *zi = (v - mean[i]) * (1.0 / std[i]);
        }
        // t = P_pcᵀ z and r = P_resᵀ z (accumulated over i in order, as the batch kernel
        // does, so that every scoring path gives the same bits); T² = Σ t_k² / λ_k.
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
        let mut t2 = 0.0;
        for (tk, il) in t.iter().zip(&self.inv_lambda) {
            t2 += tk * tk * il;
        }
        // SPE = ‖(I − P Pᵀ) z‖² = ‖P_resᵀ z‖² (P_res has orthonormal columns): a sum of
        // squares, no cancellation when SPE is small. e = P_res r is kept for the
        // contributions.
        let mut spe = 0.0;
        for rj in r.iter() {
            spe += rj * rj;
        }
        for (i, ei) in e.iter_mut().enumerate() {
            let mut v = 0.0;
            for (p, rj) in self.pres[i * nr..(i + 1) * nr].iter().zip(r.iter()) {
                v += p * rj;
            }
            *ei = v;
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
        Ok(judge(lim, inv_limits(lim), self.rule(), spe, t2))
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
        let slow = |r: usize, row: &[f64]| self.score_row(row, scratch, Some(r + 1));
        if let Some(done) = run_kernel(self, data, width, out, slow) {
            return done;
        }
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

#[cfg(test)]
mod tests {
    use super::super::{Components, PcaConfig, ZeroVariance};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// Rows of `m` correlated variables (two latent factors plus noise).
    fn data(seed: u64, n: usize, m: usize) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let w: Vec<[f64; 2]> = (0..m)
            .map(|_| [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)])
            .collect();
        let mut out = Vec::with_capacity(n * m);
        for _ in 0..n {
            let f = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
            for (c, wc) in w.iter().enumerate() {
                out.push(
                    10.0 * c as f64
                        + wc[0] * f[0]
                        + wc[1] * f[1]
                        + 0.3 * rng.random_range(-1.0..1.0),
                );
            }
        }
        out
    }

    fn names(m: usize) -> Vec<String> {
        (0..m).map(|i| format!("x{i}")).collect()
    }

    /// The portable build of the batch kernel and the one `score_batch_into` runs on this
    /// CPU (AVX2 where available) give the same bits, for every compiled `(m, l)`.
    #[test]
    fn portable_and_dispatched_kernels_agree_bit_for_bit() {
        for m in 2..=8 {
            for l in 1..m {
                let train = data(m as u64 * 7 + l as u64, 60, m);
                // 4k + 3 rows: full blocks of four and a remainder.
                let test = data(500 + m as u64, 43, m);
                let model = PcaConfig {
                    components: Components::Fixed(l),
                    ..PcaConfig::default()
                }
                .fit(&train, &names(m))
                .unwrap();
                let mut scratch = model.scratch();
                let mut fast = Vec::new();
                model
                    .score_batch_into(&test, &mut scratch, &mut fast)
                    .unwrap();
                let mut portable = Vec::new();
                let slow =
                    |r: usize, row: &[f64]| model.score_row(row, &mut model.scratch(), Some(r + 1));
                super::run_kernel_any(&model, &test, m, &mut portable, slow)
                    .expect("a kernel is compiled for m <= 8")
                    .unwrap();
                assert_eq!(fast.len(), portable.len());
                for (a, b) in fast.iter().zip(&portable) {
                    assert_eq!(a.spe.to_bits(), b.spe.to_bits(), "m {m} l {l}");
                    assert_eq!(a.t2.to_bits(), b.t2.to_bits(), "m {m} l {l}");
                    assert_eq!(a.phi.to_bits(), b.phi.to_bits(), "m {m} l {l}");
                    assert_eq!(a.fault, b.fault);
                }
            }
        }
    }

    /// The compiled kernels (every `m ≤ 8`, every `l < m`) and the generic path
    /// (`m = 9`) give the same bits as scoring one row at a time.
    #[test]
    fn batch_kernels_equal_row_scoring_bit_for_bit() {
        for m in 2..=9 {
            for l in 1..m {
                let train = data(m as u64 * 31 + l as u64, 80, m);
                let test = data(1000 + m as u64, 50, m);
                let model = PcaConfig {
                    components: Components::Fixed(l),
                    ..PcaConfig::default()
                }
                .fit(&train, &names(m))
                .unwrap_or_else(|e| panic!("m={m} l={l}: {e}"));
                let batch = model.score_batch(&test).expect("batch");
                let mut s = model.scratch();
                for (r, x) in test.chunks_exact(m).enumerate() {
                    let one = model.score_into(x, &mut s).expect("row");
                    assert_eq!(one, batch[r], "m={m} l={l} row {r}");
                    assert_eq!(one.spe.to_bits(), batch[r].spe.to_bits());
                    assert_eq!(one.t2.to_bits(), batch[r].t2.to_bits());
                }
            }
        }
    }

    /// A dropped column is skipped by the kernel too; a bad row gives the error the row
    /// path gives, naming the 1-based row.
    #[test]
    fn batch_kernel_handles_dropped_columns_and_bad_rows() {
        let m = 5;
        let mut train = data(5, 60, m);
        for r in 0..60 {
            train[r * m + 2] = 4.0;
        }
        let model = PcaConfig {
            components: Components::Fixed(2),
            zero_variance: ZeroVariance::Drop,
            ..PcaConfig::default()
        }
        .fit(&train, &names(m))
        .expect("fit");
        assert_eq!(model.variables().len(), 4);
        let mut test = data(6, 20, m);
        let batch = model.score_batch(&test).expect("batch");
        let mut s = model.scratch();
        for (r, x) in test.chunks_exact(m).enumerate() {
            assert_eq!(model.score_into(x, &mut s).expect("row"), batch[r]);
        }
        test[7 * m + 1] = f64::NAN;
        let e = model.score_batch(&test).expect_err("NaN");
        assert!(e.to_string().contains("8"), "{e}");
        let want = model.score_row(&test[7 * m..8 * m], &mut s, Some(8));
        assert_eq!(e.to_string(), want.expect_err("NaN").to_string());
        // A NaN in the dropped column is ignored, as by the row path.
        test[7 * m + 1] = 0.5;
        test[3 * m + 2] = f64::NAN;
        assert!(model.score_batch(&test).is_ok());
        test[4 * m] = 1e300;
        let e = model.score_batch(&test).expect_err("overflow");
        assert!(e.to_string().contains("observation 5"), "{e}");
    }
}
