//! One stroke: motor, mechanics, EDCU and sensors, integrated on a fixed grid.
//!
//! State `(i, θ, ω)`: armature current, spindle angle from the closed position, spindle
//! speed. Equations (paper eqs. 3–4, corrected as in NOTES.md):
//!
//! - `La di/dt = v − Ra i − Ke_emf ω`,
//! - `J dω/dt = Ke i − α ω − (β + f(θ)) sgn(ω) + τ_stop(θ, ω)`,
//!
//! with `f(θ)` the position-dependent friction (healthy ripple, roller bumps, nut ripple,
//! obstruction) and `τ_stop` the end-stop buffers. Coulomb friction uses a stick/slip
//! switch: at standstill the door stays put while the applied torque is within the
//! static friction `stiction_ratio·(β + f)`; a step that would reverse the speed ends at
//! standstill instead. So there is no chattering and no smoothing of `sgn`.

use super::design::MechParams;
use super::profile::Profile;
use crate::dataset::{Direction, Stroke};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::TAU;

/// Position-dependent friction `f(θ)` (N m at the spindle, opposing the motion).
#[derive(Debug, Clone, Default, PartialEq)]
pub(crate) struct Signature {
    /// Healthy ripple: `(wavenumber in rad⁻¹ of spindle angle, phase, amplitude N m)`.
    pub ripple: Vec<(f64, f64, f64)>,
    /// Roller flat spot: `(period rad, offset rad, width fraction, peak N m)`; a
    /// raised-cosine pulse per period minus its mean (zero mean).
    pub bump: Option<(f64, f64, f64, f64)>,
    /// Nut wear: `(amplitude N m, phase)` of `sin(θ + phase)`, once per spindle revolution.
    pub nut: Option<(f64, f64)>,
    /// Obstruction: `(centre rad, half width rad, peak N m)`, raised cosine.
    pub obstruction: Option<(f64, f64, f64)>,
}

impl Signature {
    fn is_empty(&self) -> bool {
        self.ripple.is_empty()
            && self.bump.is_none()
            && self.nut.is_none()
            && self.obstruction.is_none()
    }

    /// `f(θ)`.
    pub fn eval(&self, theta: f64) -> f64 {
        let mut f = 0.0;
        for &(k, ph, a) in &self.ripple {
            f += a * (k * theta + ph).sin();
        }
        if let Some((period, offset, width, peak)) = self.bump {
            let u = ((theta - offset) / period).rem_euclid(1.0);
            let p = if u < width {
                0.5 * (1.0 - (TAU * u / width).cos())
            } else {
                0.0
            };
            f += peak * (p - 0.5 * width);
        }
        if let Some((a, ph)) = self.nut {
            f += a * (theta + ph).sin();
        }
        if let Some((c, hw, peak)) = self.obstruction {
            let z = (theta - c) / hw;
            if z.abs() < 1.0 {
                f += peak * 0.5 * (1.0 + (std::f64::consts::PI * z).cos());
            }
        }
        f
    }
}

/// Everything needed to simulate one stroke.
#[derive(Debug, Clone)]
pub(crate) struct StrokeSetup {
    pub direction: Direction,
    /// Actual parameters of the stroke (truth).
    pub params: MechParams,
    /// Actual torque constant at the spindle (truth `Ke`).
    pub ke: f64,
    /// Actual back-EMF constant at the spindle.
    pub ke_emf: f64,
    pub ra: f64,
    pub la: f64,
    pub stiction_ratio: f64,
    pub signature: Signature,
    /// Angle of the open end stop (the closed one is at 0), rad.
    pub stroke_rad: f64,
    /// End-stop stiffness and damping referred to the spindle.
    pub stop_k: f64,
    pub stop_c: f64,
    /// Reference motion in leaf travel.
    pub profile: Profile,
    /// Leaf travel per spindle radian.
    pub lead_per_rad: f64,
    /// What the EDCU believes (nominal door) for the feed-forward and the gains.
    pub nominal: MechParams,
    pub ke_nominal: f64,
    pub ke_emf_nominal: f64,
    pub feedforward: bool,
    pub position_gain: f64,
    pub speed_bandwidth: f64,
    pub current_bandwidth: f64,
    pub speed_window_steps: usize,
    pub v_max: f64,
    pub i_max: f64,
    pub pre_roll: f64,
    pub standstill: f64,
    pub stall_time: f64,
    /// Distance from the end stop within which a stall ends the stroke, rad.
    pub end_window: f64,
    pub timeout: f64,
    /// Control period and its number of internal steps.
    pub control_period: f64,
    pub substeps: usize,
    pub sample_period: f64,
    /// Encoder counts per revolution, fractional offset of the count grid, integer zero.
    pub counts_per_rev: u64,
    pub encoder_frac: f64,
    pub encoder_zero: i64,
    pub current_noise: f64,
    pub current_lsb: f64,
    pub voltage_noise: f64,
    pub voltage_lsb: f64,
}

/// Noise-free signals and events of a simulated stroke, for tests and studies.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StrokeDetail {
    /// Sample times, s (as recorded).
    pub time_s: Vec<f64>,
    /// True armature current, A.
    pub current_a: Vec<f64>,
    /// True armature voltage (bridge output), V.
    pub voltage_v: Vec<f64>,
    /// True spindle angle in the recorded frame (encoder zero applied, not quantized), rad.
    pub angle_rad: Vec<f64>,
    /// True spindle speed, rad/s.
    pub speed_rad_s: Vec<f64>,
    /// Leaf position from closed, m.
    pub position_m: Vec<f64>,
    /// Reference leaf position from closed, m.
    pub reference_m: Vec<f64>,
    /// Motion command time, s.
    pub t_command: f64,
    /// First breakaway after the command, s.
    pub t_breakaway: Option<f64>,
    /// First contact with the far end stop, s.
    pub t_contact: Option<f64>,
    /// Switch-off of the bridge, s.
    pub t_off: Option<f64>,
    /// Whether the EDCU switched off on stall (`true`) or on timeout (`false`).
    pub stalled: bool,
    /// Largest `|v|` commanded, V.
    pub v_peak: f64,
    /// The voltage limit `max_duty · supply`, V.
    pub v_limit: f64,
    /// Fraction of control periods in voltage saturation while driving.
    pub saturated_fraction: f64,
    /// Internal step, s.
    pub step_s: f64,
}

#[inline]
fn quantize(x: f64, lsb: f64) -> f64 {
    if lsb > 0.0 {
        (x / lsb).round() * lsb
    } else {
        x
    }
}

struct Plant<'a> {
    s: &'a StrokeSetup,
    inv_j: f64,
}

impl Plant<'_> {
    #[inline]
    fn stop_torque(&self, theta: f64, omega: f64) -> f64 {
        let s = self.s;
        if theta < 0.0 {
            (-s.stop_k * theta - s.stop_c * omega).max(0.0)
        } else if theta > s.stroke_rad {
            -(s.stop_k * (theta - s.stroke_rad) + s.stop_c * omega).max(0.0)
        } else {
            0.0
        }
    }

    /// Derivatives of `(i, θ, ω)` in slip with sign `sigma` and position friction `fpos`.
    #[inline]
    fn deriv(&self, y: [f64; 3], v: f64, sigma: f64, fpos: f64) -> [f64; 3] {
        let s = self.s;
        let [i, theta, omega] = y;
        let di = (v - s.ra * i - s.ke_emf * omega) / s.la;
        let dw = (s.ke * i - s.params.alpha * omega - sigma * (s.params.beta + fpos)
            + self.stop_torque(theta, omega))
            * self.inv_j;
        [di, omega, dw]
    }
}

/// Simulates one stroke. Returns the recorded stroke and whether it ended at the end
/// stop (stall detected) rather than by the timeout; fills `detail` if given.
pub(crate) fn simulate_stroke(
    s: &StrokeSetup,
    rng: &mut ChaCha8Rng,
    mut detail: Option<&mut StrokeDetail>,
) -> (Stroke, bool) {
    let plant = Plant {
        s,
        inv_j: 1.0 / s.params.j,
    };
    let d = s.direction.sign();
    let dt = s.control_period / s.substeps as f64;
    let rate = 1.0 / s.sample_period;
    let delta = TAU / s.counts_per_rev as f64;
    let inv_delta = 1.0 / delta;
    let count_of = |theta: f64| (theta * inv_delta + s.encoder_frac).floor() as i64;
    let decay = (-s.ra / s.la * dt).exp();
    let has_sig = !s.signature.is_empty();
    let r = s.lead_per_rad;

    // Controller gains from the nominal door: speed PI on Ke/(J s), zero at ω_c/4;
    // current PI cancelling the armature pole.
    let kp_w = s.nominal.j * s.speed_bandwidth / s.ke_nominal;
    let ki_w = kp_w * s.speed_bandwidth / 4.0;
    let kp_i = s.la * s.current_bandwidth;
    let ki_i = s.ra * s.current_bandwidth;
    let creep_rad = s.profile.v_creep / r;
    let t_ref_end = s.profile.duration();

    // State.
    let theta0 = match s.direction {
        Direction::Open => 0.0,
        Direction::Close => s.stroke_rad,
    };
    let far_stop_reached = |theta: f64| match s.direction {
        Direction::Open => theta >= s.stroke_rad,
        Direction::Close => theta <= 0.0,
    };
    let mut i = 0.0_f64;
    let mut theta = theta0;
    let mut omega = 0.0_f64;
    let mut stuck = true;
    let mut sigma = d;
    let mut v = 0.0_f64;

    // Controller state.
    let count_start = count_of(theta0);
    let w = s.speed_window_steps.max(1);
    let mut ring = vec![count_start; w];
    let mut ring_pos = 0usize;
    let mut int_w = 0.0;
    let mut int_i = 0.0;
    let mut stall_timer = 0.0;
    let mut off = false;
    let mut t_off: Option<f64> = None;
    let mut stalled = false;
    let mut sat_periods = 0usize;
    let mut drive_periods = 0usize;
    let mut v_peak = 0.0_f64;
    let mut t_breakaway = None;
    let mut t_contact = None;
    let mut ref_pos_m = theta0 * r;

    let t_hard_end = s.pre_roll + t_ref_end + s.timeout + s.standstill + 1.0;
    let n_guess = ((s.pre_roll + t_ref_end + s.standstill + 0.2) * rate) as usize + 8;
    let mut out = Stroke {
        time_s: Vec::with_capacity(n_guess),
        current_a: Vec::with_capacity(n_guess),
        voltage_v: Vec::with_capacity(n_guess),
        angle_rad: Vec::with_capacity(n_guess),
    };
    if let Some(det) = detail.as_deref_mut() {
        *det = StrokeDetail {
            t_command: s.pre_roll,
            v_limit: s.v_max,
            step_s: dt,
            ..StrokeDetail::default()
        };
    }

    let mut k_sample: u64 = 0;
    let mut step: u64 = 0;
    loop {
        let t0 = step as f64 * dt;
        // ---- EDCU, at control instants.
        if step.is_multiple_of(s.substeps as u64) {
            let count = count_of(theta);
            let oldest = ring[ring_pos];
            ring[ring_pos] = count;
            ring_pos = (ring_pos + 1) % w;
            let omega_meas = (count - oldest) as f64 * delta / (w as f64 * s.control_period);
            if t0 + 1e-12 < s.pre_roll || off {
                v = 0.0;
            } else {
                let tau = t0 - s.pre_roll;
                let (sr, vr, ar) = s.profile.eval(tau);
                ref_pos_m = theta0 * r + d * sr;
                let theta_ref = d * sr / r;
                let omega_ref = d * vr / r;
                let acc_ref = d * ar / r;
                let theta_meas = (count - count_start) as f64 * delta;
                let omega_cmd = omega_ref + s.position_gain * (theta_ref - theta_meas);
                let e_w = omega_cmd - omega_meas;
                let i_ff = if s.feedforward {
                    (s.nominal.j * acc_ref + s.nominal.alpha * omega_ref + s.nominal.beta * d)
                        / s.ke_nominal
                } else {
                    0.0
                };
                let i_un = i_ff + kp_w * e_w + int_w;
                let i_ref = i_un.clamp(-s.i_max, s.i_max);
                if i_un == i_ref || (i_un > i_ref) != (e_w > 0.0) {
                    int_w += ki_w * s.control_period * e_w;
                }
                let e_i = i_ref - i;
                let v_un = s.ke_emf_nominal * omega_meas + kp_i * e_i + int_i;
                v = v_un.clamp(-s.v_max, s.v_max);
                drive_periods += 1;
                if v != v_un {
                    sat_periods += 1;
                }
                if v_un == v || (v_un > v) != (e_i > 0.0) {
                    int_i += ki_i * s.control_period * e_i;
                }
                v_peak = v_peak.max(v.abs());
                // End of stroke: stall at the end stop, or timeout.
                let near_end = (theta_meas - d * s.stroke_rad).abs() < s.end_window;
                if tau >= t_ref_end && near_end && omega_meas.abs() < 0.25 * creep_rad {
                    stall_timer += s.control_period;
                } else {
                    stall_timer = 0.0;
                }
                if stall_timer >= s.stall_time - 1e-12 {
                    off = true;
                    stalled = true;
                } else if tau >= t_ref_end + s.timeout {
                    off = true;
                }
                if off {
                    v = 0.0;
                    t_off = Some(t0);
                }
            }
        }

        // ---- One internal step.
        let y0 = [i, theta, omega];
        let di0 = (v - s.ra * i - s.ke_emf * omega) / s.la;
        if stuck {
            let i_inf = v / s.ra;
            i = i_inf + (i - i_inf) * decay;
            omega = 0.0;
        } else {
            let fpos = if has_sig {
                s.signature.eval(theta + 0.5 * omega * dt)
            } else {
                0.0
            };
            let k1 = plant.deriv(y0, v, sigma, fpos);
            let y1 = [
                y0[0] + 0.5 * dt * k1[0],
                y0[1] + 0.5 * dt * k1[1],
                y0[2] + 0.5 * dt * k1[2],
            ];
            let k2 = plant.deriv(y1, v, sigma, fpos);
            let y2 = [
                y0[0] + 0.5 * dt * k2[0],
                y0[1] + 0.5 * dt * k2[1],
                y0[2] + 0.5 * dt * k2[2],
            ];
            let k3 = plant.deriv(y2, v, sigma, fpos);
            let y3 = [y0[0] + dt * k3[0], y0[1] + dt * k3[1], y0[2] + dt * k3[2]];
            let k4 = plant.deriv(y3, v, sigma, fpos);
            i = y0[0] + dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]);
            theta = y0[1] + dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]);
            omega = y0[2] + dt / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2]);
            if sigma * omega <= 0.0 {
                // The speed would reverse within the step: the door stops (stick).
                omega = 0.0;
                stuck = true;
            }
        }
        let t1 = t0 + dt;
        if stuck {
            // Breakaway test at the end of the step.
            let f = if has_sig {
                s.signature.eval(theta)
            } else {
                0.0
            };
            let applied = s.ke * i + plant.stop_torque(theta, 0.0);
            let limit = s.stiction_ratio * (s.params.beta + f).max(0.0);
            if applied.abs() > limit {
                stuck = false;
                sigma = applied.signum();
                if t_breakaway.is_none() && t1 > s.pre_roll {
                    t_breakaway = Some(t1);
                }
            }
        }
        if t_contact.is_none() && far_stop_reached(theta) {
            t_contact = Some(t1);
        }

        // ---- Samples in [t0, t1), by cubic Hermite interpolation.
        let di1 = (v - s.ra * i - s.ke_emf * omega) / s.la;
        let t_end = t_off.map(|t| t + s.standstill);
        let mut finished = false;
        loop {
            let tk = k_sample as f64 / rate;
            if tk >= t1 {
                break;
            }
            if let Some(te) = t_end
                && tk > te + 1e-12
            {
                finished = true;
                break;
            }
            let u = ((tk - t0) / dt).clamp(0.0, 1.0);
            let u2 = u * u;
            let u3 = u2 * u;
            let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
            let h10 = u3 - 2.0 * u2 + u;
            let h01 = -2.0 * u3 + 3.0 * u2;
            let h11 = u3 - u2;
            let th = h00 * y0[1] + h10 * dt * y0[2] + h01 * theta + h11 * dt * omega;
            let cur = h00 * y0[0] + h10 * dt * di0 + h01 * i + h11 * dt * di1;
            let count = count_of(th) + s.encoder_zero;
            let n_i: f64 = rng.sample(StandardNormal);
            let n_v: f64 = rng.sample(StandardNormal);
            out.time_s.push(tk);
            out.current_a
                .push(quantize(cur + s.current_noise * n_i, s.current_lsb));
            out.voltage_v
                .push(quantize(v + s.voltage_noise * n_v, s.voltage_lsb));
            out.angle_rad.push(count as f64 * delta);
            if let Some(det) = detail.as_deref_mut() {
                det.time_s.push(tk);
                det.current_a.push(cur);
                det.voltage_v.push(v);
                det.angle_rad.push(th + s.encoder_zero as f64 * delta);
                det.speed_rad_s.push(y0[2] + u * (omega - y0[2]));
                det.position_m.push(th * r);
                det.reference_m.push(ref_pos_m);
            }
            k_sample += 1;
        }
        step += 1;
        if finished || t1 > t_hard_end {
            break;
        }
    }
    if let Some(det) = detail {
        det.t_breakaway = t_breakaway;
        det.t_contact = t_contact;
        det.t_off = t_off;
        det.stalled = stalled;
        det.v_peak = v_peak;
        det.saturated_fraction = if drive_periods > 0 {
            sat_periods as f64 / drive_periods as f64
        } else {
            0.0
        };
    }
    (out, stalled)
}
