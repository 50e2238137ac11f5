//! Unit tests of the simulator: design, configuration, profile, physics, faults, plans.

use super::*;
use crate::dataset::Direction;

fn spec(profile_s: f64, fault: Option<Fault>) -> OperationSpec {
    OperationSpec {
        operation_id: "1".into(),
        door_id: "T01-D1".into(),
        profile_s,
        fault,
    }
}

fn quiet_config() -> SimConfig {
    // No ripple, no variation, no sensor noise: the pure model.
    let mut cfg = SimConfig::default();
    cfg.variation.ripple_fraction = 0.0;
    cfg.variation.j_sigma = 0.0;
    cfg.variation.alpha_sigma = 0.0;
    cfg.variation.beta_sigma = 0.0;
    cfg.sensors.current_noise_a = 0.0;
    cfg.sensors.current_lsb_a = 0.0;
    cfg.sensors.voltage_noise_v = 0.0;
    cfg.sensors.voltage_lsb_v = 0.0;
    cfg
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

// ---------------------------------------------------------------- design, config

#[test]
fn design_reproduces_table4() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let got = sim.nominal().to_table2();
    for k in 0..6 {
        assert!(
            rel(got[k], TABLE4_NORMAL[k]) < 0.006,
            "{}: design {} vs Table 4 {}",
            crate::estimate::OperationParams::NAMES[k],
            got[k],
            TABLE4_NORMAL[k]
        );
    }
    // A physically sensible door: 2 × 43 kg, lead 46 mm, Ke = N η k.
    let n = sim.nominal();
    assert_eq!(n.moving_mass_kg, 86.0);
    assert!((n.ke - 4.0 * 0.92 * 0.055).abs() < 1e-15);
    assert!((n.ke_emf - 0.22).abs() < 1e-15);
}

#[test]
fn table4_ratios_are_the_papers() {
    let f = FaultsConfig::default();
    // The brief's three-decimal values, checked against the exact quotients.
    let roller = [1.152, 1.429, 1.322, 0.982, 1.763, 1.273];
    let nut = [1.313, 0.732, 1.077, 0.564, 1.026, 1.023];
    for k in 0..6 {
        assert!((f.roller.ratios[k] - roller[k]).abs() < 6e-4, "roller {k}");
        assert!((f.nut.ratios[k] - nut[k]).abs() < 6e-4, "nut {k}");
        assert_eq!(f.roller.ratios[k], TABLE4_ROLLER[k] / TABLE4_NORMAL[k]);
    }
}

#[test]
fn documented_toml_round_trips_and_lists_every_key() {
    let cfg = SimConfig::default();
    let text = cfg.to_documented_toml();
    let back = SimConfig::from_toml(&text).unwrap();
    assert_eq!(back, cfg);
    // Every serialised key is documented, and nothing else.
    let value = toml::Value::try_from(&cfg).unwrap();
    let mut serial = Vec::new();
    fn walk(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
        if let toml::Value::Table(t) = v {
            for (k, x) in t {
                let name = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                if x.is_table() {
                    walk(&name, x, out);
                } else {
                    out.push(name);
                }
            }
        }
    }
    walk("", &value, &mut serial);
    let mut documented = cfg.documented_keys();
    serial.sort();
    documented.sort();
    assert_eq!(serial, documented);
    // A non-default configuration also survives the round trip.
    let mut other = SimConfig::default();
    other.door.leaf_mass_kg = 45.5;
    other.sensors.encoder_lines = 2500;
    other.variation.ripple_wavelengths_m = vec![0.2];
    other.edcu.feedforward = false;
    let back = SimConfig::from_toml(&other.to_documented_toml()).unwrap();
    assert_eq!(back, other);
}

#[test]
fn docs_door_toml_is_the_printed_default() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/door.toml");
    let text = std::fs::read_to_string(path).expect("docs/door.toml");
    assert_eq!(
        text,
        SimConfig::default().to_documented_toml(),
        "docs/door.toml is stale: regenerate with `doorwatch simulate --print-config > docs/door.toml`"
    );
}

#[test]
fn bad_configurations_are_named() {
    let mut cfg = SimConfig::default();
    cfg.door.stroke_m = -1.0;
    let e = cfg.check().unwrap_err().to_string();
    assert!(e.contains("door.stroke_m"), "{e}");

    let mut cfg = SimConfig::default();
    cfg.edcu.accel_fraction = 0.6;
    cfg.edcu.decel_fraction = 0.6;
    assert!(
        cfg.check()
            .unwrap_err()
            .to_string()
            .contains("accel_fraction")
    );

    let mut cfg = SimConfig::default();
    cfg.sensors.sample_period_s = f64::NAN;
    assert!(
        cfg.check()
            .unwrap_err()
            .to_string()
            .contains("sample_period_s")
    );

    let mut cfg = SimConfig::default();
    cfg.faults.roller.ratios[2] = 0.0;
    let e = cfg.check().unwrap_err().to_string();
    assert!(
        e.contains("faults.roller.ratios") && e.contains("entry 3"),
        "{e}"
    );

    let e = SimConfig::from_toml("[door]\nleaf_mass = 40\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("leaf_mass") && e.contains("line 2"), "{e}");
    let e = SimConfig::from_toml("[sensors]\nencoder_lines = \"many\"\n")
        .unwrap_err()
        .to_string();
    assert!(e.contains("encoder_lines"), "{e}");
    // A partial file keeps every other default.
    let cfg = SimConfig::from_toml("[sensors]\nencoder_lines = 500\n").unwrap();
    assert_eq!(cfg.sensors.encoder_lines, 500);
    assert_eq!(cfg.door, DoorDesign::default());
}

// ---------------------------------------------------------------- profile

#[test]
fn profile_covers_the_stroke_in_the_set_time() {
    let e = EdcuConfig::default();
    for p in [2.5, 2.75, 3.0, 3.5, 4.0] {
        let prof = Profile::new(&e, 0.675, p).unwrap();
        assert!((prof.duration() - p).abs() < 1e-12);
        let (s, v, _) = prof.eval(p - 1e-9);
        assert!((s - 0.675).abs() < 1e-9, "{p}: s {s}");
        assert!((v - e.creep_speed_mps).abs() < 1e-12);
        // s is the integral of v, v the integral of a (midpoint rule), v continuous.
        let n = 200_000;
        let h = p / n as f64;
        let (mut s_int, mut v_prev) = (0.0, 0.0);
        for k in 0..n {
            let (_, vm, _) = prof.eval((k as f64 + 0.5) * h);
            s_int += vm * h;
            let (_, v1, _) = prof.eval((k + 1) as f64 * h);
            assert!(
                (v1 - v_prev).abs() < 1e-3,
                "speed jumps at {}",
                (k + 1) as f64 * h
            );
            v_prev = v1;
        }
        assert!((s_int - 0.675).abs() < 1e-6, "{p}: ∫v = {s_int}");
        let (s0, v0, a0) = prof.eval((prof.t_accel) * 0.5);
        let (s1, v1, _) = prof.eval((prof.t_accel) * 0.5 + 1e-6);
        assert!(((s1 - s0) / 1e-6 - v0).abs() < 1e-5);
        assert!(((v1 - v0) / 1e-6 - a0).abs() < 1e-3);
    }
    assert!(Profile::new(&e, 0.675, 2.4).is_err());
    assert!(Profile::new(&e, 0.675, 4.1).is_err());
    assert!(Profile::new(&e, 0.675, f64::NAN).is_err());
}

// ---------------------------------------------------------------- physics

#[test]
fn stroke_length_duration_and_direction_match_the_setting() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let cfg = sim.config().clone();
    let r = sim.nominal().lead_per_rad;
    for p in [2.5, 3.0, 3.5, 4.0] {
        let (op, _, _, det) = sim.simulate_operation_detail(&spec(p, None), 5).unwrap();
        op.validate().unwrap();
        for (k, d) in Direction::BOTH.into_iter().enumerate() {
            let s = op.strokes.get(d);
            let de = &det[k];
            let n = s.len();
            // Angle moves with the convention: up when opening, down when closing.
            let travel = (s.angle_rad[n - 1] - s.angle_rad[0]) * d.sign();
            let stroke_rad = cfg.door.stroke_m / r;
            assert!(
                (travel - stroke_rad).abs() < 0.0002 / r,
                "{p} {d}: travel {travel} rad vs {stroke_rad} rad"
            );
            // The door reaches the end stop at command + profile_s (within 5 ms; measured
            // −2 ms opening, −0.5 ms closing).
            let tc = de.t_contact.expect("reaches the end stop");
            assert!(
                (tc - (cfg.edcu.pre_roll_s + p)).abs() < 0.005,
                "{p} {d}: contact at {tc}"
            );
            assert!(de.stalled, "switched off by stall detection, not timeout");
            let t_off = de.t_off.unwrap();
            assert!((s.time_s[n - 1] - (t_off + cfg.edcu.standstill_s)).abs() <= 1.001e-3);
            // The voltage stays within the bridge's limit, and the default design has
            // headroom: no saturation even at 2.5 s.
            assert!(de.v_peak <= de.v_limit + 1e-12);
            assert!(de.voltage_v.iter().all(|v| v.abs() <= de.v_limit + 1e-12));
            assert_eq!(de.saturated_fraction, 0.0, "{p} {d}");
            // Sample period as configured.
            assert!((s.sample_period().unwrap() - 1e-3).abs() < 1e-12);
        }
    }
}

#[test]
fn steady_state_current_balances_friction_at_cruise() {
    // Claim: at cruise, i ≈ (α ω + β)/Ke. Tolerance 0.2 % of the mean over the cruise
    // (measured ≤ 0.06 %)
    // (the default healthy friction ripple, 2 × 1 % of β, averages out over many
    // periods); sample by sample within 3 %.
    let sim = Simulator::new(SimConfig::default()).unwrap();
    for p in [2.5, 3.0, 4.0] {
        let prof = Profile::new(&sim.config().edcu, sim.config().door.stroke_m, p).unwrap();
        let (_, truth, _, det) = sim.simulate_operation_detail(&spec(p, None), 11).unwrap();
        for k in 0..2 {
            let de = &det[k];
            let t0 = de.t_command + prof.t_accel + 0.2;
            let t1 = de.t_command + prof.t_accel + prof.t_cruise - 0.05;
            let (mut si, mut sw, mut m) = (0.0, 0.0, 0usize);
            for j in 0..de.time_s.len() {
                if de.time_s[j] >= t0 && de.time_s[j] <= t1 {
                    let w = de.speed_rad_s[j].abs();
                    let expect = (truth[k].alpha * w + truth[k].beta) / truth[k].ke;
                    assert!(
                        rel(de.current_a[j].abs(), expect) < 0.03,
                        "{p} {k} t={}",
                        de.time_s[j]
                    );
                    si += de.current_a[j].abs();
                    sw += w;
                    m += 1;
                }
            }
            assert!(m > 500);
            let (i_mean, w_mean) = (si / m as f64, sw / m as f64);
            let expect = (truth[k].alpha * w_mean + truth[k].beta) / truth[k].ke;
            assert!(
                rel(i_mean, expect) < 0.002,
                "{p} {k}: mean current {i_mean} vs (αω+β)/Ke = {expect}"
            );
            // The cruise speed is the profile's.
            let w_ref = prof.v_cruise / sim.nominal().lead_per_rad;
            assert!(rel(w_mean, w_ref) < 0.005, "{p}: {w_mean} vs {w_ref}");
        }
    }
}

/// Trapezoidal integral of `f(k)` over the samples `k in a..b` with step `h`.
fn trapz(h: f64, a: usize, b: usize, f: impl Fn(usize) -> f64) -> f64 {
    let mut s = 0.0;
    for k in a..b {
        s += 0.5 * h * (f(k) + f(k + 1));
    }
    s
}

#[test]
fn energy_balances_electrically_and_mechanically() {
    // Samples on the internal grid (100 µs) so that the integrals see the true signals.
    let mut cfg = quiet_config();
    cfg.sensors.sample_period_s = 1e-4;
    let sim = Simulator::new(cfg.clone()).unwrap();
    let n = *sim.nominal();
    let (_, truth, _, det) = sim.simulate_operation_detail(&spec(3.0, None), 3).unwrap();
    for k in 0..2 {
        let de = &det[k];
        let h = 1e-4;
        let end = de
            .time_s
            .iter()
            .position(|&t| t >= de.t_contact.unwrap() - 0.01)
            .unwrap();
        let i = &de.current_a;
        let v = &de.voltage_v;
        let w = &de.speed_rad_s;
        // Measured: electrical balance 3e-5, mechanical 1.6e-7 (relative).
        // Electrical: ∫ v i = ∫ Ra i² + ΔLa i²/2 + ∫ Ke_emf ω i. The voltage is held
        // over each control period, so integrate v i per internal step (v constant).
        let mut e_in = 0.0;
        for j in 0..end {
            e_in += v[j] * 0.5 * (i[j] + i[j + 1]) * h;
        }
        let e_r = trapz(h, 0, end, |j| cfg.motor.resistance_ohm * i[j] * i[j]);
        let e_l = 0.5 * cfg.motor.inductance_h * (i[end] * i[end] - i[0] * i[0]);
        let e_emf = trapz(h, 0, end, |j| n.ke_emf * w[j] * i[j]);
        let lhs = e_in;
        let rhs = e_r + e_l + e_emf;
        assert!(
            rel(lhs, rhs) < 2e-4,
            "electrical {k}: {lhs} J in vs {rhs} J"
        );
        // Mechanical: ∫ Ke i ω = ΔJω²/2 + ∫ (α ω² + β |ω|).
        let t = &truth[k];
        let p_in = trapz(h, 0, end, |j| t.ke * i[j] * w[j]);
        let ek = 0.5 * t.j * (w[end] * w[end] - w[0] * w[0]);
        let loss = trapz(h, 0, end, |j| t.alpha * w[j] * w[j] + t.beta * w[j].abs());
        assert!(
            rel(p_in, ek + loss) < 1e-5,
            "mechanical {k}: {p_in} vs {}",
            ek + loss
        );
        // The gearbox loses (1 − η_g) of the electromagnetic power.
        let ratio = p_in / e_emf;
        assert!(
            (ratio - cfg.door.gear_efficiency).abs() < 1e-9,
            "η = {ratio}"
        );
    }
}

#[test]
fn stiction_holds_the_door_until_breakaway_and_it_stops_without_chattering() {
    let sim = Simulator::new(quiet_config()).unwrap();
    let (_, truth, _, det) = sim.simulate_operation_detail(&spec(3.0, None), 3).unwrap();
    let ratio = sim.config().door.stiction_ratio;
    for k in 0..2 {
        let de = &det[k];
        let tb = de.t_breakaway.expect("breaks away");
        assert!(tb > de.t_command);
        // Before breakaway the door stands still although current flows.
        let before: Vec<usize> = (0..de.time_s.len())
            .filter(|&j| de.time_s[j] < tb - 1e-9)
            .collect();
        assert!(before.iter().all(|&j| de.speed_rad_s[j] == 0.0));
        let i_max_before = before
            .iter()
            .map(|&j| de.current_a[j].abs())
            .fold(0.0, f64::max);
        assert!(
            i_max_before * truth[k].ke > 1.05 * truth[k].beta,
            "held against torque"
        );
        assert!(i_max_before * truth[k].ke <= ratio * truth[k].beta * 1.0001);
        // The speed never changes sign during the stroke: no chattering.
        let d = Direction::BOTH[k].sign();
        let t_contact = de.t_contact.unwrap();
        assert!(
            de.time_s
                .iter()
                .zip(&de.speed_rad_s)
                .filter(|(t, _)| **t < t_contact)
                .all(|(_, w)| w * d >= 0.0)
        );
        // After switch-off the door ends at rest (exactly zero speed).
        let tail = de.speed_rad_s.len() - 10;
        assert!(de.speed_rad_s[tail..].iter().all(|w| *w == 0.0));
    }
}

// ---------------------------------------------------------------- determinism, variation

#[test]
fn same_seed_same_operation_different_seed_different() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let s = spec(3.0, Some(Fault::new(FaultKind::Roller, 0.7).unwrap()));
    let a = sim.simulate_operation(&s, 42).unwrap();
    let b = sim.simulate_operation(&s, 42).unwrap();
    assert_eq!(a, b);
    let c = sim.simulate_operation(&s, 43).unwrap();
    assert_ne!(a.0.strokes, c.0.strokes);
    assert_ne!(a.1, c.1);
    assert_ne!(operation_seed(1, 0), operation_seed(1, 1));
    assert_ne!(operation_seed(1, 0), operation_seed(2, 0));
}

#[test]
fn spread_draws_uniformly_around_nominal() {
    let mut cfg = SimConfig::default();
    cfg.variation.spread = 0.5;
    let sim = Simulator::new(cfg).unwrap();
    let nom = sim.nominal().to_table2();
    let mut lo = [f64::INFINITY; 6];
    let mut hi = [0.0f64; 6];
    for seed in 0..40 {
        let (_, t, _) = sim.simulate_operation(&spec(3.0, None), seed).unwrap();
        let v = [t[1].j, t[1].alpha, t[1].beta, t[0].j, t[0].alpha, t[0].beta];
        for k in 0..6 {
            let f = v[k] / nom[k];
            assert!((0.5..=1.5).contains(&f), "factor {f}");
            lo[k] = lo[k].min(f);
            hi[k] = hi[k].max(f);
        }
    }
    for k in 0..6 {
        assert!(
            lo[k] < 0.75 && hi[k] > 1.25,
            "param {k}: {} .. {}",
            lo[k],
            hi[k]
        );
    }
}

#[test]
fn healthy_variation_is_a_few_percent() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let nom = sim.nominal().to_table2();
    let mut f = vec![Vec::new(); 6];
    for seed in 0..60 {
        let (_, t, _) = sim.simulate_operation(&spec(3.0, None), seed).unwrap();
        let v = [t[1].j, t[1].alpha, t[1].beta, t[0].j, t[0].alpha, t[0].beta];
        for k in 0..6 {
            f[k].push(v[k] / nom[k] - 1.0);
        }
    }
    let sig = [0.01, 0.03, 0.02];
    for k in 0..6 {
        let m = f[k].iter().sum::<f64>() / 60.0;
        let sd = (f[k].iter().map(|x| (x - m) * (x - m)).sum::<f64>() / 59.0).sqrt();
        assert!(
            sd > 0.6 * sig[k % 3] && sd < 1.4 * sig[k % 3],
            "{k}: sd {sd}"
        );
        assert!(f[k].iter().all(|x| x.abs() <= 3.0 * sig[k % 3] + 1e-12));
    }
}

// ---------------------------------------------------------------- faults

#[test]
fn severity_zero_is_healthy_and_one_gives_table4() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let (_, healthy, _) = sim.simulate_operation(&spec(3.0, None), 9).unwrap();
    let h = [
        healthy[1].j,
        healthy[1].alpha,
        healthy[1].beta,
        healthy[0].j,
        healthy[0].alpha,
        healthy[0].beta,
    ];
    for kind in FaultKind::ALL {
        let (_, z, a0) = sim
            .simulate_operation(&spec(3.0, Some(Fault::new(kind, 0.0).unwrap())), 9)
            .unwrap();
        assert_eq!(z, healthy, "{kind} at severity 0");
        assert_eq!(a0.label, kind.label());
        let (_, t, a) = sim
            .simulate_operation(&spec(3.0, Some(Fault::new(kind, 1.0).unwrap())), 9)
            .unwrap();
        assert_eq!(a.severity, 1.0);
        let v = [t[1].j, t[1].alpha, t[1].beta, t[0].j, t[0].alpha, t[0].beta];
        let r = kind.ratios(&sim.config().faults);
        for k in 0..6 {
            assert!(((v[k] / h[k]) - r[k]).abs() < 1e-12, "{kind} {k}");
        }
        if kind == FaultKind::Motor {
            assert!((t[0].ke / healthy[0].ke - 0.85).abs() < 1e-12);
        } else {
            assert_eq!(t[0].ke, healthy[0].ke);
        }
    }
    // Half severity: half the shift.
    let (_, t, _) = sim
        .simulate_operation(
            &spec(3.0, Some(Fault::new(FaultKind::Nut, 0.5).unwrap())),
            9,
        )
        .unwrap();
    let r = FaultKind::Nut.ratios(&sim.config().faults);
    assert!((t[0].j / healthy[0].j - (1.0 + 0.5 * (r[3] - 1.0))).abs() < 1e-12);
    assert!(Fault::new(FaultKind::Nut, 1.5).is_err());
}

/// Amplitude of the component of the model residual `Ke i − (J θ'' + α θ' + β d)` at
/// `period` radians of spindle angle, over the cruise (noise-free signals).
fn residual_amplitude(sim: &Simulator, s: &OperationSpec, period: f64) -> [f64; 2] {
    let (_, truth, _, det) = sim.simulate_operation_detail(s, 21).unwrap();
    let prof = Profile::new(&sim.config().edcu, sim.config().door.stroke_m, s.profile_s).unwrap();
    let mut out = [0.0; 2];
    for k in 0..2 {
        let de = &det[k];
        let t = &truth[k];
        let d = Direction::BOTH[k].sign();
        let (mut c, mut sn, mut m) = (0.0, 0.0, 0.0);
        let h = de.time_s[1] - de.time_s[0];
        let t0 = de.t_command + prof.t_accel * 0.5;
        let t1 = de.t_command + prof.t_accel + prof.t_cruise + prof.t_decel * 0.5;
        // Whole number of periods: accumulate then normalise by the angle covered.
        for j in 1..de.time_s.len() - 1 {
            if de.time_s[j] < t0 || de.time_s[j] > t1 {
                continue;
            }
            let acc = (de.speed_rad_s[j + 1] - de.speed_rad_s[j - 1]) / (2.0 * h);
            let r = t.ke * de.current_a[j] - (t.j * acc + t.alpha * de.speed_rad_s[j] + t.beta * d);
            let th = de.angle_rad[j];
            let dth = de.speed_rad_s[j].abs() * h;
            let ph = std::f64::consts::TAU * th / period;
            c += r * ph.cos() * dth;
            sn += r * ph.sin() * dth;
            m += dth;
        }
        out[k] = 2.0 * (c * c + sn * sn).sqrt() / m;
    }
    out
}

#[test]
fn fault_signatures_show_at_their_spatial_frequency() {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let cfg = sim.config();
    let r = sim.nominal().lead_per_rad;
    let roller_period = std::f64::consts::PI * cfg.door.roller_diameter_m / r;
    let nut_period = std::f64::consts::TAU;
    let healthy = spec(3.0, None);
    let roller = spec(3.0, Some(Fault::new(FaultKind::Roller, 1.0).unwrap()));
    let nut = spec(3.0, Some(Fault::new(FaultKind::Nut, 1.0).unwrap()));
    let h_roll = residual_amplitude(&sim, &healthy, roller_period);
    let h_nut = residual_amplitude(&sim, &healthy, nut_period);
    let f_roll = residual_amplitude(&sim, &roller, roller_period);
    let f_nut = residual_amplitude(&sim, &nut, nut_period);
    let f_roll_at_nut = residual_amplitude(&sim, &roller, nut_period);
    // Fundamental of a zero-mean raised-cosine pulse train of peak A and width w:
    // A·w/2·|sinc-like| — computed numerically.
    let (a, w) = (
        cfg.faults.roller.bump_torque_nm,
        cfg.faults.roller.bump_width,
    );
    let nfft = 100_000;
    let (mut c, mut s) = (0.0, 0.0);
    for k in 0..nfft {
        let u = k as f64 / nfft as f64;
        let p = if u < w {
            0.5 * (1.0 - (std::f64::consts::TAU * u / w).cos())
        } else {
            0.0
        };
        c += a * p * (std::f64::consts::TAU * u).cos() / nfft as f64;
        s += a * p * (std::f64::consts::TAU * u).sin() / nfft as f64;
    }
    let bump_fundamental = 2.0 * (c * c + s * s).sqrt();
    for k in 0..2 {
        assert!(
            f_roll[k] > 10.0 * h_roll[k],
            "roller {k}: {} vs healthy {}",
            f_roll[k],
            h_roll[k]
        );
        assert!(
            f_nut[k] > 10.0 * h_nut[k],
            "nut {k}: {} vs healthy {}",
            f_nut[k],
            h_nut[k]
        );
        assert!(
            f_roll_at_nut[k] < 0.2 * f_nut[k],
            "roller shows no nut line"
        );
        assert!(
            rel(f_nut[k], cfg.faults.nut.ripple_torque_nm) < 0.1,
            "nut amp {}",
            f_nut[k]
        );
        assert!(
            rel(f_roll[k], bump_fundamental) < 0.15,
            "roller amp {} vs {bump_fundamental}",
            f_roll[k]
        );
    }
}

#[test]
fn obstruction_and_motor_faults_act() {
    let sim = Simulator::new(quiet_config()).unwrap();
    let (_, _, _, h) = sim.simulate_operation_detail(&spec(3.0, None), 4).unwrap();
    let (_, t, _, o) = sim
        .simulate_operation_detail(
            &spec(3.0, Some(Fault::new(FaultKind::Obstruction, 1.0).unwrap())),
            4,
        )
        .unwrap();
    // The obstruction's extra torque shows as extra current somewhere in the stroke,
    // up to force·r/η / Ke.
    let r = sim.nominal().lead_per_rad;
    let extra = h[0]
        .current_a
        .iter()
        .zip(&o[0].current_a)
        .map(|(a, b)| b - a)
        .fold(f64::MIN, f64::max);
    let expect = 60.0 * r / sim.config().door.screw_efficiency_open / t[0].ke;
    assert!(
        extra > 0.5 * expect && extra < 1.5 * expect,
        "{extra} vs {expect}"
    );
    let (_, tm, _, m) = sim
        .simulate_operation_detail(
            &spec(3.0, Some(Fault::new(FaultKind::Motor, 1.0).unwrap())),
            4,
        )
        .unwrap();
    // Weaker motor: same torque needs 1/0.85 the current.
    let mid = h[0].current_a.len() / 2;
    assert!(rel(m[0].current_a[mid] / h[0].current_a[mid], 1.0 / 0.85) < 0.02);
    assert!((tm[0].ke - 0.85 * sim.nominal().ke).abs() < 1e-12);
}

// ---------------------------------------------------------------- plans and parsing

#[test]
fn plans_have_exact_counts_even_profiles_and_unique_ids() {
    let plan = PlanOptions {
        operations: 600,
        doors: door_ids("4", "T01-D").unwrap(),
        severity: [0.5, 1.0],
        ..PlanOptions::default()
    };
    let specs = plan.build().unwrap();
    assert_eq!(specs.len(), 600);
    let mut counts = std::collections::BTreeMap::new();
    for s in &specs {
        *counts
            .entry((s.label(), (s.profile_s * 10.0) as i64))
            .or_insert(0) += 1;
        if let Some(f) = s.fault {
            assert!((0.5..=1.0).contains(&f.severity));
        }
    }
    assert_eq!(counts.len(), 12);
    assert!(counts.values().all(|&c| c == 50), "{counts:?}");
    let ids: std::collections::BTreeSet<_> = specs.iter().map(|s| &s.operation_id).collect();
    assert_eq!(ids.len(), 600);
    assert_eq!(specs[0].operation_id, "001");
    assert_eq!(specs[5].door_id, "T01-D2");
    // Deterministic, and seed-dependent.
    assert_eq!(plan.build().unwrap(), specs);
    let other = PlanOptions {
        seed: 2,
        ..plan.clone()
    }
    .build()
    .unwrap();
    assert_ne!(other, specs);
    // 200 operations: every class and the whole plan spread over the profiles ±1.
    let specs = PlanOptions {
        operations: 200,
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    for label in [None, Some("normal"), Some("roller"), Some("nut")] {
        let mut per = std::collections::BTreeMap::new();
        for s in specs
            .iter()
            .filter(|s| label.is_none_or(|l| s.label() == l))
        {
            *per.entry((s.profile_s * 10.0) as i64).or_insert(0usize) += 1;
        }
        let (lo, hi) = (per.values().min().unwrap(), per.values().max().unwrap());
        assert!(per.len() == 4 && hi - lo <= 1, "{label:?}: {per:?}");
    }
    // Largest remainder: 10 operations at 0.5/0.25/0.25 → 5, 3, 2 (ties to the first).
    let specs = PlanOptions {
        operations: 10,
        mix: parse_mix("normal=0.5,roller=0.25,nut=0.25").unwrap(),
        shuffle: false,
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    let n = |l: &str| specs.iter().filter(|s| s.label() == l).count();
    assert_eq!((n("normal"), n("roller"), n("nut")), (5, 3, 2));
    assert!(
        PlanOptions {
            operations: 0,
            ..PlanOptions::default()
        }
        .build()
        .is_err()
    );
    assert!(
        PlanOptions {
            severity: [0.9, 0.5],
            ..PlanOptions::default()
        }
        .build()
        .is_err()
    );
}

#[test]
fn parsers_accept_the_documented_forms_and_explain_the_rest() {
    assert_eq!(parse_duration("1ms").unwrap(), 1e-3);
    assert_eq!(parse_duration("256us").unwrap(), 256e-6);
    assert_eq!(parse_duration("256µs").unwrap(), 256e-6);
    assert_eq!(parse_duration("0.001").unwrap(), 1e-3);
    assert_eq!(parse_duration("4.096ms").unwrap(), 4.096e-3);
    assert!(parse_duration("fast").unwrap_err().contains("256us"));
    assert!(parse_duration("-1ms").is_err());
    assert_eq!(parse_severity("0.7").unwrap(), [0.7, 0.7]);
    assert_eq!(parse_severity("0.5..1.0").unwrap(), [0.5, 1.0]);
    assert_eq!(parse_severity("0.5..=1").unwrap(), [0.5, 1.0]);
    assert_eq!(parse_severity("0.2-0.4").unwrap(), [0.2, 0.4]);
    assert!(
        parse_severity("1.5")
            .unwrap_err()
            .contains("outside [0, 1]")
    );
    assert!(parse_severity("0.9..0.1").unwrap_err().contains("empty"));
    assert!(
        parse_mix("normal=1,wheel=2")
            .unwrap_err()
            .contains("roller")
    );
    assert!(parse_mix("normal").unwrap_err().contains("CLASS=WEIGHT"));
    assert!(parse_mix("normal=x").unwrap_err().contains("not a number"));
    assert!(
        parse_mix("normal=1,normal=2")
            .unwrap_err()
            .contains("twice")
    );
    assert_eq!(
        door_ids("3", "T9-D").unwrap(),
        vec!["T9-D1", "T9-D2", "T9-D3"]
    );
    assert_eq!(door_ids("A, B", "x").unwrap(), vec!["A", "B"]);
    assert!(door_ids("0", "x").is_err());
    assert!(door_ids("A,A", "x").is_err());
}
