/// Recursive least squares with exponential forgetting (covariance form), for three
/// parameters — the paper's solver of eq. (6) ("recursive least square method with fast
/// convergence rate", section 3.1).
///
/// With rows `φ_k` and targets `y_k`, each update is
///
/// ```text
/// g_k = P_{k−1} φ_k / (λ + φ_kᵀ P_{k−1} φ_k)
/// x_k = x_{k−1} + g_k (y_k − φ_kᵀ x_{k−1})
/// P_k = (P_{k−1} − g_k φ_kᵀ P_{k−1}) / λ
/// ```
///
/// which minimises `Σ_j λ^{k−j} (y_j − φ_jᵀ x)² + λ^k (x − x_0)ᵀ P_0⁻¹ (x − x_0)`. With
/// `λ = 1` and a large `P_0 = p0·I` it equals batch least squares up to the prior term
/// (relative effect about `cond / p0` when the rows are scaled to unit column norm). `P`
/// is kept symmetric (`P − (Pφ)(Pφ)ᵀ/(λ + φᵀPφ)`). O(1) per row, no allocation: suitable
/// for streaming. The effective memory is `1/(1 − λ)` rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rls {
    x: [f64; 3],
    p: [[f64; 3]; 3],
    lambda: f64,
    rows: usize,
}

impl Rls {
    /// A fresh filter: `x_0 = 0`, `P_0 = p0·I`, forgetting factor `lambda` in (0, 1].
    pub fn new(p0: f64, lambda: f64) -> Self {
        let mut p = [[0.0; 3]; 3];
        for (i, row) in p.iter_mut().enumerate() {
            row[i] = p0;
        }
        Self {
            x: [0.0; 3],
            p,
            lambda,
            rows: 0,
        }
    }

    /// Processes one row `y = φᵀ x + e`.
    #[inline]
    pub fn update(&mut self, phi: [f64; 3], y: f64) {
        let p = &self.p;
        let pf = [
            p[0][0] * phi[0] + p[0][1] * phi[1] + p[0][2] * phi[2],
            p[1][0] * phi[0] + p[1][1] * phi[1] + p[1][2] * phi[2],
            p[2][0] * phi[0] + p[2][1] * phi[1] + p[2][2] * phi[2],
        ];
        let denom = self.lambda + phi[0] * pf[0] + phi[1] * pf[1] + phi[2] * pf[2];
        let err = y - (phi[0] * self.x[0] + phi[1] * self.x[1] + phi[2] * self.x[2]);
        let inv = 1.0 / denom;
        for (x, p) in self.x.iter_mut().zip(pf) {
            *x += p * inv * err;
        }
        let il = 1.0 / self.lambda;
        for i in 0..3 {
            for j in i..3 {
                let v = (self.p[i][j] - pf[i] * pf[j] * inv) * il;
                self.p[i][j] = v;
                self.p[j][i] = v;
            }
        }
        self.rows += 1;
    }

    /// The current estimate.
    pub fn estimate(&self) -> [f64; 3] {
        self.x
    }

    /// The current `P` (proportional to the parameter covariance).
    pub fn covariance(&self) -> [[f64; 3]; 3] {
        self.p
    }

    /// Rows processed.
    pub fn rows(&self) -> usize {
        self.rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_exact_parameters_and_tracks_a_change() {
        let truth = [2.0, -0.5, 0.25];
        let mut r = Rls::new(1e8, 1.0);
        for k in 0..200 {
            let t = k as f64 * 0.01;
            let phi = [(11.0 * t).sin(), (37.0 * t).cos(), 1.0];
            let y = phi.iter().zip(truth).map(|(a, b)| a * b).sum();
            r.update(phi, y);
        }
        for (a, b) in r.estimate().iter().zip(truth) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
        // With forgetting the filter follows a parameter change; without, it averages.
        let changed = [3.0, -0.5, 0.25];
        let mut fast = r;
        fast.lambda = 0.9;
        let mut slow = r;
        for k in 200..400 {
            let t = k as f64 * 0.01;
            let phi = [(11.0 * t).sin(), (37.0 * t).cos(), 1.0];
            let y: f64 = phi.iter().zip(changed).map(|(a, b)| a * b).sum();
            fast.update(phi, y);
            slow.update(phi, y);
        }
        assert!(
            (fast.estimate()[0] - 3.0).abs() < 1e-6,
            "{:?}",
            fast.estimate()
        );
        assert!((slow.estimate()[0] - 3.0).abs() > 0.1);
        assert_eq!(slow.rows(), 400);
    }
}
