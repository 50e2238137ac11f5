//! The simulator configuration as documented TOML: every section's comment and every
//! key's meaning and unit (`doorwatch simulate --print-config`, `docs/door.toml`).

use super::config::SimConfig;

/// One documented key of a section.
struct Key {
    name: &'static str,
    value: toml::Value,
    doc: &'static str,
}

fn key(name: &'static str, value: impl Into<toml::Value>, doc: &'static str) -> Key {
    Key {
        name,
        value: value.into(),
        doc,
    }
}

fn arr(v: &[f64]) -> toml::Value {
    toml::Value::Array(v.iter().map(|x| toml::Value::Float(*x)).collect())
}

impl SimConfig {
    /// The documented sections: name, comment lines, keys.
    fn documented_sections(&self) -> Vec<(&'static str, &'static str, Vec<Key>)> {
        let d = &self.door;
        let m = &self.motor;
        let e = &self.edcu;
        let s = &self.sensors;
        let v = &self.variation;
        let f = &self.faults;
        let fl = &self.fleet;
        let a = &fl.ambient;
        vec![
            (
                "door",
                "Mechanical design: a bi-parting door, one motor, a gearbox and a lead screw with\n\
                 left- and right-hand threads (one nut per leaf). The encoder sits on the spindle,\n\
                 so J, alpha, beta and Ke are referred to the spindle:\n\
                 \x20 Ke    = N eta_g k_m\n\
                 \x20 J     = N^2 eta_g J_rotor + J_spindle + M r^2 / eta_d\n\
                 \x20 alpha = N^2 eta_g alpha_motor + alpha_bearing + c_d r^2 / eta_d\n\
                 \x20 beta  = N eta_g beta_motor + beta_bearing + F_d r / eta_d\n\
                 with r = lead / 2 pi, M = leaves x (leaf + carriage mass), d = open or close.\n\
                 The defaults give the paper's Table 4 healthy values to within 0.5 %.",
                vec![
                    key(
                        "stroke_m",
                        d.stroke_m,
                        "travel of each leaf from closed to open, m",
                    ),
                    key("leaves", i64::from(d.leaves), "number of leaves"),
                    key("leaf_mass_kg", d.leaf_mass_kg, "mass of one leaf, kg"),
                    key(
                        "carriage_mass_kg",
                        d.carriage_mass_kg,
                        "mass of one leaf's carriage (hanger, rollers, nut), kg",
                    ),
                    key(
                        "lead_m",
                        d.lead_m,
                        "screw lead (leaf travel per spindle revolution), m",
                    ),
                    key("gear_ratio", d.gear_ratio, "gear ratio motor : spindle"),
                    key("gear_efficiency", d.gear_efficiency, "gearbox efficiency"),
                    key(
                        "screw_efficiency_open",
                        d.screw_efficiency_open,
                        "screw-nut efficiency opening (load on one thread flank)",
                    ),
                    key(
                        "screw_efficiency_close",
                        d.screw_efficiency_close,
                        "screw-nut efficiency closing (load on the other flank)",
                    ),
                    key(
                        "rotor_inertia_kgm2",
                        d.rotor_inertia_kgm2,
                        "motor rotor + gear input stage inertia at the motor shaft, kg m^2",
                    ),
                    key(
                        "spindle_inertia_kgm2",
                        d.spindle_inertia_kgm2,
                        "spindle (20 mm x 1.5 m steel) + coupling inertia, kg m^2",
                    ),
                    key(
                        "motor_viscous_nms",
                        d.motor_viscous_nms,
                        "motor viscous friction at the motor shaft, N m s/rad",
                    ),
                    key(
                        "motor_coulomb_nm",
                        d.motor_coulomb_nm,
                        "motor brush/bearing Coulomb friction at the motor shaft, N m",
                    ),
                    key(
                        "bearing_viscous_nms",
                        d.bearing_viscous_nms,
                        "spindle bearing viscous friction, N m s/rad",
                    ),
                    key(
                        "bearing_coulomb_nm",
                        d.bearing_coulomb_nm,
                        "spindle bearing and seal Coulomb friction, N m",
                    ),
                    key(
                        "leaf_viscous_open_nspm",
                        d.leaf_viscous_open_nspm,
                        "viscous resistance of the leaves opening (seals, brushes), N s/m",
                    ),
                    key(
                        "leaf_viscous_close_nspm",
                        d.leaf_viscous_close_nspm,
                        "viscous resistance of the leaves closing, N s/m",
                    ),
                    key(
                        "leaf_coulomb_open_n",
                        d.leaf_coulomb_open_n,
                        "Coulomb resistance of the leaves opening (guides, seals), N",
                    ),
                    key(
                        "leaf_coulomb_close_n",
                        d.leaf_coulomb_close_n,
                        "Coulomb resistance of the leaves closing, N",
                    ),
                    key(
                        "stiction_ratio",
                        d.stiction_ratio,
                        "static (breakaway) over Coulomb friction, >= 1",
                    ),
                    key(
                        "roller_diameter_m",
                        d.roller_diameter_m,
                        "carriage roller diameter, m (a flat spot bumps every pi D of travel)",
                    ),
                    key(
                        "end_stop_stiffness_npm",
                        d.end_stop_stiffness_npm,
                        "end-stop buffer stiffness, N/m",
                    ),
                    key(
                        "end_stop_damping_nspm",
                        d.end_stop_damping_nspm,
                        "end-stop buffer damping, N s/m",
                    ),
                ],
            ),
            (
                "motor",
                "Permanent-magnet DC motor, La di/dt = v - Ra i - Ke_emf w, fed by a PWM H-bridge.",
                vec![
                    key(
                        "resistance_ohm",
                        m.resistance_ohm,
                        "armature resistance Ra, ohm",
                    ),
                    key("inductance_h", m.inductance_h, "armature inductance La, H"),
                    key(
                        "torque_constant_nm_per_a",
                        m.torque_constant_nm_per_a,
                        "torque constant at the motor shaft, N m/A (= back-EMF constant, V s/rad)",
                    ),
                    key("supply_v", m.supply_v, "H-bridge supply, V"),
                    key(
                        "max_duty",
                        m.max_duty,
                        "largest duty cycle: the voltage saturates at +-max_duty x supply_v",
                    ),
                    key(
                        "current_limit_a",
                        m.current_limit_a,
                        "current limit of the EDCU's current loop, A",
                    ),
                ],
            ),
            (
                "edcu",
                "Door control unit. Each stroke is recorded from t = 0; the motion command comes at\n\
                 t = pre_roll_s. profile_s (the open/close time setting) is the duration of the\n\
                 reference motion from the command until the reference reaches the end stop: a\n\
                 jerk-limited trapezoid (raised-cosine ramps) over stroke - creep_distance_m ending at\n\
                 the creep speed, then the creep over creep_distance_m. The reference runs on\n\
                 overtravel_m into the stop; after stall_time_s at stall within end_window_m of the\n\
                 stop the bridge is switched off and standstill_s more is recorded (a stall elsewhere\n\
                 runs into timeout_s). Control: position P -> speed PI -> current PI,\n\
                 all every control_period_s, with torque feed-forward from the nominal door.",
                vec![
                    key(
                        "profile_range_s",
                        arr(&e.profile_range_s),
                        "accepted open/close time settings [min, max], s",
                    ),
                    key(
                        "accel_fraction",
                        e.accel_fraction,
                        "fraction of the trapezoid's time spent accelerating",
                    ),
                    key(
                        "decel_fraction",
                        e.decel_fraction,
                        "fraction of the trapezoid's time spent decelerating to creep",
                    ),
                    key(
                        "creep_distance_m",
                        e.creep_distance_m,
                        "leaf travel at creep speed before the end stop, m",
                    ),
                    key("creep_speed_mps", e.creep_speed_mps, "creep speed, m/s"),
                    key(
                        "overtravel_m",
                        e.overtravel_m,
                        "how far the reference runs into the end stop, m",
                    ),
                    key(
                        "stall_time_s",
                        e.stall_time_s,
                        "time at stall before the bridge is switched off, s",
                    ),
                    key(
                        "end_window_m",
                        e.end_window_m,
                        "a stall ends the stroke only this close to the end stop, m",
                    ),
                    key(
                        "pre_roll_s",
                        e.pre_roll_s,
                        "recorded standstill before the motion command, s",
                    ),
                    key(
                        "standstill_s",
                        e.standstill_s,
                        "recorded standstill after switch-off, s",
                    ),
                    key(
                        "timeout_s",
                        e.timeout_s,
                        "latest switch-off after the end of the profile, s",
                    ),
                    key(
                        "control_period_s",
                        e.control_period_s,
                        "control period of all loops, s",
                    ),
                    key(
                        "speed_window_s",
                        e.speed_window_s,
                        "window of the encoder speed (count difference), s",
                    ),
                    key(
                        "position_gain_per_s",
                        e.position_gain_per_s,
                        "position loop gain, 1/s",
                    ),
                    key(
                        "speed_bandwidth_rad_s",
                        e.speed_bandwidth_rad_s,
                        "speed loop crossover, rad/s",
                    ),
                    key(
                        "current_bandwidth_rad_s",
                        e.current_bandwidth_rad_s,
                        "current loop crossover, rad/s",
                    ),
                    key(
                        "feedforward",
                        e.feedforward,
                        "torque feed-forward from the nominal door parameters",
                    ),
                ],
            ),
            (
                "sensors",
                "Sensors and recording.",
                vec![
                    key(
                        "sample_period_s",
                        s.sample_period_s,
                        "sample period of the recorded signals, s (paper: 0.000256)",
                    ),
                    key(
                        "encoder_lines",
                        i64::from(s.encoder_lines),
                        "encoder lines per spindle revolution (x4 counts)",
                    ),
                    key(
                        "current_noise_a",
                        s.current_noise_a,
                        "current sensor noise (standard deviation), A",
                    ),
                    key(
                        "current_lsb_a",
                        s.current_lsb_a,
                        "current ADC step, A (0: none); default 12 bit over +-20 A",
                    ),
                    key(
                        "voltage_noise_v",
                        s.voltage_noise_v,
                        "voltage measurement noise (standard deviation), V",
                    ),
                    key(
                        "voltage_lsb_v",
                        s.voltage_lsb_v,
                        "voltage ADC step, V (0: none); default 12 bit over +-50 V",
                    ),
                ],
            ),
            (
                "variation",
                "Variation of healthy operations (per operation, independent per parameter and\n\
                 direction) and of doors (fixed per door id).",
                vec![
                    key(
                        "j_sigma",
                        v.j_sigma,
                        "relative standard deviation of J per operation (cut at 3 sigma)",
                    ),
                    key(
                        "alpha_sigma",
                        v.alpha_sigma,
                        "relative standard deviation of alpha per operation",
                    ),
                    key(
                        "beta_sigma",
                        v.beta_sigma,
                        "relative standard deviation of beta per operation",
                    ),
                    key(
                        "spread",
                        v.spread,
                        "if > 0: J, alpha, beta uniform in [1 - spread, 1 + spread] x nominal instead",
                    ),
                    key(
                        "door_sigma",
                        v.door_sigma,
                        "relative standard deviation of J, alpha, beta between doors",
                    ),
                    key(
                        "ripple_fraction",
                        v.ripple_fraction,
                        "healthy friction ripple along the stroke, per sine, fraction of beta",
                    ),
                    key(
                        "ripple_wavelengths_m",
                        arr(&v.ripple_wavelengths_m),
                        "wavelengths of the friction ripple along the leaf travel, m",
                    ),
                ],
            ),
            (
                "faults.roller",
                "Faults. Severity s in [0, 1] scales each parameter as p = p_healthy (1 + s (r - 1)),\n\
                 r from `ratios` in Table 2 order [J_c, alpha_c, beta_c, J_o, alpha_o, beta_o], and\n\
                 scales the fault's signature. Roller: Table 4 shifts (defaults are the exact\n\
                 quotients of Table 4) and a flat spot bumping once per roller revolution.",
                vec![
                    key(
                        "ratios",
                        arr(&f.roller.ratios),
                        "fault/normal at severity 1",
                    ),
                    key(
                        "bump_torque_nm",
                        f.roller.bump_torque_nm,
                        "peak of the flat-spot bump at severity 1, N m (zero-mean pulse train)",
                    ),
                    key(
                        "bump_width",
                        f.roller.bump_width,
                        "bump width as a fraction of the roller circumference",
                    ),
                ],
            ),
            (
                "faults.nut",
                "Drive-nut wear: Table 4 shifts and a once-per-spindle-revolution friction ripple.",
                vec![
                    key("ratios", arr(&f.nut.ratios), "fault/normal at severity 1"),
                    key(
                        "ripple_torque_nm",
                        f.nut.ripple_torque_nm,
                        "once-per-revolution ripple amplitude at severity 1, N m",
                    ),
                ],
            ),
            (
                "faults.lubrication",
                "Loss of lubrication: friction up in both directions.",
                vec![key(
                    "ratios",
                    arr(&f.lubrication.ratios),
                    "fault/normal at severity 1",
                )],
            ),
            (
                "faults.obstruction",
                "A local obstruction on the guide: a resisting force over a short length, centre\n\
                 drawn per operation. Not in the model: truth.csv keeps the healthy parameters.",
                vec![
                    key(
                        "ratios",
                        arr(&f.obstruction.ratios),
                        "fault/normal at severity 1",
                    ),
                    key(
                        "force_n",
                        f.obstruction.force_n,
                        "peak resisting force at severity 1, N",
                    ),
                    key(
                        "width_m",
                        f.obstruction.width_m,
                        "length of the obstructed part, m",
                    ),
                    key(
                        "position_range_m",
                        arr(&f.obstruction.position_range_m),
                        "range of the obstruction's centre along the leaf travel, m",
                    ),
                ],
            ),
            (
                "faults.motor",
                "Motor wear: the torque and back-EMF constants drop. truth.csv gives the reduced Ke,\n\
                 dataset.toml the nominal one.",
                vec![
                    key("ratios", arr(&f.motor.ratios), "fault/normal at severity 1"),
                    key(
                        "torque_loss",
                        f.motor.torque_loss,
                        "relative loss of the torque constant at severity 1",
                    ),
                ],
            ),
            (
                "solver",
                "Numerical integration: fixed-step RK4 on (i, theta, omega) with a stick/slip\n\
                 friction switch; samples are cubic-Hermite interpolated between steps.",
                vec![key(
                    "max_step_s",
                    self.solver.max_step_s,
                    "largest internal step, s (a divisor of the control period)",
                )],
            ),
            (
                "fleet",
                "Fleet histories (doorwatch simulate --fleet; unused otherwise): trains x doors_per_train\n\
                 doors (ids T01-D1 ...), each with healthy factors on J, alpha, beta drawn once per door\n\
                 (lognormal, mean 1, relative sd door_*_sd; both directions), operated\n\
                 operations_per_day times a day (a real door: ~300; this is a thinned history) at\n\
                 random times within the service hours (one per equal slot), under one ambient\n\
                 temperature series ([fleet.ambient]). round(faulty_fraction x doors) doors develop\n\
                 a fault (kinds in turn): onset at a random operation after onset_after_ops, severity\n\
                 1/g, 2/g, ..., 1 over g operations (g uniform in growth_ops), 1 for\n\
                 maintenance_after_ops more operations, then a repair event and healthy again.",
                vec![
                    key(
                        "trains",
                        i64::from(fl.trains),
                        "number of trains (T01, T02, ...)",
                    ),
                    key(
                        "doors_per_train",
                        i64::from(fl.doors_per_train),
                        "doors per train (D1 ... Dn)",
                    ),
                    key(
                        "start",
                        fl.start.as_str(),
                        "start of the history, RFC 3339; day k begins k days later",
                    ),
                    key("days", i64::from(fl.days), "length of the history, days"),
                    key(
                        "operations_per_day",
                        i64::from(fl.operations_per_day),
                        "operations per door and day (a real door: ~300)",
                    ),
                    key(
                        "service_hours",
                        arr(&fl.service_hours),
                        "[from, to], hours after the start of each day",
                    ),
                    key(
                        "profiles",
                        arr(&fl.profiles),
                        "open/close time settings, s; door k uses entry k mod len",
                    ),
                    key(
                        "door_j_sd",
                        fl.door_j_sd,
                        "relative sd of the door-to-door factor on J",
                    ),
                    key(
                        "door_alpha_sd",
                        fl.door_alpha_sd,
                        "relative sd of the door-to-door factor on alpha",
                    ),
                    key(
                        "door_beta_sd",
                        fl.door_beta_sd,
                        "relative sd of the door-to-door factor on beta",
                    ),
                    key(
                        "faulty_fraction",
                        fl.faulty_fraction,
                        "fraction of the doors that develop a fault",
                    ),
                    key(
                        "fault_kinds",
                        toml::Value::Array(
                            fl.fault_kinds
                                .iter()
                                .map(|k| toml::Value::String(k.label().into()))
                                .collect(),
                        ),
                        "kinds of fault, given in turn to the faulty doors",
                    ),
                    key(
                        "onset_after_ops",
                        i64::from(fl.onset_after_ops),
                        "a fault starts after at least this many healthy operations",
                    ),
                    key(
                        "growth_ops",
                        toml::Value::Array(
                            fl.growth_ops
                                .iter()
                                .map(|g| toml::Value::Integer(i64::from(*g)))
                                .collect(),
                        ),
                        "[min, max] operations over which the severity rises 0 -> 1",
                    ),
                    key(
                        "maintenance_after_ops",
                        i64::from(fl.maintenance_after_ops),
                        "operations at severity 1 before the repair",
                    ),
                    key(
                        "routine_maintenance_fraction",
                        fl.routine_maintenance_fraction,
                        "fraction of the healthy doors with one routine maintenance event",
                    ),
                    key(
                        "write_ambient",
                        fl.write_ambient,
                        "write ambient_c to the manifest (false: --no-ambient)",
                    ),
                ],
            ),
            (
                "fleet.ambient",
                "Ambient temperature, one series for the fleet, clipped to [min_c, max_c]:\n\
                 \x20 T(t) = m(t) - A cos(2 pi (h - coldest_hour)/24) + w(t)\n\
                 \x20 m(t) = (W + S)/2 - (S - W)/2 cos(2 pi (day_of_year - coldest_day)/365.25)\n\
                 \x20 w: daily AR(1), w_d = phi w_(d-1) + sd sqrt(1 - phi^2) z_d, linear within a day\n\
                 (h: hours after the start of the day). Friction follows the temperature at the start\n\
                 of each operation (ambient_c, rounded to 0.1 C); J does not:\n\
                 \x20 alpha(T) = alpha exp(alpha_per_c (reference_c - T))\n\
                 \x20 beta(T)  = beta exp(beta_per_c (reference_c - T))\n\
                 The defaults give alpha +40 % and beta +6 % at -10 C.",
                vec![
                    key(
                        "winter_mean_c",
                        a.winter_mean_c,
                        "seasonal mean W on the coldest day, C",
                    ),
                    key(
                        "summer_mean_c",
                        a.summer_mean_c,
                        "seasonal mean S half a year later, C",
                    ),
                    key(
                        "coldest_day",
                        a.coldest_day,
                        "day of the year (1 = 1 January) of the coldest mean",
                    ),
                    key(
                        "daily_amplitude_c",
                        a.daily_amplitude_c,
                        "amplitude A of the daily cycle, C",
                    ),
                    key("coldest_hour", a.coldest_hour, "hour of the daily minimum"),
                    key(
                        "weather_sd_c",
                        a.weather_sd_c,
                        "standard deviation of the day-to-day weather, C",
                    ),
                    key(
                        "weather_correlation",
                        a.weather_correlation,
                        "day-to-day correlation phi of the weather",
                    ),
                    key("min_c", a.min_c, "lowest temperature, C"),
                    key("max_c", a.max_c, "highest temperature, C"),
                    key(
                        "reference_c",
                        a.reference_c,
                        "temperature of the healthy parameters, C",
                    ),
                    key(
                        "alpha_per_c",
                        a.alpha_per_c,
                        "k_alpha: rise of alpha per C below the reference, 1/C",
                    ),
                    key(
                        "beta_per_c",
                        a.beta_per_c,
                        "k_beta: rise of beta per C below the reference, 1/C",
                    ),
                ],
            ),
        ]
    }

    /// The configuration as commented TOML: every key with its meaning and unit. Reading
    /// it back gives the same configuration.
    pub fn to_documented_toml(&self) -> String {
        let mut out = String::new();
        out.push_str(
            "# doorwatch simulator configuration (doorwatch simulate --config FILE).\n\
             # Every key is optional; a missing key takes the built-in default shown here.\n\
             # Printed by `doorwatch simulate --print-config`; described in docs/simulator.md.\n",
        );
        for (name, doc, keys) in self.documented_sections() {
            out.push('\n');
            for line in doc.lines() {
                out.push_str("# ");
                out.push_str(line);
                out.push('\n');
            }
            out.push('[');
            out.push_str(name);
            out.push_str("]\n");
            let width = keys.iter().map(|k| k.name.len()).max().unwrap_or(0);
            for k in keys {
                let value = k.value.to_string();
                let entry = format!("{:width$} = {value}", k.name);
                out.push_str(&format!("{entry:48} # {}\n", k.doc));
            }
        }
        out
    }

    /// Names of the keys [`to_documented_toml`](Self::to_documented_toml) prints, as
    /// `section.key` (for the test that nothing is missing).
    pub fn documented_keys(&self) -> Vec<String> {
        let mut v = Vec::new();
        for (name, _, keys) in self.documented_sections() {
            for k in keys {
                v.push(format!("{name}.{}", k.name));
            }
        }
        v
    }
}
