//! The EDCU's reference motion: a jerk-limited trapezoid and a creep to the end stop.

use super::SimError;
use super::config::EdcuConfig;
use std::f64::consts::PI;

/// The reference motion of one stroke, in leaf travel `s` (m) from the start position,
/// as a function of the time `τ` since the motion command.
///
/// Phases: raised-cosine acceleration `0 → v_c` over `t_a`; cruise at `v_c` over `t_c`;
/// raised-cosine deceleration `v_c → v_cr` over `t_d`; creep at `v_cr` over the creep
/// distance, reaching the end stop (`s = stroke`) at `τ = profile_s`; then on at creep
/// speed for the overtravel, then at rest. The cruise speed follows from the distance:
/// `stroke − creep = v_c (t_a/2 + t_c + t_d/2) + v_cr t_d/2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    /// Acceleration time, s.
    pub t_accel: f64,
    /// Cruise time, s.
    pub t_cruise: f64,
    /// Deceleration time, s.
    pub t_decel: f64,
    /// Creep time (to the end stop), s.
    pub t_creep: f64,
    /// Cruise speed, m/s.
    pub v_cruise: f64,
    /// Creep speed, m/s.
    pub v_creep: f64,
    /// The stroke, m.
    pub stroke: f64,
    /// Overtravel into the stop, m.
    pub overtravel: f64,
}

impl Profile {
    /// The reference of a stroke of `stroke` metres for the open/close time `profile_s`.
    pub fn new(e: &EdcuConfig, stroke: f64, profile_s: f64) -> Result<Self, SimError> {
        let [lo, hi] = e.profile_range_s;
        if !(profile_s.is_finite() && profile_s >= lo && profile_s <= hi) {
            return Err(SimError::Spec {
                message: format!(
                    "open/close time {profile_s} s is outside the EDCU's range [{lo}, {hi}] s \
                     (edcu.profile_range_s)"
                ),
            });
        }
        let t_creep = e.creep_distance_m / e.creep_speed_mps;
        let t_tr = profile_s - t_creep;
        if t_tr <= 0.0 {
            return Err(SimError::Spec {
                message: format!(
                    "open/close time {profile_s} s is shorter than the creep alone ({t_creep} s)"
                ),
            });
        }
        let t_accel = e.accel_fraction * t_tr;
        let t_decel = e.decel_fraction * t_tr;
        let t_cruise = (t_tr - t_accel - t_decel).max(0.0);
        let s_tr = stroke - e.creep_distance_m;
        let v_creep = e.creep_speed_mps;
        let v_cruise =
            (s_tr - v_creep * t_decel / 2.0) / (t_accel / 2.0 + t_cruise + t_decel / 2.0);
        if v_cruise.is_nan() || v_cruise <= v_creep {
            return Err(SimError::Spec {
                message: format!(
                    "open/close time {profile_s} s is too long: the cruise speed {v_cruise:.4} m/s \
                     would not exceed the creep speed {v_creep} m/s"
                ),
            });
        }
        Ok(Self {
            t_accel,
            t_cruise,
            t_decel,
            t_creep,
            v_cruise,
            v_creep,
            stroke,
            overtravel: e.overtravel_m,
        })
    }

    /// Total time of the reference until it reaches the end stop (= `profile_s`), s.
    pub fn duration(&self) -> f64 {
        self.t_accel + self.t_cruise + self.t_decel + self.t_creep
    }

    /// Reference `(s, v, a)` (m, m/s, m/s²) at time `tau` since the command.
    pub fn eval(&self, tau: f64) -> (f64, f64, f64) {
        if tau <= 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (ta, tc, td) = (self.t_accel, self.t_cruise, self.t_decel);
        let vc = self.v_cruise;
        let vcr = self.v_creep;
        if tau < ta {
            let w = PI / ta;
            let s = vc / 2.0 * (tau - (w * tau).sin() / w);
            let v = vc / 2.0 * (1.0 - (w * tau).cos());
            let a = vc / 2.0 * w * (w * tau).sin();
            return (s, v, a);
        }
        let s_a = vc * ta / 2.0;
        if tau < ta + tc {
            return (s_a + vc * (tau - ta), vc, 0.0);
        }
        let s_c = s_a + vc * tc;
        let u = tau - ta - tc;
        if u < td {
            let w = PI / td;
            let dv = vc - vcr;
            let s = s_c + vcr * u + dv / 2.0 * (u + (w * u).sin() / w);
            let v = vcr + dv / 2.0 * (1.0 + (w * u).cos());
            let a = -dv / 2.0 * w * (w * u).sin();
            return (s, v, a);
        }
        let s_d = s_c + vcr * td + (vc - vcr) * td / 2.0;
        let s = s_d + vcr * (u - td);
        let s_max = self.stroke + self.overtravel;
        if s < s_max {
            (s, vcr, 0.0)
        } else {
            (s_max, 0.0, 0.0)
        }
    }
}
