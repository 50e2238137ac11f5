//! Natural cubic splines and their derivatives (used by eq. 18 of the paper, which needs
//! the first and second derivatives of the motor current).
//!
//! On knots `x_0 < … < x_{n−1}` with values `y_j`, the interpolating cubic spline with
//! natural end conditions `S''(x_0) = S''(x_{n−1}) = 0` has second derivatives
//! `M_j = S''(x_j)` solving the tridiagonal system, for `j = 1 … n−2`,
//!
//! `h_{j−1} M_{j−1} + 2 (h_{j−1} + h_j) M_j + h_j M_{j+1}
//!   = 6 [(y_{j+1} − y_j)/h_j − (y_j − y_{j−1})/h_{j−1}]`,  `h_j = x_{j+1} − x_j`,
//!
//! solved by the Thomas algorithm (forward elimination, back substitution; the matrix
//! is strictly diagonally dominant, so no pivoting is needed). On `[x_j, x_{j+1}]`, with
//! `t = x − x_j`,
//!
//! `S(x) = y_j + b_j t + M_j t²/2 + (M_{j+1} − M_j) t³/(6 h_j)`,
//! `b_j = (y_{j+1} − y_j)/h_j − h_j (2 M_j + M_{j+1})/6`.
//!
//! Outside `[x_0, x_{n−1}]` the end polynomials are extended (as scipy's
//! `CubicSpline(..., bc_type='natural')` does by default). Two knots give the straight
//! line. The results match scipy to rounding (see `tests/fixtures/spline/`).
//!
//! [`NaturalCubicSpline`] owns its buffers; [`NaturalCubicSpline::refit`] reuses them, so
//! a caller that keeps one spline per worker does not allocate per stroke.

/// Errors of spline fitting.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SplineError {
    /// Fewer than two knots.
    #[error("{found} knots, a spline needs at least 2")]
    TooFewKnots {
        /// Knots given.
        found: usize,
    },
    /// `x` and `y` differ in length.
    #[error("{x} knot positions but {y} values")]
    LengthMismatch {
        /// Length of `x`.
        x: usize,
        /// Length of `y`.
        y: usize,
    },
    /// Knot positions do not strictly increase.
    #[error("knot {index}: x = {value} does not increase (previous {previous})")]
    NotIncreasing {
        /// 0-based knot index.
        index: usize,
        /// Its position.
        value: f64,
        /// The previous position.
        previous: f64,
    },
    /// A knot position or value is NaN or infinite.
    #[error("knot {index}: {what} is not finite")]
    NonFinite {
        /// 0-based knot index.
        index: usize,
        /// `x` or `y`.
        what: &'static str,
    },
}

/// A natural cubic spline through `(x_j, y_j)`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NaturalCubicSpline {
    x: Vec<f64>,
    y: Vec<f64>,
    /// Second derivatives at the knots.
    m: Vec<f64>,
    /// Thomas-algorithm scratch (modified super-diagonal).
    work: Vec<f64>,
}

impl NaturalCubicSpline {
    /// An empty spline, to be [`refit`](Self::refit).
    pub fn new() -> Self {
        Self::default()
    }

    /// Fits a spline through the knots.
    pub fn fit(x: &[f64], y: &[f64]) -> Result<Self, SplineError> {
        let mut s = Self::new();
        s.refit(x, y)?;
        Ok(s)
    }

    /// Refits through new knots, reusing the buffers (no allocation once they are large
    /// enough). The knots are checked first: on error the previous fit is unchanged.
    pub fn refit(&mut self, x: &[f64], y: &[f64]) -> Result<(), SplineError> {
        let n = x.len();
        if y.len() != n {
            return Err(SplineError::LengthMismatch { x: n, y: y.len() });
        }
        if n < 2 {
            return Err(SplineError::TooFewKnots { found: n });
        }
        for j in 0..n {
            if !x[j].is_finite() {
                return Err(SplineError::NonFinite {
                    index: j,
                    what: "x",
                });
            }
            if !y[j].is_finite() {
                return Err(SplineError::NonFinite {
                    index: j,
                    what: "y",
                });
            }
            if j > 0 && x[j] <= x[j - 1] {
                return Err(SplineError::NotIncreasing {
                    index: j,
                    value: x[j],
                    previous: x[j - 1],
                });
            }
        }
        self.x.clear();
        self.x.extend_from_slice(x);
        self.y.clear();
        self.y.extend_from_slice(y);
        self.m.clear();
        self.m.resize(n, 0.0);
        self.work.clear();
        self.work.resize(n, 0.0);
        if n == 2 {
            return Ok(());
        }
        // Unknowns M_1 … M_{n−2}; rows j = 1 … n−2. Forward sweep stores the modified
        // super-diagonal in `work` and the modified right-hand side in `m`.
        let (xs, ys, m, c) = (&self.x, &self.y, &mut self.m, &mut self.work);
        for j in 1..n - 1 {
            let h0 = xs[j] - xs[j - 1];
            let h1 = xs[j + 1] - xs[j];
            let a = h0; // sub-diagonal
            let b = 2.0 * (h0 + h1);
            let r = 6.0 * ((ys[j + 1] - ys[j]) / h1 - (ys[j] - ys[j - 1]) / h0);
            let (cp, rp) = if j == 1 {
                (0.0, 0.0)
            } else {
                (c[j - 1], m[j - 1])
            };
            let denom = b - a * cp;
            c[j] = if j < n - 2 { h1 / denom } else { 0.0 };
            m[j] = (r - a * rp) / denom;
        }
        for j in (1..n - 2).rev() {
            m[j] -= c[j] * m[j + 1];
        }
        m[0] = 0.0;
        m[n - 1] = 0.0;
        Ok(())
    }

    /// Number of knots.
    pub fn len(&self) -> usize {
        self.x.len()
    }
    /// True before the first fit.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
    /// Knot positions.
    pub fn knots(&self) -> &[f64] {
        &self.x
    }
    /// Second derivatives `S''(x_j)` at the knots (0 at both ends).
    pub fn knot_second_derivatives(&self) -> &[f64] {
        &self.m
    }

    /// First derivatives `S'(x_j)` at the knots into `out` (length = knots).
    pub fn knot_first_derivatives(&self, out: &mut [f64]) {
        let n = self.x.len();
        for (j, o) in out.iter_mut().enumerate().take(n) {
            *o = if j + 1 < n {
                let h = self.x[j + 1] - self.x[j];
                (self.y[j + 1] - self.y[j]) / h - h * (2.0 * self.m[j] + self.m[j + 1]) / 6.0
            } else {
                let h = self.x[j] - self.x[j - 1];
                (self.y[j] - self.y[j - 1]) / h + h * (self.m[j - 1] + 2.0 * self.m[j]) / 6.0
            };
        }
    }

    /// Index `j` of the interval `[x_j, x_{j+1}]` used for `t` (end intervals outside).
    fn interval(&self, t: f64) -> usize {
        let n = self.x.len();
        let p = self.x.partition_point(|&v| v <= t);
        p.saturating_sub(1).min(n - 2)
    }

    /// `(S, S', S'')` at `t` (NaN before the first fit).
    pub fn eval_all(&self, t: f64) -> (f64, f64, f64) {
        if self.x.len() < 2 {
            return (f64::NAN, f64::NAN, f64::NAN);
        }
        let j = self.interval(t);
        let h = self.x[j + 1] - self.x[j];
        let d = t - self.x[j];
        let (mj, mk) = (self.m[j], self.m[j + 1]);
        let b = (self.y[j + 1] - self.y[j]) / h - h * (2.0 * mj + mk) / 6.0;
        let c3 = (mk - mj) / (6.0 * h);
        let s = self.y[j] + d * (b + d * (0.5 * mj + d * c3));
        let s1 = b + d * (mj + 3.0 * c3 * d);
        let s2 = mj + 6.0 * c3 * d;
        (s, s1, s2)
    }

    /// `S(t)`.
    pub fn eval(&self, t: f64) -> f64 {
        self.eval_all(t).0
    }
    /// `S'(t)`.
    pub fn derivative(&self, t: f64) -> f64 {
        self.eval_all(t).1
    }
    /// `S''(t)`.
    pub fn second_derivative(&self, t: f64) -> f64 {
        self.eval_all(t).2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reproduces_cubics_with_natural_ends_and_lines() {
        // A straight line is reproduced exactly; its derivatives are constant.
        let x = [0.0, 0.5, 1.7, 2.0, 3.1];
        let y: Vec<f64> = x.iter().map(|v| 2.0 * v - 1.0).collect();
        let s = NaturalCubicSpline::fit(&x, &y).unwrap();
        for t in [-1.0, 0.2, 1.9, 3.1, 4.0] {
            let (v, d1, d2) = s.eval_all(t);
            assert!((v - (2.0 * t - 1.0)).abs() < 1e-13);
            assert!((d1 - 2.0).abs() < 1e-13 && d2.abs() < 1e-12);
        }
        // Interpolation at the knots, zero curvature at the ends.
        let y2 = [0.0, 1.0, -0.5, 2.0, 0.3];
        let s = NaturalCubicSpline::fit(&x, &y2).unwrap();
        for (xi, yi) in x.iter().zip(y2) {
            assert!((s.eval(*xi) - yi).abs() < 1e-14);
        }
        assert_eq!(s.knot_second_derivatives()[0], 0.0);
        assert!(s.second_derivative(3.1).abs() < 1e-12);
        // Knot first derivatives agree with evaluation, and S', S'' are continuous.
        let mut d = [0.0; 5];
        s.knot_first_derivatives(&mut d);
        for j in 0..5 {
            assert!((d[j] - s.derivative(x[j])).abs() < 1e-12);
        }
        for &xi in &x[1..4] {
            let e = 1e-9;
            assert!((s.derivative(xi - e) - s.derivative(xi + e)).abs() < 1e-6);
            assert!((s.second_derivative(xi - e) - s.second_derivative(xi + e)).abs() < 1e-6);
        }
    }

    #[test]
    fn rejects_bad_knots() {
        assert!(matches!(
            NaturalCubicSpline::fit(&[0.0], &[1.0]),
            Err(SplineError::TooFewKnots { found: 1 })
        ));
        assert!(matches!(
            NaturalCubicSpline::fit(&[0.0, 1.0, 1.0], &[1.0, 2.0, 3.0]),
            Err(SplineError::NotIncreasing { index: 2, .. })
        ));
        assert!(NaturalCubicSpline::fit(&[0.0, 1.0], &[1.0]).is_err());
        assert!(NaturalCubicSpline::fit(&[0.0, f64::NAN], &[1.0, 2.0]).is_err());
        assert!(NaturalCubicSpline::fit(&[0.0, 1.0], &[1.0, f64::INFINITY]).is_err());
        let s = NaturalCubicSpline::fit(&[0.0, 2.0], &[1.0, 5.0]).unwrap();
        assert_eq!(s.eval(1.0), 3.0);
        assert!(NaturalCubicSpline::new().eval(1.0).is_nan());
        // Knots are checked before anything is overwritten: a failed refit leaves the
        // previous fit intact.
        let mut s = s;
        assert!(s.refit(&[0.0, 1.0, 0.5], &[1.0, 2.0, 3.0]).is_err());
        assert_eq!(s.eval(1.0), 3.0);
    }
}
