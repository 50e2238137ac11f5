//! The fleet's ambient temperature (one series for the whole fleet) and the friction's
//! dependence on it. Equations: [`AmbientConfig`].

use super::fleet_config::AmbientConfig;
use super::simulator::mix64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::f64::consts::TAU;

/// Seconds per day.
pub(super) const DAY_S: f64 = 86_400.0;

/// The ambient temperature series of a fleet history.
#[derive(Debug, Clone)]
pub struct Ambient {
    cfg: AmbientConfig,
    /// Day of the year at the start (1 = 1 January, 00:00 UTC), fractional.
    start_doy: f64,
    /// Weather anomaly at the start of each day, °C (one more than the days).
    weather: Vec<f64>,
}

impl Ambient {
    /// The series of `days` days from `start`; the weather comes from `seed`.
    pub fn new(cfg: &AmbientConfig, start: jiff::Timestamp, days: u32, seed: u64) -> Self {
        let z = start.to_zoned(jiff::tz::TimeZone::UTC);
        let start_doy = f64::from(z.day_of_year())
            + (f64::from(z.hour()) + f64::from(z.minute()) / 60.0 + f64::from(z.second()) / 3600.0)
                / 24.0;
        let mut rng = ChaCha8Rng::seed_from_u64(mix64(seed ^ 0x616d_6269_656e_7400));
        let phi = cfg.weather_correlation;
        let innovation = cfg.weather_sd_c * (1.0 - phi * phi).sqrt();
        let mut weather = Vec::with_capacity(days as usize + 1);
        let mut w = cfg.weather_sd_c * rng.sample::<f64, _>(StandardNormal);
        for _ in 0..=days {
            weather.push(w);
            w = phi * w + innovation * rng.sample::<f64, _>(StandardNormal);
        }
        Self {
            cfg: cfg.clone(),
            start_doy,
            weather,
        }
    }

    /// The seasonal mean `m(t)` at `t_s` seconds after the start, °C.
    pub fn seasonal(&self, t_s: f64) -> f64 {
        let c = &self.cfg;
        let doy = self.start_doy + t_s / DAY_S;
        0.5 * (c.winter_mean_c + c.summer_mean_c)
            - 0.5
                * (c.summer_mean_c - c.winter_mean_c)
                * (TAU * (doy - c.coldest_day) / 365.25).cos()
    }

    /// The daily cycle at `t_s` seconds after the start (the hour of the day counted
    /// from the start of each day), °C.
    pub fn daily(&self, t_s: f64) -> f64 {
        let hour = t_s.rem_euclid(DAY_S) / 3600.0;
        -self.cfg.daily_amplitude_c * (TAU * (hour - self.cfg.coldest_hour) / 24.0).cos()
    }

    /// The weather anomaly at `t_s` seconds after the start, °C (linear between days).
    pub fn weather(&self, t_s: f64) -> f64 {
        let u = (t_s / DAY_S).max(0.0);
        let last = self.weather.len().saturating_sub(1);
        let d = (u.floor() as usize).min(last);
        let next = (d + 1).min(last);
        let frac = (u - d as f64).clamp(0.0, 1.0);
        let (a, b) = (self.weather[d], self.weather[next]);
        a + (b - a) * frac
    }

    /// The temperature at `t_s` seconds after the start, clipped to `[min_c, max_c]`, °C.
    pub fn at(&self, t_s: f64) -> f64 {
        (self.seasonal(t_s) + self.daily(t_s) + self.weather(t_s))
            .clamp(self.cfg.min_c, self.cfg.max_c)
    }
}

/// The factors on α and β at temperature `t_c`:
/// `exp(k_α (T_ref − T))`, `exp(k_β (T_ref − T))`.
pub fn friction_factors(cfg: &AmbientConfig, t_c: f64) -> [f64; 2] {
    let cold = cfg.reference_c - t_c;
    [
        (cfg.alpha_per_c * cold).exp(),
        (cfg.beta_per_c * cold).exp(),
    ]
}
