//! Estimation accuracy against known truth (a simulated dataset's `truth.csv`): the
//! relative errors of one stroke, and the summary per direction and sample period
//! (median and 90th-percentile |relative error| of `J`, `α`, `β`, failed and
//! unidentifiable strokes).
//!
//! Errors are those of `J/Kt, α/Kt, β/Kt` against the truth's `J/Ke, α/Ke, β/Ke`: the
//! estimator's own error, whatever torque constant is given.

use super::{EstimateError, StrokeEstimate};
use crate::dataset::{Direction, Operation, Truth};
use crate::signal::quantile::quantile;
use serde::Serialize;

/// One stroke's estimate (or why there is none), with what identifies it.
#[derive(Debug)]
pub struct EstimatedStroke {
    /// The operation.
    pub operation_id: String,
    /// The door.
    pub door_id: String,
    /// The open/close time setting, s.
    pub profile_s: f64,
    /// Which stroke.
    pub direction: Direction,
    /// The operation's label.
    pub label: Option<String>,
    /// The estimate, or why the stroke cannot be estimated.
    pub result: Result<StrokeEstimate, EstimateError>,
}

impl EstimatedStroke {
    /// The stroke `direction` of `op` with its `result`.
    pub fn new(
        op: &Operation,
        direction: Direction,
        result: Result<StrokeEstimate, EstimateError>,
    ) -> Self {
        Self {
            operation_id: op.operation_id.clone(),
            door_id: op.door_id.clone(),
            profile_s: op.profile_s,
            direction,
            label: op.label.clone(),
            result,
        }
    }

    /// Relative errors of `J/kt, α/kt, β/kt` against `truth` (`J/Ke, …`); `None` when
    /// the stroke has no estimate.
    pub fn errors(&self, truth: &Truth, kt: f64) -> Option<[f64; 3]> {
        let e = self.result.as_ref().ok()?;
        let r = |est: f64, tru: f64| (est / kt) / (tru / truth.ke) - 1.0;
        Some([
            r(e.params.j, truth.j),
            r(e.params.alpha, truth.alpha),
            r(e.params.beta, truth.beta),
        ])
    }

    /// The sample period to the nearest microsecond (`None` without an estimate): the
    /// group of the stroke in [`accuracy`].
    fn period_us(&self) -> Option<i64> {
        self.result
            .as_ref()
            .ok()
            .map(|e| (e.diagnostics.sample_period_s * 1e6).round() as i64)
    }
}

/// One line of the accuracy summary.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AccuracyRow {
    /// `open`, `close`, or `all`.
    pub direction: String,
    /// The group's sample period, s (`None` for the strokes without an estimate, and
    /// for `all`).
    pub sample_period_s: Option<f64>,
    /// Strokes with truth in the group.
    pub strokes: usize,
    /// Strokes estimated.
    pub estimated: usize,
    /// Strokes that could not be estimated.
    pub failed: usize,
    /// Strokes estimated but not identifiable.
    pub unidentifiable: usize,
    /// Median |relative error| of `J` (NaN without estimates).
    pub median_err_j: f64,
    /// Median |relative error| of `α`.
    pub median_err_alpha: f64,
    /// Median |relative error| of `β`.
    pub median_err_beta: f64,
    /// 90th percentile of |relative error| of `J` (linear interpolation).
    pub p90_err_j: f64,
    /// 90th percentile of |relative error| of `α`.
    pub p90_err_alpha: f64,
    /// 90th percentile of |relative error| of `β`.
    pub p90_err_beta: f64,
}

/// The accuracy summary of `strokes` (each with its truth) for torque constant `kt`: one
/// row per direction and sample period (sorted by direction, then period; strokes
/// without an estimate form their own group), then `all`.
pub fn accuracy(strokes: &[(&EstimatedStroke, &Truth)], kt: f64) -> Vec<AccuracyRow> {
    let key = |s: &EstimatedStroke| (s.direction.to_string(), s.period_us());
    let mut groups: Vec<(String, Option<i64>)> = Vec::new();
    for (s, _) in strokes {
        let k = key(s);
        if !groups.contains(&k) {
            groups.push(k);
        }
    }
    groups.sort();
    let mut out: Vec<AccuracyRow> = groups
        .iter()
        .map(|(dir, ts)| {
            let members: Vec<(&EstimatedStroke, &Truth)> = strokes
                .iter()
                .filter(|(s, _)| key(s) == (dir.clone(), *ts))
                .copied()
                .collect();
            summarise(dir.clone(), ts.map(|t| t as f64 * 1e-6), &members, kt)
        })
        .collect();
    out.push(summarise("all".into(), None, strokes, kt));
    out
}

fn summarise(
    direction: String,
    sample_period_s: Option<f64>,
    members: &[(&EstimatedStroke, &Truth)],
    kt: f64,
) -> AccuracyRow {
    let mut e: [Vec<f64>; 3] = [Vec::new(), Vec::new(), Vec::new()];
    for (s, t) in members {
        if let Some(er) = s.errors(t, kt) {
            for (v, x) in e.iter_mut().zip(er) {
                v.push(x.abs());
            }
        }
    }
    for v in e.iter_mut() {
        v.sort_by(f64::total_cmp);
    }
    let ok = |s: &&(&EstimatedStroke, &Truth)| s.0.result.is_ok();
    AccuracyRow {
        direction,
        sample_period_s,
        strokes: members.len(),
        estimated: members.iter().filter(ok).count(),
        failed: members.iter().filter(|s| !ok(s)).count(),
        unidentifiable: members
            .iter()
            .filter(|(s, _)| matches!(&s.result, Ok(x) if !x.diagnostics.identifiable))
            .count(),
        median_err_j: quantile(&e[0], 0.5),
        median_err_alpha: quantile(&e[1], 0.5),
        median_err_beta: quantile(&e[2], 0.5),
        p90_err_j: quantile(&e[0], 0.9),
        p90_err_alpha: quantile(&e[1], 0.9),
        p90_err_beta: quantile(&e[2], 0.9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn estimate(j: f64, ts: f64, identifiable: bool) -> StrokeEstimate {
        // Through serde: the parameter type's module is not this test's business.
        serde_json::from_value(serde_json::json!({
            "params": { "J": j, "alpha": 2.0 * j, "beta": 3.0 },
            "diagnostics": {
                "solver": "ls", "window": "whole", "lif_window": 30,
                "sample_period_s": ts, "orientation": 1.0, "peak_speed": 1.0,
                "segments": 1, "rows": 100, "start_s": 0.1, "end_s": 1.0,
                "residual_rms": 1e-6, "r2": 0.99, "condition": 10.0, "se_j": 0.0,
                "se_alpha": 0.0, "se_beta": 0.0, "identifiable": identifiable
            }
        }))
        .unwrap()
    }

    fn stroke(
        id: &str,
        direction: Direction,
        r: Result<StrokeEstimate, EstimateError>,
    ) -> EstimatedStroke {
        let op = Operation {
            operation_id: id.into(),
            door_id: "D".into(),
            profile_s: 3.0,
            ..Operation::default()
        };
        EstimatedStroke::new(&op, direction, r)
    }

    fn truth(id: &str, direction: Direction) -> Truth {
        Truth {
            operation_id: id.into(),
            direction,
            j: 1.0,
            alpha: 2.0,
            beta: 3.0,
            ke: 0.5,
        }
    }

    #[test]
    fn errors_are_relative_to_the_torque_constants() {
        let s = stroke("a", Direction::Open, Ok(estimate(0.6, 1e-3, true)));
        // J/Kt = 0.6/0.5 = 1.2 against J/Ke = 1/0.5 = 2: −40 %.
        let e = s.errors(&truth("a", Direction::Open), 0.5).unwrap();
        assert!((e[0] - (0.6 / 1.0 - 1.0)).abs() < 1e-15);
        let e = s.errors(&truth("a", Direction::Open), 0.25).unwrap();
        assert!((e[0] - 0.2).abs() < 1e-12, "{e:?}");
        assert!((e[2] - (3.0 / 0.25 / 6.0 - 1.0)).abs() < 1e-12);
    }

    #[test]
    fn groups_by_direction_and_period_with_medians_and_p90() {
        let err = || {
            Err(EstimateError::Input {
                message: "bad".into(),
            })
        };
        let strokes = [
            stroke("a", Direction::Open, Ok(estimate(0.5, 1e-3, true))),
            stroke("b", Direction::Open, Ok(estimate(0.55, 1e-3, false))),
            stroke("c", Direction::Open, Ok(estimate(0.6, 1e-3, true))),
            stroke("d", Direction::Close, Ok(estimate(0.5, 256e-6, true))),
            stroke("e", Direction::Close, err()),
        ];
        let truths: Vec<Truth> = strokes
            .iter()
            .map(|s| truth(&s.operation_id, s.direction))
            .collect();
        let pairs: Vec<(&EstimatedStroke, &Truth)> = strokes.iter().zip(&truths).collect();
        let acc = accuracy(&pairs, 0.5);
        let keys: Vec<(&str, Option<f64>, usize)> = acc
            .iter()
            .map(|a| (a.direction.as_str(), a.sample_period_s, a.strokes))
            .collect();
        assert_eq!(
            keys,
            vec![
                ("close", None, 1),
                ("close", Some(256e-6), 1),
                ("open", Some(1e-3), 3),
                ("all", None, 5)
            ]
        );
        let open = &acc[2];
        assert_eq!(
            (open.estimated, open.failed, open.unidentifiable),
            (3, 0, 1)
        );
        // J/Kt against J/Ke (Kt = Ke = 0.5, true J = 1): |errors| 0.5, 0.45, 0.4 → median
        // 0.45, p90 (linear) 0.45 + 0.8 · 0.05 = 0.49; β is exact.
        assert!((open.median_err_j - 0.45).abs() < 1e-12, "{open:?}");
        assert!((open.p90_err_j - 0.49).abs() < 1e-12);
        assert!(open.median_err_beta.abs() < 1e-12);
        assert!(acc[0].median_err_j.is_nan());
        let all = &acc[3];
        assert_eq!((all.estimated, all.failed, all.unidentifiable), (4, 1, 1));
        // 0.5, 0.45, 0.4 and the closing stroke's 0.5 → median 0.475.
        assert!((all.median_err_j - 0.475).abs() < 1e-12, "{all:?}");
    }
}
