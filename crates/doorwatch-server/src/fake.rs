//! A deterministic stand-in diagnoser for tests and load benchmarks, used until (and
//! beside) the trained model: **not a diagnosis method**.
//!
//! Per stroke it fits `ĩ = a θ̃'' + b θ̃' + c` by least squares (finite-difference
//! derivatives, the stroke oriented by its net motion as DEVELOPERS.md prescribes),
//! which costs about what one pass of the real estimator costs; `passes` repeats the
//! fit to model a more expensive pipeline. The verdict is a simple rule on the mean
//! absolute current: `fault` when either stroke's mean |i| exceeds `current_limit_a`
//! (class `roller` if the opening stroke draws more, else `nut`), `healthy` otherwise,
//! `undetermined` when a fit is singular (e.g. a door that did not move).

use doorwatch::Operation;
use doorwatch::Stroke;
use doorwatch::diagnose::{Diagnoser, Diagnosis, Limits, OperationParams, StrokeParams, Verdict};

/// The fake diagnoser. `SPE = (max mean|i| / current_limit_a)²` against a limit of 1,
/// `T² = (mean of both strokes' mean|i| / current_limit_a)²` against 1, `φ = SPE + T²`
/// against 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FakeDiagnoser {
    /// Mean absolute current above which an operation is a fault, A.
    pub current_limit_a: f64,
    /// How many times to repeat the least-squares pass (cost model; at least 1).
    pub passes: usize,
}

impl Default for FakeDiagnoser {
    fn default() -> Self {
        FakeDiagnoser {
            current_limit_a: 2.0,
            passes: 1,
        }
    }
}

/// Least-squares fit of one stroke; `None` when singular.
fn fit(s: &Stroke) -> Option<StrokeParams> {
    let n = s.len();
    if n < 3 {
        return None;
    }
    let sign = if s.angle_rad[n - 1] >= s.angle_rad[0] {
        1.0
    } else {
        -1.0
    };
    // Normal equations of [θ'', θ', 1] · [a b c]ᵀ = i.
    let mut m = [[0.0_f64; 3]; 3];
    let mut v = [0.0_f64; 3];
    for k in 1..n - 1 {
        let (t0, t1, t2) = (s.time_s[k - 1], s.time_s[k], s.time_s[k + 1]);
        let (a0, a1, a2) = (
            sign * s.angle_rad[k - 1],
            sign * s.angle_rad[k],
            sign * s.angle_rad[k + 1],
        );
        let w1 = (a1 - a0) / (t1 - t0);
        let w2 = (a2 - a1) / (t2 - t1);
        let acc = 2.0 * (w2 - w1) / (t2 - t0);
        let vel = (a2 - a0) / (t2 - t0);
        let x = [acc, vel, 1.0];
        let y = sign * s.current_a[k];
        for r in 0..3 {
            for c in 0..3 {
                m[r][c] += x[r] * x[c];
            }
            v[r] += x[r] * y;
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    let scale = m[0][0] * m[1][1] * m[2][2];
    if !(d.is_finite() && scale.is_finite()) || d.abs() <= 1e-12 * scale.abs() || d == 0.0 {
        return None;
    }
    let mut sol = [0.0; 3];
    for (col, out) in sol.iter_mut().enumerate() {
        let mut mc = m;
        for r in 0..3 {
            mc[r][col] = v[r];
        }
        *out = det(&mc) / d;
    }
    Some(StrokeParams {
        j: sol[0],
        alpha: sol[1],
        beta: sol[2],
    })
}

fn mean_abs(x: &[f64]) -> f64 {
    x.iter().map(|v| v.abs()).sum::<f64>() / x.len().max(1) as f64
}

impl Diagnoser for FakeDiagnoser {
    fn diagnose(&self, op: &Operation) -> Diagnosis {
        let limits = Limits {
            spe: 1.0,
            t2: 1.0,
            phi: 2.0,
        };
        let mut params = None;
        for _ in 0..self.passes.max(1) {
            params = match (fit(&op.strokes.close), fit(&op.strokes.open)) {
                (Some(close), Some(open)) => Some(OperationParams { close, open }),
                _ => None,
            };
        }
        let base = Diagnosis {
            operation_id: op.operation_id.clone(),
            door_id: op.door_id.clone(),
            profile_s: op.profile_s,
            verdict: Verdict::Undetermined,
            class: "unknown".into(),
            reason: None,
            params,
            offsets: None,
            spe: None,
            t2: None,
            phi: None,
            limits,
            top_contributor: None,
            contributions: Vec::new(),
            rules: Vec::new(),
            method: "fake".into(),
        };
        let Some(p) = params else {
            return Diagnosis {
                reason: Some("a stroke could not be fitted (singular least squares)".into()),
                ..base
            };
        };
        let io = mean_abs(&op.strokes.open.current_a);
        let ic = mean_abs(&op.strokes.close.current_a);
        let spe = (io.max(ic) / self.current_limit_a).powi(2);
        let t2 = (0.5 * (io + ic) / self.current_limit_a).powi(2);
        let arr = p.to_array();
        let total: f64 = arr
            .iter()
            .map(|v| v.abs())
            .sum::<f64>()
            .max(f64::MIN_POSITIVE);
        let contributions: Vec<(String, f64)> = OperationParams::NAMES
            .iter()
            .zip(arr)
            .map(|(n, v)| (n.to_string(), v.abs() / total))
            .collect();
        let top = contributions
            .iter()
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(n, _)| n.clone());
        let fault = spe > limits.spe;
        Diagnosis {
            verdict: if fault {
                Verdict::Fault
            } else {
                Verdict::Healthy
            },
            class: if !fault {
                "normal".into()
            } else if io > ic {
                "roller".into()
            } else {
                "nut".into()
            },
            offsets: Some(arr.map(|v| v - 1.0)),
            spe: Some(spe),
            t2: Some(t2),
            phi: Some(spe + t2),
            top_contributor: top,
            contributions,
            rules: if fault {
                vec![format!(
                    "mean |i| {:.3} A > {} A",
                    io.max(ic),
                    self.current_limit_a
                )]
            } else {
                Vec::new()
            },
            ..base
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use doorwatch::Strokes;

    fn stroke(j: f64, alpha: f64, beta: f64, sign: f64) -> Stroke {
        let n = 400;
        let time_s: Vec<f64> = (0..n).map(|k| k as f64 * 1e-3).collect();
        // θ = 10t³ + 3t², θ' = 30t² + 6t, θ'' = 60t + 6.
        let angle: Vec<f64> = time_s
            .iter()
            .map(|t| 10.0 * t * t * t + 3.0 * t * t)
            .collect();
        let current: Vec<f64> = time_s
            .iter()
            .map(|t| j * (60.0 * t + 6.0) + alpha * (30.0 * t * t + 6.0 * t) + beta)
            .collect();
        Stroke {
            current_a: current.iter().map(|i| sign * i).collect(),
            angle_rad: angle.iter().map(|a| sign * a).collect(),
            voltage_v: vec![24.0; n],
            time_s,
        }
    }

    #[test]
    fn recovers_the_parameters_of_a_noise_free_stroke_in_either_direction() {
        for sign in [1.0, -1.0] {
            let p = fit(&stroke(0.02, 0.3, 0.7, sign)).expect("regular");
            assert!((p.j - 0.02).abs() < 1e-4, "{p:?}");
            assert!((p.alpha - 0.3).abs() < 1e-4, "{p:?}");
            assert!((p.beta - 0.7).abs() < 1e-4, "{p:?}");
        }
    }

    #[test]
    fn verdict_follows_the_current_and_a_still_door_is_undetermined() {
        let f = FakeDiagnoser::default();
        let mut op = Operation {
            operation_id: "1".into(),
            door_id: "T01-D1".into(),
            profile_s: 3.0,
            label: None,
            started_at: None,
            ambient_c: None,
            strokes: Strokes {
                open: stroke(0.02, 0.3, 0.7, 1.0),
                close: stroke(0.02, 0.3, 0.7, -1.0),
            },
        };
        assert_eq!(f.diagnose(&op).verdict, Verdict::Healthy);
        op.strokes.open = stroke(0.02, 0.3, 5.0, 1.0);
        let d = f.diagnose(&op);
        assert_eq!((d.verdict, d.class.as_str()), (Verdict::Fault, "roller"));
        op.strokes.close.angle_rad = vec![0.0; 400];
        assert_eq!(f.diagnose(&op).verdict, Verdict::Undetermined);
    }
}
