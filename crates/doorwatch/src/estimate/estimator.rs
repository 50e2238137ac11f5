//! The stroke estimator ([`Estimator`]): orientation, uniform-sampling check, motion
//! window, LIF rows folded into per-block least-squares sums, the solvers (`ls`, `iv`,
//! `rls`) and every diagnostic of a stroke and of an operation.
//!
//! About 870 lines, over the ~800 of the project rule: it is one method — the solvers
//! share the per-block sums and the diagnostics are computed from the same blocks — and
//! its unit tests are in `estimator/tests.rs`.

use super::rls::Rls;
use super::window::{motion_segments, time_segment};
use super::{EstimateConfig, EstimateError, Solver, Window};
use super::{OperationParams, StrokeParams};
use crate::dataset::{Direction, Operation, Stroke};
use crate::signal::lif::{Lif, RowSums, uniform_period};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Per-block sums of the regression: `M = Σ z φᵀ` (3×3, row-major) then `m = Σ z y`.
type Block = [f64; 12];

/// `P0 = RLS_P0 · I` of the RLS solver, in column-scaled units (unit column norms).
const RLS_P0: f64 = 1e12;

/// Caller-owned scratch buffers of [`Estimator::estimate`]. Reuse one per thread: after
/// the first strokes have grown its buffers, estimation does not allocate.
#[derive(Debug, Default, Clone)]
pub struct Scratch {
    segments: Vec<(usize, usize)>,
    smooth: Vec<f64>,
    blocks: Vec<Block>,
    /// LIF rows of all segments, concatenated: Γ2θ, Γ1θ, Γ0i, and for IV Γ2θs, Γ1θs.
    rows: [Vec<f64>; 5],
    /// Work space of the LIF.
    work: Vec<f64>,
}

impl Scratch {
    /// Empty buffers (they grow to the largest stroke seen).
    pub fn new() -> Self {
        Self::default()
    }
}

/// Fit diagnostics of one stroke.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Diagnostics {
    /// The solver used.
    pub solver: Solver,
    /// The window used.
    pub window: Window,
    /// The LIF window `L`, samples.
    pub lif_window: usize,
    /// The (mean) sample period `Ts`, s.
    pub sample_period_s: f64,
    /// Orientation `s = sign(θ_end − θ_start)`: `+1` when the recorded angle increases.
    pub orientation: f64,
    /// Peak speed of the stroke in its net direction (centred difference over
    /// `speed_span_s`), rad/s.
    pub peak_speed: f64,
    /// Number of motion segments (or time windows) that gave rows.
    pub segments: usize,
    /// Regression rows used.
    pub rows: usize,
    /// Time of the first sample in the support of the first row, s after the first sample.
    pub start_s: f64,
    /// Time of the last row, s after the first sample.
    pub end_s: f64,
    /// RMS of the residual `Γ2 θ − φᵀx`, rad (the units of `Γ2 θ`).
    pub residual_rms: f64,
    /// Coefficient of determination of the regression, `1 − RSS/TSS`.
    pub r2: f64,
    /// Condition number of the column-scaled normal matrix `D ΦᵀΦ D` (unit diagonal).
    pub condition: f64,
    /// Standard error of `J`.
    pub se_j: f64,
    /// Standard error of `α`.
    pub se_alpha: f64,
    /// Standard error of `β`.
    pub se_beta: f64,
    /// `condition ≤ max_condition`: the window excites all three parameters.
    pub identifiable: bool,
}

/// The estimate of one stroke: the parameters and how well they are determined.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StrokeEstimate {
    /// `J`, `α`, `β` (in the oriented frame: `β > 0` opposes motion).
    pub params: StrokeParams,
    /// Fit diagnostics.
    pub diagnostics: Diagnostics,
}

/// The estimates of both strokes of an operation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OperationEstimate {
    /// The opening stroke.
    pub open: StrokeEstimate,
    /// The closing stroke.
    pub close: StrokeEstimate,
}

impl OperationEstimate {
    /// The six parameters (Table 2 order via [`OperationParams::to_array`]).
    pub fn params(&self) -> OperationParams {
        OperationParams {
            close: self.close.params,
            open: self.open.params,
        }
    }

    /// The estimate of one direction.
    pub fn get(&self, d: Direction) -> &StrokeEstimate {
        match d {
            Direction::Open => &self.open,
            Direction::Close => &self.close,
        }
    }

    /// True when both strokes are identifiable.
    pub fn identifiable(&self) -> bool {
        self.open.diagnostics.identifiable && self.close.diagnostics.identifiable
    }
}

/// A validated estimation plan: built once from an [`EstimateConfig`], then used for any
/// number of strokes (it is `Send + Sync`; give each thread its own [`Scratch`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Estimator {
    config: EstimateConfig,
}

/// Sums of one pass over the rows.
struct Totals {
    /// `Σ z φᵀ` (= `ΦᵀΦ` for LS and RLS).
    m: Matrix3<f64>,
    /// `Σ z y`.
    my: Vector3<f64>,
    /// `ΦᵀΦ`.
    ata: Matrix3<f64>,
    /// `Φᵀy`.
    aty: Vector3<f64>,
    /// Diagonal of `ZᵀZ` (IV).
    zz: Vector3<f64>,
    yy: f64,
    rows: usize,
    first_k: usize,
    last_k: usize,
    segments: usize,
}

impl Estimator {
    /// Validates `config` ([`EstimateConfig::check`]) and builds the plan.
    pub fn new(config: EstimateConfig) -> Result<Self, EstimateError> {
        config.check()?;
        Ok(Self { config })
    }

    /// The settings.
    pub fn config(&self) -> &EstimateConfig {
        &self.config
    }

    /// Estimates `J`, `α`, `β` of one stroke (see the module docs for the method).
    pub fn estimate(
        &self,
        stroke: &Stroke,
        scratch: &mut Scratch,
    ) -> Result<StrokeEstimate, EstimateError> {
        self.estimate_slices(
            &stroke.time_s,
            &stroke.current_a,
            &stroke.angle_rad,
            scratch,
        )
    }

    /// Estimates both strokes of an operation; an error names the stroke.
    pub fn estimate_operation(
        &self,
        op: &Operation,
        scratch: &mut Scratch,
    ) -> Result<OperationEstimate, EstimateError> {
        let one = |d: Direction, scratch: &mut Scratch| {
            self.estimate(op.strokes.get(d), scratch)
                .map_err(|e| EstimateError::InStroke {
                    direction: d,
                    source: Box::new(e),
                })
        };
        Ok(OperationEstimate {
            open: one(Direction::Open, scratch)?,
            close: one(Direction::Close, scratch)?,
        })
    }

    /// Estimates from the raw columns: time (s), motor current (A), shaft angle (rad).
    pub fn estimate_slices(
        &self,
        time: &[f64],
        current: &[f64],
        angle: &[f64],
        scratch: &mut Scratch,
    ) -> Result<StrokeEstimate, EstimateError> {
        let cfg = &self.config;
        check_columns(time, current, angle)?;
        let n = time.len();
        let ts = uniform_period(time, cfg.max_jitter)?;
        if cfg.lif_window.is_none() {
            span_fits("LIF window", cfg.lif_span_s, ts, n)?;
        }
        span_fits("speed span", cfg.speed_span_s, ts, n)?;
        let l = cfg.lif_window_for(ts);
        let lif = Lif::new(l, ts)?;
        let net = angle[n - 1] - angle[0];
        if net == 0.0 {
            return Err(EstimateError::NoMotion {
                net_motion: net,
                peak_speed: 0.0,
            });
        }
        let s = net.signum();
        let peak = motion_segments(
            angle,
            s,
            ts,
            cfg.motion_threshold,
            cfg.speed_span_s,
            cfg.end_zone,
            &mut scratch.segments,
        );
        if peak.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(EstimateError::NoMotion {
                net_motion: net,
                peak_speed: peak,
            });
        }
        if let Some((a_s, b_s)) = cfg.window.interval() {
            scratch.segments.clear();
            scratch.segments.push(time_segment(time, ts, a_s, b_s));
        }
        let need = l.saturating_mul(2).saturating_add(cfg.min_rows);
        let longest = scratch
            .segments
            .iter()
            .map(|&(a, b)| b - a)
            .max()
            .unwrap_or(0);
        if scratch
            .segments
            .iter()
            .map(|&(a, b)| lif.rows_in(b - a))
            .sum::<usize>()
            < cfg.min_rows
        {
            return Err(EstimateError::TooShort {
                window: cfg.window,
                samples: longest,
                needed: need,
                lif_window: l,
            });
        }
        let block_rows = 4 * l;
        let iv = cfg.solver == Solver::Iv;
        if iv {
            let h = ((cfg.iv_smoothing * l as f64 / 2.0).round() as usize).max(1);
            smooth_angle(angle, h, &mut scratch.smooth);
        }
        let tot = if cfg.solver == Solver::Ls {
            accumulate_ls(&lif, angle, current, s, block_rows, scratch)
        } else {
            accumulate(&lif, angle, current, s, block_rows, iv, scratch)
        };
        if tot.rows < cfg.min_rows {
            return Err(EstimateError::TooShort {
                window: cfg.window,
                samples: longest,
                needed: need,
                lif_window: l,
            });
        }
        self.solve(&lif, ts, s, peak, time, &tot, scratch)
    }

    #[allow(clippy::too_many_arguments)]
    fn solve(
        &self,
        lif: &Lif,
        ts: f64,
        s: f64,
        peak: f64,
        time: &[f64],
        tot: &Totals,
        scratch: &Scratch,
    ) -> Result<StrokeEstimate, EstimateError> {
        let cfg = &self.config;
        // Column scaling of Φ (unit-diagonal normal matrix).
        let dphi = inv_sqrt_diag(&tot.ata).ok_or_else(|| EstimateError::Singular {
            reason: "a regressor is identically zero over the window".into(),
        })?;
        let ns = scale(&tot.ata, &dphi, &dphi);
        let condition = condition_number(&ns);
        // Solve `A x = b` with `A = D_z M D_φ` scaled.
        let (dz, a_inv_scaled) = match cfg.solver {
            Solver::Ls | Solver::Rls => {
                let inv = ns.cholesky().map(|c| c.inverse()).ok_or_else(|| {
                    EstimateError::Singular {
                        reason: format!(
                            "the normal matrix is not positive definite (condition {condition:.3e})"
                        ),
                    }
                })?;
                (dphi, inv)
            }
            Solver::Iv => {
                let dz = Vector3::new(
                    1.0 / tot.zz[0].sqrt(),
                    1.0 / tot.zz[1].sqrt(),
                    1.0 / tot.zz[2].sqrt(),
                );
                if !dz.iter().all(|v| v.is_finite()) {
                    return Err(EstimateError::Singular {
                        reason: "an instrument is identically zero over the window".into(),
                    });
                }
                let ms = scale(&tot.m, &dz, &dphi);
                let inv = ms.try_inverse().ok_or_else(|| EstimateError::Singular {
                    reason: "the instrument matrix ZᵀΦ is singular".into(),
                })?;
                (dz, inv)
            }
        };
        // A⁻¹ = D_φ (D_z A D_φ)⁻¹ D_z.
        let a_inv = scale(&a_inv_scaled, &dphi, &dz);
        let x = match cfg.solver {
            Solver::Ls | Solver::Iv => a_inv * tot.my,
            Solver::Rls => {
                let mut rls = Rls::new(RLS_P0, cfg.forgetting);
                let [g2, g1, g0, ..] = &scratch.rows;
                let (c0, c1) = (s * dphi[0], -s * dphi[1]);
                for j in 0..tot.rows {
                    rls.update([c0 * g0[j], c1 * g1[j], dphi[2]], s * g2[j]);
                }
                let w = rls.estimate();
                Vector3::new(w[0] * dphi[0], w[1] * dphi[1], w[2] * dphi[2])
            }
        };
        if !x.iter().all(|v| v.is_finite()) {
            return Err(EstimateError::Singular {
                reason: format!("the solution is not finite (condition {condition:.3e})"),
            });
        }
        if x[0].partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            return Err(EstimateError::NotPhysical {
                b1: x[0],
                condition,
            });
        }
        let n = tot.rows as f64;
        let rss = (tot.yy - 2.0 * x.dot(&tot.aty) + (tot.ata * x).dot(&x)).max(0.0);
        let sy = tot.aty[2];
        let tss = tot.yy - sy * sy / n;
        let r2 = if tss > 0.0 {
            1.0 - rss / tss
        } else if rss == 0.0 {
            1.0
        } else {
            0.0
        };
        // Standard errors: block (cluster) sandwich A⁻¹ S A⁻ᵀ over blocks of 4L rows,
        // longer than the 2L+1-row correlation of overlapping LIF windows.
        let g = scratch.blocks.len();
        let cov = if g >= 2 {
            let mut sm = Matrix3::<f64>::zeros();
            for b in &scratch.blocks {
                let mb = Matrix3::from_row_slice(&b[..9]);
                let gb = Vector3::new(b[9], b[10], b[11]) - mb * x;
                sm += gb * gb.transpose();
            }
            a_inv * sm * a_inv.transpose() * (g as f64 / (g as f64 - 1.0))
        } else {
            let inv = scale(
                &ns.try_inverse().unwrap_or_else(Matrix3::zeros),
                &dphi,
                &dphi,
            );
            inv * (rss / (n - 3.0).max(1.0))
        };
        let kt = cfg.torque_constant;
        let t2 = lif.gamma0_d();
        let (b1, a1, c2) = (x[0], x[1], x[2]);
        let params = StrokeParams {
            j: kt / b1,
            alpha: kt * a1 / b1,
            beta: -kt * c2 / (t2 * b1),
        };
        let grads = [
            Vector3::new(-kt / (b1 * b1), 0.0, 0.0),
            Vector3::new(-kt * a1 / (b1 * b1), kt / b1, 0.0),
            Vector3::new(kt * c2 / (t2 * b1 * b1), 0.0, -kt / (t2 * b1)),
        ];
        let se = grads.map(|gr| (gr.dot(&(cov * gr))).max(0.0).sqrt());
        let t0 = time[0];
        let l = lif.window();
        let diagnostics = Diagnostics {
            solver: cfg.solver,
            window: cfg.window,
            lif_window: l,
            sample_period_s: ts,
            orientation: s,
            peak_speed: peak,
            segments: tot.segments,
            rows: tot.rows,
            start_s: time[tot.first_k - 2 * l] - t0,
            end_s: time[tot.last_k] - t0,
            residual_rms: (rss / n).sqrt(),
            r2,
            condition,
            se_j: se[0],
            se_alpha: se[1],
            se_beta: se[2],
            identifiable: condition <= cfg.max_condition,
        };
        let all_finite = [params.j, params.alpha, params.beta]
            .iter()
            .chain(&se)
            .chain(&[diagnostics.residual_rms, r2, condition])
            .all(|v| v.is_finite());
        if !all_finite {
            return Err(EstimateError::Singular {
                reason: format!("the estimate is not finite (condition {condition:.3e})"),
            });
        }
        Ok(StrokeEstimate {
            params,
            diagnostics,
        })
    }
}

/// Checks that `span_s` covers at most as many sample periods `ts` as the stroke has
/// samples `n`, before any sample count is derived from it (the counts then fit `usize`
/// with room to double).
fn span_fits(what: &'static str, span_s: f64, ts: f64, n: usize) -> Result<(), EstimateError> {
    let periods = span_s / ts;
    if periods.is_finite() && periods <= n as f64 {
        return Ok(());
    }
    Err(EstimateError::SpanTooLong {
        what,
        span_s,
        sample_period_s: ts,
        periods,
        samples: n,
    })
}

/// Checks equal lengths and finite current and angle; names the first bad sample.
fn check_columns(time: &[f64], current: &[f64], angle: &[f64]) -> Result<(), EstimateError> {
    let n = time.len();
    for (name, col) in [("current_a", current), ("angle_rad", angle)] {
        if col.len() != n {
            return Err(EstimateError::Input {
                message: format!(
                    "column `{name}` has {} samples but `time_s` has {n}",
                    col.len()
                ),
            });
        }
        // Branch-free pass first; locate the sample only when one is bad.
        // `v·0` is NaN exactly when `v` is not finite: a lane-wise sum finds any.
        let mut acc = [0.0f64; 4];
        let chunks = col.chunks_exact(4);
        let rest = chunks.remainder();
        for c in chunks {
            for l in 0..4 {
                acc[l] += c[l] * 0.0;
            }
        }
        let bad = !(acc.iter().sum::<f64>() == 0.0) | rest.iter().any(|v| !v.is_finite());
        if let Some(k) = col.iter().position(|v| bad && !v.is_finite()) {
            return Err(EstimateError::Input {
                message: format!(
                    "sample {k}: `{name}` is {}, expected a finite number",
                    col[k]
                ),
            });
        }
    }
    Ok(())
}

/// `1/sqrt(diag(m))`, `None` if a diagonal entry is not positive.
fn inv_sqrt_diag(m: &Matrix3<f64>) -> Option<Vector3<f64>> {
    let d = Vector3::new(m[(0, 0)], m[(1, 1)], m[(2, 2)]);
    if d.iter().all(|&v| v > 0.0 && v.is_finite()) {
        Some(d.map(|v| 1.0 / v.sqrt()))
    } else {
        None
    }
}

/// `diag(l) · m · diag(r)`.
fn scale(m: &Matrix3<f64>, l: &Vector3<f64>, r: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::from_fn(|i, j| l[i] * m[(i, j)] * r[j])
}

/// `λmax/λmin` of a symmetric matrix; infinite when `λmin ≤ 0`.
fn condition_number(m: &Matrix3<f64>) -> f64 {
    let ev = m.symmetric_eigenvalues();
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &v in ev.iter() {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > 0.0 { hi / lo } else { f64::INFINITY }
}

/// Centred moving average of the angle over `2h + 1` samples, the window shrinking
/// symmetrically at the ends; offset by `θ_0` (the LIF outputs of an angle do not depend
/// on a constant).
fn smooth_angle(angle: &[f64], h: usize, out: &mut Vec<f64>) {
    let n = angle.len();
    out.clear();
    out.resize(n, 0.0);
    let a0 = angle[0];
    let x = |k: usize| angle[k] - a0;
    if n < 2 * h + 1 {
        out.copy_from_slice(angle);
        out.iter_mut().for_each(|v| *v -= a0);
        return;
    }
    // Edges: shrinking symmetric windows.
    for k in 0..h {
        let w = k;
        let s: f64 = (k - w..=k + w).map(x).sum();
        out[k] = s / (2 * w + 1) as f64;
        let kk = n - 1 - k;
        let s: f64 = (kk - w..=kk + w).map(x).sum();
        out[kk] = s / (2 * w + 1) as f64;
    }
    let inv = 1.0 / (2 * h + 1) as f64;
    let mut s: f64 = (0..=2 * h).map(x).sum();
    out[h] = s * inv;
    for (k, o) in out.iter_mut().enumerate().take(n - h).skip(h + 1) {
        s += x(k + h) - x(k - h - 1);
        *o = s * inv;
    }
}

/// Fills the LIF rows of every segment into `scratch.rows` (one O(1)-per-sample pass),
/// then sums the normal equations block by block (blocks of `block_rows` rows, lane-wise
/// so that the sums vectorise). `iv`: also the instruments `z = (Γ2 θs, −Γ1 θs, 1)` of the
/// smoothed angle in `scratch.smooth`. Oriented: `φ = (s Γ0 i, −s Γ1 θ, 1)`, `y = s Γ2 θ`.
fn accumulate(
    lif: &Lif,
    angle: &[f64],
    current: &[f64],
    s: f64,
    block_rows: usize,
    iv: bool,
    scratch: &mut Scratch,
) -> Totals {
    let Scratch {
        segments,
        smooth,
        blocks,
        rows,
        work,
    } = scratch;
    let total: usize = segments.iter().map(|&(a, b)| lif.rows_in(b - a)).sum();
    let used = if iv { 5 } else { 3 };
    for v in rows.iter_mut().take(used) {
        if v.len() < total {
            v.resize(total, 0.0);
        }
    }
    let (mut first_k, mut last_k, mut nseg, mut at) = (0usize, 0usize, 0usize, 0usize);
    for &(a, b) in segments.iter() {
        let n = lif.rows_in(b - a);
        if n == 0 {
            continue;
        }
        if nseg == 0 {
            first_k = a + 2 * lif.window();
        }
        last_k = b - 1;
        nseg += 1;
        let [g2, g1, g0, h2, h1] = rows;
        let r = at..at + n;
        if iv {
            lif.fill_rows_with_reference(
                angle,
                current,
                smooth,
                a..b,
                work,
                [&mut g2[r.clone()], &mut g1[r.clone()], &mut g0[r.clone()]],
                [&mut h2[r.clone()], &mut h1[r]],
            );
        } else {
            lif.fill_rows(
                angle,
                current,
                a..b,
                work,
                &mut g2[r.clone()],
                &mut g1[r.clone()],
                &mut g0[r],
            );
        }
        at += n;
    }
    blocks.clear();
    let mut global = [0.0; 20];
    let [g2, g1, g0, h2, h1] = rows;
    let mut start = 0;
    while start < total {
        let end = (start + block_rows).min(total);
        let r = start..end;
        let blk = if iv {
            let q = iv_sums(
                &g2[r.clone()],
                &g1[r.clone()],
                &g0[r.clone()],
                &h2[r.clone()],
                &h1[r],
            );
            for (gq, v) in global.iter_mut().zip(&q) {
                *gq += v;
            }
            // M = Σ z φᵀ (rows z1, z2, 1; columns p1, p2, 1), then m = Σ z y.
            [
                q[0],
                -q[1],
                s * q[2],
                -q[3],
                q[4],
                -s * q[5],
                s * q[6],
                -s * q[7],
                q[19],
                q[8],
                -q[9],
                s * q[10],
            ]
        } else {
            let q = ls_sums(&g2[r.clone()], &g1[r.clone()], &g0[r]);
            for (gq, v) in global.iter_mut().zip(&q) {
                *gq += v;
            }
            [
                q[0],
                -q[1],
                s * q[2],
                -q[1],
                q[3],
                -s * q[4],
                s * q[2],
                -s * q[4],
                q[9],
                q[5],
                -q[6],
                s * q[7],
            ]
        };
        blocks.push(blk);
        start = end;
    }
    let (m, my) = sum_blocks(blocks);
    let n = total as f64;
    let q = &global;
    let (ata, aty, yy, zz) = if iv {
        let (s1, s2, sy) = (s * q[6], -s * q[7], s * q[10]);
        (
            Matrix3::new(q[11], -q[12], s1, -q[12], q[13], s2, s1, s2, n),
            Vector3::new(q[14], -q[15], sy),
            q[16],
            Vector3::new(q[17], q[18], n),
        )
    } else {
        (m, my, q[8], Vector3::new(q[0], q[3], n))
    };
    Totals {
        m,
        my,
        ata,
        aty,
        zz,
        yy,
        rows: total,
        first_k,
        last_k,
        segments: nseg,
    }
}

/// The `ls` solver's sums in one fused pass ([`Lif::fold_row_sums`]): the rows of every
/// segment go straight into per-block sums `Σ_b φ φᵀ`, `Σ_b φ y` (blocks of `block_rows`
/// rows over the concatenated segments, as in [`accumulate`]) and are never stored; the
/// block-sandwich standard errors need nothing else (`g_b = Σ_b φ y − (Σ_b φ φᵀ) x`).
fn accumulate_ls(
    lif: &Lif,
    angle: &[f64],
    current: &[f64],
    s: f64,
    block_rows: usize,
    scratch: &mut Scratch,
) -> Totals {
    let Scratch {
        segments,
        blocks,
        work,
        ..
    } = scratch;
    blocks.clear();
    let (mut first_k, mut last_k, mut nseg, mut total) = (0usize, 0usize, 0usize, 0usize);
    let mut cur = RowSums::default();
    let mut yy = 0.0;
    let push = |q: &RowSums, blocks: &mut Vec<Block>| {
        blocks.push([
            q.xx,
            -q.xv,
            s * q.x,
            -q.xv,
            q.vv,
            -s * q.v,
            s * q.x,
            -s * q.v,
            q.n as f64,
            q.xy,
            -q.vy,
            s * q.y,
        ]);
    };
    for &(a, b) in segments.iter() {
        let n = lif.rows_in(b - a);
        if n == 0 {
            continue;
        }
        if nseg == 0 {
            first_k = a + 2 * lif.window();
        }
        last_k = b - 1;
        nseg += 1;
        total += n;
        let first = block_rows - cur.n;
        lif.fold_row_sums(angle, current, a..b, work, first, block_rows, |g| {
            cur.xx += g.xx;
            cur.xv += g.xv;
            cur.x += g.x;
            cur.vv += g.vv;
            cur.v += g.v;
            cur.xy += g.xy;
            cur.vy += g.vy;
            cur.y += g.y;
            cur.yy += g.yy;
            cur.n += g.n;
            if cur.n == block_rows {
                yy += cur.yy;
                push(&cur, blocks);
                cur = RowSums::default();
            }
        });
    }
    if cur.n > 0 {
        yy += cur.yy;
        push(&cur, blocks);
    }
    let (m, my) = sum_blocks(blocks);
    Totals {
        m,
        my,
        ata: m,
        aty: my,
        zz: Vector3::new(m[(0, 0)], m[(1, 1)], total as f64),
        yy,
        rows: total,
        first_k,
        last_k,
        segments: nseg,
    }
}

/// Lane-wise sums of one block of least-squares rows:
/// `[Σg0², Σg0g1, Σg0, Σg1², Σg1, Σg0g2, Σg1g2, Σg2, Σg2², n]`.
fn ls_sums(g2: &[f64], g1: &[f64], g0: &[f64]) -> [f64; 10] {
    let n = g0.len();
    let (g1, g2) = (&g1[..n], &g2[..n]);
    let mut a = [[0.0f64; LANES]; 9];
    let c = n / LANES * LANES;
    let mut i = 0;
    while i < c {
        for l in 0..LANES {
            let (x, v, y) = (g0[i + l], g1[i + l], g2[i + l]);
            a[0][l] += x * x;
            a[1][l] += x * v;
            a[2][l] += x;
            a[3][l] += v * v;
            a[4][l] += v;
            a[5][l] += x * y;
            a[6][l] += v * y;
            a[7][l] += y;
            a[8][l] += y * y;
        }
        i += LANES;
    }
    let mut out = [0.0; 10];
    for (o, lanes) in out.iter_mut().zip(&a) {
        *o = lanes.iter().sum();
    }
    for j in c..n {
        let (x, v, y) = (g0[j], g1[j], g2[j]);
        for (o, t) in out
            .iter_mut()
            .zip([x * x, x * v, x, v * v, v, x * y, v * y, y, y * y])
        {
            *o += t;
        }
    }
    out[9] = n as f64;
    out
}

/// Lane-wise sums of one block of instrumental-variable rows: `[Σh2g0, Σh2g1, Σh2,
/// Σh1g0, Σh1g1, Σh1, Σg0, Σg1, Σh2g2, Σh1g2, Σg2, Σg0², Σg0g1, Σg1², Σg0g2, Σg1g2,
/// Σg2², Σh2², Σh1², n]`.
fn iv_sums(g2: &[f64], g1: &[f64], g0: &[f64], h2: &[f64], h1: &[f64]) -> [f64; 20] {
    let n = g0.len();
    let (g1, g2, h2, h1) = (&g1[..n], &g2[..n], &h2[..n], &h1[..n]);
    let terms = |x: f64, v: f64, y: f64, z: f64, w: f64| {
        [
            z * x,
            z * v,
            z,
            w * x,
            w * v,
            w,
            x,
            v,
            z * y,
            w * y,
            y,
            x * x,
            x * v,
            v * v,
            x * y,
            v * y,
            y * y,
            z * z,
            w * w,
        ]
    };
    let mut a = [[0.0f64; 2]; 19];
    let c = n / 2 * 2;
    let mut i = 0;
    while i < c {
        for l in 0..2 {
            let t = terms(g0[i + l], g1[i + l], g2[i + l], h2[i + l], h1[i + l]);
            for (al, tv) in a.iter_mut().zip(t) {
                al[l] += tv;
            }
        }
        i += 2;
    }
    let mut out = [0.0; 20];
    for (o, lanes) in out.iter_mut().zip(&a) {
        *o = lanes[0] + lanes[1];
    }
    for j in c..n {
        let t = terms(g0[j], g1[j], g2[j], h2[j], h1[j]);
        for (o, tv) in out.iter_mut().zip(t) {
            *o += tv;
        }
    }
    out[19] = n as f64;
    out
}

/// Independent partial sums per quantity (lets the compiler vectorise the block sums).
const LANES: usize = 4;

fn sum_blocks(blocks: &[Block]) -> (Matrix3<f64>, Vector3<f64>) {
    let mut t = [0.0; 12];
    for b in blocks {
        for (a, v) in t.iter_mut().zip(b) {
            *a += v;
        }
    }
    (
        Matrix3::from_row_slice(&t[..9]),
        Vector3::new(t[9], t[10], t[11]),
    )
}

#[cfg(test)]
mod tests;
