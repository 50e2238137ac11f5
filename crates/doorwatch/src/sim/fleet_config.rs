//! The `[fleet]` section: doors in a fleet (`doorwatch simulate --fleet`).
//!
//! A fleet is `trains × doors_per_train` doors, each with its own healthy factors on
//! J, α, β, operated at random times over `days` days under one ambient temperature
//! series, some of them developing a fault that grows and is repaired. The plan is
//! built by [`FleetPlan::build`](super::FleetPlan::build); the physics stays the
//! simulator's. Model and defaults: `docs/simulator.md`, "Fleet histories".

use super::SimError;
use super::config::{bad, range};
use super::fault::FaultKind;
use serde::{Deserialize, Serialize};

/// A fleet of doors and their histories.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FleetConfig {
    /// Number of trains (ids `T01`, `T02`, …).
    pub trains: u32,
    /// Doors per train (ids `T01-D1` … `T01-D<n>`).
    pub doors_per_train: u32,
    /// Start of the history, RFC 3339 (day `k` begins `k` days after it).
    pub start: String,
    /// Length of the history, days.
    pub days: u32,
    /// Operations per door and day. A real door makes ~300; the default is a thinned
    /// history so that the default fleet is cheap to simulate.
    pub operations_per_day: u32,
    /// Service hours `[from, to]`, hours after the start of each day; operations fall
    /// at random times within them (one per equal slot), strictly increasing per door.
    pub service_hours: [f64; 2],
    /// Open/close time settings, s; door `k` (in id order) uses entry `k mod len`.
    pub profiles: Vec<f64>,
    /// Relative standard deviation of the door-to-door factor on J (lognormal, mean 1).
    pub door_j_sd: f64,
    /// Relative standard deviation of the door-to-door factor on α.
    pub door_alpha_sd: f64,
    /// Relative standard deviation of the door-to-door factor on β.
    pub door_beta_sd: f64,
    /// Fraction of the doors that develop a fault (rounded to a number of doors).
    pub faulty_fraction: f64,
    /// Kinds of fault, given in turn to the faulty doors.
    pub fault_kinds: Vec<FaultKind>,
    /// A fault starts at the earliest after this many healthy operations of its door.
    pub onset_after_ops: u32,
    /// Operations over which the severity rises linearly from 0 to 1, drawn uniformly
    /// in `[min, max]` per faulty door.
    pub growth_ops: [u32; 2],
    /// Operations at full severity before the repair (a maintenance event) that makes
    /// the door healthy again.
    pub maintenance_after_ops: u32,
    /// Fraction of the healthy doors that get one routine maintenance event (no fault,
    /// parameters unchanged) at a random operation in the middle half of the history.
    pub routine_maintenance_fraction: f64,
    /// Write `ambient_c` to the manifest (`false`: the temperature still acts, but the
    /// data do not tell it).
    pub write_ambient: bool,
    /// The ambient temperature and its effect on friction.
    pub ambient: AmbientConfig,
}

impl Default for FleetConfig {
    fn default() -> Self {
        Self {
            trains: 4,
            doors_per_train: 6,
            start: "2026-01-05T00:00:00Z".into(),
            days: 60,
            operations_per_day: 4,
            service_hours: [5.0, 24.0],
            profiles: vec![3.0],
            door_j_sd: 0.05,
            door_alpha_sd: 0.20,
            door_beta_sd: 0.20,
            faulty_fraction: 1.0 / 3.0,
            fault_kinds: vec![FaultKind::Roller, FaultKind::Nut],
            onset_after_ops: 30,
            growth_ops: [20, 60],
            maintenance_after_ops: 15,
            routine_maintenance_fraction: 0.25,
            write_ambient: true,
            ambient: AmbientConfig::default(),
        }
    }
}

/// One ambient temperature series for the whole fleet (a city), and the friction's
/// dependence on it.
///
/// `T(t) = clip(m(t) − A cos(2π (h(t) − h_c)/24) + w(t), min_c, max_c)` with the seasonal
/// mean `m(t) = (W + S)/2 − (S − W)/2 · cos(2π (doy(t) − coldest_day)/365.25)`, `h` the
/// hour of the day, and `w` the weather: an AR(1) series of daily values
/// `w_d = φ w_{d−1} + σ √(1 − φ²) z_d` (stationary standard deviation σ), linear between
/// the starts of the days. Friction: `α(T) = α · exp(k_α (T_ref − T))`,
/// `β(T) = β · exp(k_β (T_ref − T))`; `J` does not depend on the temperature.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AmbientConfig {
    /// Seasonal mean on the coldest day of the year `W`, °C.
    pub winter_mean_c: f64,
    /// Seasonal mean half a year later `S`, °C.
    pub summer_mean_c: f64,
    /// Day of the year (1 = 1 January) with the coldest seasonal mean.
    pub coldest_day: f64,
    /// Amplitude `A` of the daily cycle, °C.
    pub daily_amplitude_c: f64,
    /// Hour of the day `h_c` of the daily minimum.
    pub coldest_hour: f64,
    /// Stationary standard deviation `σ` of the day-to-day weather, °C.
    pub weather_sd_c: f64,
    /// Day-to-day correlation `φ` of the weather.
    pub weather_correlation: f64,
    /// Lowest temperature, °C (the series is clipped).
    pub min_c: f64,
    /// Highest temperature, °C.
    pub max_c: f64,
    /// Reference temperature `T_ref` of the healthy parameters, °C.
    pub reference_c: f64,
    /// `k_α`: relative rise of α per °C below the reference (exponential), 1/°C.
    pub alpha_per_c: f64,
    /// `k_β`: relative rise of β per °C below the reference, 1/°C.
    pub beta_per_c: f64,
}

impl Default for AmbientConfig {
    fn default() -> Self {
        Self {
            winter_mean_c: -1.0,
            summer_mean_c: 19.0,
            coldest_day: 20.0,
            daily_amplitude_c: 6.0,
            coldest_hour: 5.0,
            weather_sd_c: 3.0,
            weather_correlation: 0.7,
            min_c: -10.0,
            max_c: 30.0,
            reference_c: 20.0,
            // exp(30 k) = 1.40 and 1.06: α +40 %, β +6 % at −10 °C.
            alpha_per_c: 0.0112,
            beta_per_c: 0.00194,
        }
    }
}

/// Largest number of doors in a fleet.
pub const MAX_FLEET_DOORS: u64 = 100_000;
/// Largest number of operations in a fleet history.
pub const MAX_FLEET_OPERATIONS: u64 = 10_000_000;
/// Shortest slot per operation within the service hours, s (an operation lasts ~7 s).
pub const MIN_SLOT_S: f64 = 20.0;

impl FleetConfig {
    /// The start as a timestamp.
    pub fn start_time(&self) -> Result<jiff::Timestamp, SimError> {
        self.start.trim().parse::<jiff::Timestamp>().map_err(|e| {
            bad(
                "fleet.start",
                format!(
                    "`{}` is not an RFC 3339 time such as 2026-01-05T00:00:00Z: {e}",
                    self.start
                ),
            )
        })
    }

    /// Number of doors.
    pub fn doors(&self) -> u64 {
        u64::from(self.trains) * u64::from(self.doors_per_train)
    }

    /// Operations per door over the whole history.
    pub fn operations_per_door(&self) -> u64 {
        u64::from(self.days) * u64::from(self.operations_per_day)
    }

    /// Checks every setting; the first bad one is named. `profile_range_s` is the
    /// EDCU's accepted range of settings.
    pub fn check(&self, profile_range_s: [f64; 2]) -> Result<(), SimError> {
        if self.trains == 0 || self.trains > 999 {
            return Err(bad(
                "fleet.trains",
                format!("{} must be 1 to 999", self.trains),
            ));
        }
        if self.doors_per_train == 0 || self.doors_per_train > 99 {
            return Err(bad(
                "fleet.doors_per_train",
                format!("{} must be 1 to 99", self.doors_per_train),
            ));
        }
        if self.doors() > MAX_FLEET_DOORS {
            return Err(bad(
                "fleet.trains",
                format!(
                    "{} doors: at most {MAX_FLEET_DOORS} (trains x doors_per_train)",
                    self.doors()
                ),
            ));
        }
        self.start_time()?;
        if self.days == 0 || self.days > 3660 {
            return Err(bad(
                "fleet.days",
                format!("{} must be 1 to 3660", self.days),
            ));
        }
        let [from, to] = self.service_hours;
        if !(from.is_finite() && to.is_finite() && 0.0 <= from && from < to && to <= 24.0) {
            return Err(bad(
                "fleet.service_hours",
                format!("[{from}, {to}] must satisfy 0 <= from < to <= 24"),
            ));
        }
        let window_s = (to - from) * 3600.0;
        let most = (window_s / MIN_SLOT_S).floor();
        if self.operations_per_day == 0 || f64::from(self.operations_per_day) > most {
            return Err(bad(
                "fleet.operations_per_day",
                format!(
                    "{} must be 1 to {most} ({MIN_SLOT_S} s per operation within the service hours)",
                    self.operations_per_day
                ),
            ));
        }
        let total = self.doors() * self.operations_per_door();
        if total > MAX_FLEET_OPERATIONS {
            return Err(bad(
                "fleet.operations_per_day",
                format!("{total} operations in all: at most {MAX_FLEET_OPERATIONS}"),
            ));
        }
        if self.profiles.is_empty() || self.profiles.len() > 64 {
            return Err(bad(
                "fleet.profiles",
                "give 1 to 64 open/close time settings",
            ));
        }
        let [plo, phi] = profile_range_s;
        for p in &self.profiles {
            range("fleet.profiles", *p, plo, phi)?;
        }
        range("fleet.door_j_sd", self.door_j_sd, 0.0, 1.0)?;
        range("fleet.door_alpha_sd", self.door_alpha_sd, 0.0, 1.0)?;
        range("fleet.door_beta_sd", self.door_beta_sd, 0.0, 1.0)?;
        range("fleet.faulty_fraction", self.faulty_fraction, 0.0, 1.0)?;
        if self.fault_kinds.is_empty() && self.faulty_fraction > 0.0 {
            return Err(bad(
                "fleet.fault_kinds",
                "no fault kinds, but faulty_fraction > 0",
            ));
        }
        for (k, kind) in self.fault_kinds.iter().enumerate() {
            if self.fault_kinds[..k].contains(kind) {
                return Err(bad("fleet.fault_kinds", format!("`{kind}` given twice")));
            }
        }
        let ops_limit = 1_000_000;
        if self.onset_after_ops > ops_limit {
            return Err(bad(
                "fleet.onset_after_ops",
                format!("{} must be at most {ops_limit}", self.onset_after_ops),
            ));
        }
        let [glo, ghi] = self.growth_ops;
        if glo == 0 || glo > ghi || ghi > ops_limit {
            return Err(bad(
                "fleet.growth_ops",
                format!("[{glo}, {ghi}] must satisfy 1 <= min <= max <= {ops_limit}"),
            ));
        }
        if self.maintenance_after_ops > ops_limit {
            return Err(bad(
                "fleet.maintenance_after_ops",
                format!("{} must be at most {ops_limit}", self.maintenance_after_ops),
            ));
        }
        range(
            "fleet.routine_maintenance_fraction",
            self.routine_maintenance_fraction,
            0.0,
            1.0,
        )?;
        self.ambient.check()
    }
}

impl AmbientConfig {
    fn check(&self) -> Result<(), SimError> {
        range(
            "fleet.ambient.winter_mean_c",
            self.winter_mean_c,
            -60.0,
            60.0,
        )?;
        range(
            "fleet.ambient.summer_mean_c",
            self.summer_mean_c,
            -60.0,
            60.0,
        )?;
        range("fleet.ambient.coldest_day", self.coldest_day, 1.0, 366.0)?;
        range(
            "fleet.ambient.daily_amplitude_c",
            self.daily_amplitude_c,
            0.0,
            30.0,
        )?;
        range("fleet.ambient.coldest_hour", self.coldest_hour, 0.0, 24.0)?;
        range("fleet.ambient.weather_sd_c", self.weather_sd_c, 0.0, 20.0)?;
        range(
            "fleet.ambient.weather_correlation",
            self.weather_correlation,
            0.0,
            0.999,
        )?;
        range("fleet.ambient.min_c", self.min_c, -80.0, 80.0)?;
        range("fleet.ambient.max_c", self.max_c, -80.0, 80.0)?;
        if self.min_c >= self.max_c {
            return Err(bad(
                "fleet.ambient.min_c",
                format!("{} must be below max_c {}", self.min_c, self.max_c),
            ));
        }
        range("fleet.ambient.reference_c", self.reference_c, -60.0, 60.0)?;
        range("fleet.ambient.alpha_per_c", self.alpha_per_c, -0.1, 0.1)?;
        range("fleet.ambient.beta_per_c", self.beta_per_c, -0.1, 0.1)
    }
}
