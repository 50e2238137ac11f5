//! The simulator: one operation (an opening and a closing stroke) from a spec and a seed.

use super::SimError;
use super::config::SimConfig;
use super::design::{MechParams, Referred};
use super::fault::{Fault, FaultKind};
use super::profile::Profile;
use super::stroke::{Signature, StrokeDetail, StrokeSetup, simulate_stroke};
use crate::dataset::{Answer, DatasetInfo, Direction, Operation, Strokes, Truth};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use std::f64::consts::{PI, TAU};

/// What to simulate: one operation of one door.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OperationSpec {
    /// Operation id (unique in a dataset).
    pub operation_id: String,
    /// Door id; door-specific properties (encoder zero, ripple phases, door-to-door
    /// variation) are derived from it, so the same door id is the same door.
    pub door_id: String,
    /// The EDCU open/close time setting, s.
    pub profile_s: f64,
    /// The fault, or `None` for a healthy door.
    pub fault: Option<Fault>,
}

impl OperationSpec {
    /// The label of `answers.csv`/`manifest.csv`: `normal` or the fault's name.
    pub fn label(&self) -> &'static str {
        self.fault.map_or("normal", |f| f.kind.label())
    }
}

/// The physical door simulator (the test rig).
#[derive(Debug, Clone)]
pub struct Simulator {
    cfg: SimConfig,
    nominal: Referred,
}

/// SplitMix64 finaliser: a bijective mixing of 64 bits.
pub fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of operation number `index` (0-based) of a dataset with master seed
/// `master`. It depends on nothing else, so parallel and serial generation give the
/// same bytes.
pub fn operation_seed(master: u64, index: u64) -> u64 {
    mix64(mix64(master) ^ mix64(index.wrapping_add(0x6F70_6572)))
}

/// A 64-bit key of a door id (FNV-1a, mixed): the door's fixed properties come from it.
pub(super) fn door_seed(door_id: &str) -> u64 {
    // FNV-1a, then mixed.
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in door_id.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    mix64(h)
}

fn rng(seed: u64, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix64(seed ^ mix64(stream)))
}

/// A standard normal draw cut at ±3.
fn normal3(rng: &mut ChaCha8Rng) -> f64 {
    let z: f64 = rng.sample(StandardNormal);
    z.clamp(-3.0, 3.0)
}

/// Index of a direction's `(J, α, β)` in Table 2 order.
fn table2_base(d: Direction) -> usize {
    match d {
        Direction::Close => 0,
        Direction::Open => 3,
    }
}

impl Simulator {
    /// Checks the configuration and refers the door design to the spindle.
    pub fn new(cfg: SimConfig) -> Result<Self, SimError> {
        cfg.check()?;
        let nominal = cfg.door.referred(&cfg.motor);
        // Every setting in the accepted profile range must give a feasible reference.
        for p in [cfg.edcu.profile_range_s[0], cfg.edcu.profile_range_s[1]] {
            Profile::new(&cfg.edcu, cfg.door.stroke_m, p).map_err(|e| SimError::Config {
                field: "edcu.profile_range_s".into(),
                message: e.to_string(),
            })?;
        }
        Ok(Self { cfg, nominal })
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The nominal (healthy, design) parameters referred to the spindle.
    pub fn nominal(&self) -> &Referred {
        &self.nominal
    }

    /// What `dataset.toml` says: the nominal torque constant and the source.
    pub fn dataset_info(&self) -> DatasetInfo {
        DatasetInfo {
            torque_constant: Some(self.nominal.ke),
            source: Some(format!(
                "doorwatch {} simulator (test rig), sample period {} s, {} encoder lines",
                env!("CARGO_PKG_VERSION"),
                self.cfg.sensors.sample_period_s,
                self.cfg.sensors.encoder_lines
            )),
        }
    }

    /// Simulates one operation (opening stroke, then closing stroke). The result depends
    /// only on the configuration, the spec and `seed`. Returns the operation, the truth
    /// of its two strokes (open, close) and the answer.
    pub fn simulate_operation(
        &self,
        spec: &OperationSpec,
        seed: u64,
    ) -> Result<(Operation, [Truth; 2], Answer), SimError> {
        self.run(spec, seed, &[1.0; 6], None)
            .map(|(op, t, a, _)| (op, t, a))
    }

    /// As [`simulate_operation`](Self::simulate_operation), also counting the strokes
    /// that did not end at the end stop (switched off by the EDCU's timeout instead).
    pub fn simulate_operation_counted(
        &self,
        spec: &OperationSpec,
        seed: u64,
    ) -> Result<(Operation, [Truth; 2], Answer, usize), SimError> {
        self.run(spec, seed, &[1.0; 6], None)
    }

    /// As [`simulate_operation_counted`](Self::simulate_operation_counted), with the
    /// healthy parameters also multiplied by `scale` (Table 2 order; a fleet's door and
    /// temperature factors).
    pub fn simulate_operation_scaled(
        &self,
        spec: &OperationSpec,
        seed: u64,
        scale: &[f64; 6],
    ) -> Result<(Operation, [Truth; 2], Answer, usize), SimError> {
        for (k, f) in scale.iter().enumerate() {
            if !(f.is_finite() && *f > 0.0) {
                return Err(SimError::Spec {
                    message: format!("parameter scale {} ({f}) must be a positive number", k + 1),
                });
            }
        }
        self.run(spec, seed, scale, None)
    }

    /// As [`simulate_operation`](Self::simulate_operation), with the noise-free signals
    /// and events of both strokes (open, close).
    pub fn simulate_operation_detail(
        &self,
        spec: &OperationSpec,
        seed: u64,
    ) -> Result<(Operation, [Truth; 2], Answer, [StrokeDetail; 2]), SimError> {
        let mut det = [StrokeDetail::default(), StrokeDetail::default()];
        let (op, truth, answer, _) = self.run(spec, seed, &[1.0; 6], Some(&mut det))?;
        Ok((op, truth, answer, det))
    }

    fn run(
        &self,
        spec: &OperationSpec,
        seed: u64,
        scale: &[f64; 6],
        mut detail: Option<&mut [StrokeDetail; 2]>,
    ) -> Result<(Operation, [Truth; 2], Answer, usize), SimError> {
        if spec.operation_id.is_empty() || spec.door_id.is_empty() {
            return Err(SimError::Spec {
                message: "operation and door ids must not be empty".into(),
            });
        }
        if let Some(f) = spec.fault {
            Fault::new(f.kind, f.severity)?;
        }
        let cfg = &self.cfg;
        let profile = Profile::new(&cfg.edcu, cfg.door.stroke_m, spec.profile_s)?;
        let nom = &self.nominal;
        let var = &cfg.variation;

        // Door-specific properties (fixed per door id).
        let mut door_rng = rng(door_seed(&spec.door_id), 1);
        let mut door_factor = [1.0; 6];
        for f in door_factor.iter_mut() {
            *f = 1.0 + var.door_sigma * normal3(&mut door_rng);
        }
        let ripple_phases: Vec<f64> = var
            .ripple_wavelengths_m
            .iter()
            .map(|_| door_rng.random::<f64>() * TAU)
            .collect();
        let nut_phase = door_rng.random::<f64>() * TAU;
        let encoder_frac = door_rng.random::<f64>();
        let encoder_zero = door_rng.random_range(-200_000i64..=200_000);

        // Operation-specific draws, always in the same order whatever the fault.
        let mut op_rng = rng(seed, 2);
        let mut uniform = [0.0; 6];
        for u in uniform.iter_mut() {
            *u = op_rng.random::<f64>();
        }
        let mut normal = [0.0; 6];
        for z in normal.iter_mut() {
            *z = normal3(&mut op_rng);
        }
        let sig = [var.j_sigma, var.alpha_sigma, var.beta_sigma];
        let mut op_factor = [1.0; 6];
        for (k, f) in op_factor.iter_mut().enumerate() {
            *f = if var.spread > 0.0 {
                1.0 + var.spread * (2.0 * uniform[k] - 1.0)
            } else {
                1.0 + sig[k % 3] * normal[k]
            };
        }
        let roller_offset = op_rng.random::<f64>();
        let [plo, phi] = cfg.faults.obstruction.position_range_m;
        let obstruction_pos = plo + (phi - plo) * op_rng.random::<f64>();

        let fault_factor = spec.fault.map_or([1.0; 6], |f| f.factors(&cfg.faults));
        let severity = spec.fault.map_or(0.0, |f| f.severity);
        let kind = spec.fault.map(|f| f.kind);
        let ke_scale = if kind == Some(FaultKind::Motor) {
            1.0 - severity * cfg.faults.motor.torque_loss
        } else {
            1.0
        };
        let r = nom.lead_per_rad;
        let sensors = &cfg.sensors;
        let substeps = (cfg.edcu.control_period_s / cfg.solver.max_step_s - 1e-9)
            .ceil()
            .max(1.0) as usize;
        let window =
            ((cfg.edcu.speed_window_s / cfg.edcu.control_period_s).round() as usize).max(1);

        let mut strokes = Strokes::default();
        let mut timeouts = 0usize;
        let mut truths = Vec::with_capacity(2);
        for (n, d) in Direction::BOTH.into_iter().enumerate() {
            let b = table2_base(d);
            let base = nom.get(d);
            let params = MechParams {
                j: base.j * door_factor[b] * op_factor[b] * fault_factor[b] * scale[b],
                alpha: base.alpha
                    * door_factor[b + 1]
                    * op_factor[b + 1]
                    * fault_factor[b + 1]
                    * scale[b + 1],
                beta: base.beta
                    * door_factor[b + 2]
                    * op_factor[b + 2]
                    * fault_factor[b + 2]
                    * scale[b + 2],
            };
            let eta = match d {
                Direction::Open => cfg.door.screw_efficiency_open,
                Direction::Close => cfg.door.screw_efficiency_close,
            };
            let mut signature = Signature::default();
            if var.ripple_fraction > 0.0 {
                for (w, ph) in var.ripple_wavelengths_m.iter().zip(&ripple_phases) {
                    // A wavelength w of leaf travel is w / r radians of spindle angle.
                    signature
                        .ripple
                        .push((TAU * r / w, *ph, var.ripple_fraction * base.beta));
                }
            }
            match kind {
                Some(FaultKind::Roller) if severity > 0.0 => {
                    let period = PI * cfg.door.roller_diameter_m / r;
                    signature.bump = Some((
                        period,
                        roller_offset * period,
                        cfg.faults.roller.bump_width,
                        severity * cfg.faults.roller.bump_torque_nm,
                    ));
                }
                Some(FaultKind::Nut) if severity > 0.0 => {
                    signature.nut = Some((severity * cfg.faults.nut.ripple_torque_nm, nut_phase));
                }
                Some(FaultKind::Obstruction) if severity > 0.0 => {
                    let o = &cfg.faults.obstruction;
                    signature.obstruction = Some((
                        obstruction_pos / r,
                        0.5 * o.width_m / r,
                        severity * o.force_n * r / eta,
                    ));
                }
                _ => {}
            }
            let setup = StrokeSetup {
                direction: d,
                params,
                ke: nom.ke * ke_scale,
                ke_emf: nom.ke_emf * ke_scale,
                ra: cfg.motor.resistance_ohm,
                la: cfg.motor.inductance_h,
                stiction_ratio: cfg.door.stiction_ratio,
                signature,
                stroke_rad: cfg.door.stroke_m / r,
                stop_k: cfg.door.end_stop_stiffness_npm * r * r,
                stop_c: cfg.door.end_stop_damping_nspm * r * r,
                profile,
                lead_per_rad: r,
                nominal: base,
                ke_nominal: nom.ke,
                ke_emf_nominal: nom.ke_emf,
                feedforward: cfg.edcu.feedforward,
                position_gain: cfg.edcu.position_gain_per_s,
                speed_bandwidth: cfg.edcu.speed_bandwidth_rad_s,
                current_bandwidth: cfg.edcu.current_bandwidth_rad_s,
                speed_window_steps: window,
                v_max: cfg.motor.max_duty * cfg.motor.supply_v,
                i_max: cfg.motor.current_limit_a,
                pre_roll: cfg.edcu.pre_roll_s,
                standstill: cfg.edcu.standstill_s,
                stall_time: cfg.edcu.stall_time_s,
                end_window: cfg.edcu.end_window_m / r,
                timeout: cfg.edcu.timeout_s,
                control_period: cfg.edcu.control_period_s,
                substeps,
                sample_period: sensors.sample_period_s,
                counts_per_rev: sensors.counts_per_rev(),
                encoder_frac,
                encoder_zero,
                current_noise: sensors.current_noise_a,
                current_lsb: sensors.current_lsb_a,
                voltage_noise: sensors.voltage_noise_v,
                voltage_lsb: sensors.voltage_lsb_v,
            };
            let mut noise_rng = rng(seed, 10 + n as u64);
            let det = detail.as_deref_mut().map(|a| &mut a[n]);
            let (stroke, stalled) = simulate_stroke(&setup, &mut noise_rng, det);
            if !stalled {
                timeouts += 1;
            }
            match d {
                Direction::Open => strokes.open = stroke,
                Direction::Close => strokes.close = stroke,
            }
            truths.push(Truth {
                operation_id: spec.operation_id.clone(),
                direction: d,
                j: params.j,
                alpha: params.alpha,
                beta: params.beta,
                ke: setup.ke,
            });
        }
        let label = spec.label().to_string();
        let op = Operation {
            operation_id: spec.operation_id.clone(),
            door_id: spec.door_id.clone(),
            profile_s: spec.profile_s,
            label: Some(label.clone()),
            started_at: None,
            ambient_c: None,
            strokes,
        };
        let answer = Answer {
            operation_id: spec.operation_id.clone(),
            label,
            severity,
        };
        let close = truths.pop();
        let open = truths.pop();
        match (open, close) {
            (Some(o), Some(c)) => Ok((op, [o, c], answer, timeouts)),
            _ => Err(SimError::Spec {
                message: "internal: missing stroke truth".into(),
            }),
        }
    }
}
