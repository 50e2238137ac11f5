//! The settings of per-door state ([`HistoryConfig`]).

use super::DoorError;
use serde::{Deserialize, Serialize};

/// How a door's state follows its history. Defaults are documented per field and in
/// the [module docs](super).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HistoryConfig {
    /// Healthy operations that make a door's own reference (its "golden run"), at the
    /// start of its history and again after a maintenance or replacement event.
    /// Default 20.
    pub commissioning_ops: usize,
    /// Confidence of the commissioning acceptance test against the fleet's
    /// between-door spread (χ²₆). Default 0.999.
    pub accept_alpha: f64,
    /// Confidence of the within-door consistency test of a commissioning operation
    /// against the door's provisional reference (χ²₆). Default 0.9999.
    pub consistency_alpha: f64,
    /// EWMA gain with which a healthy monitoring operation pulls the door's reference.
    /// Default 0.05.
    pub drift_gain: f64,
    /// Largest change of the reference (each log parameter, ≈ relative) per day.
    /// Default 0.005 (0.5 % a day).
    pub drift_per_day: f64,
    /// Longest gap (days) that counts towards the drift allowance. Default 7.
    pub drift_max_days: f64,
    /// Operations in the trend window. Default 60.
    pub trend_window: usize,
    /// The health-index limit of the prognosis (1 = the mean size of the trained
    /// faults of that class). Default 1.0.
    pub limit: f64,
    /// Confidence of the prognosis interval. Default 0.9.
    pub confidence: f64,
    /// Whether a significant rising trend raises an alarm before the point alarm.
    /// Default true.
    pub trend_alarm: bool,
    /// The trend alarm: the lower confidence bound of the health index level must
    /// exceed this. Default 0.3.
    pub trend_alarm_level: f64,
    /// The trend alarm's one-sided normal quantile (level and slope). Default 3.09
    /// (99.9 %).
    pub trend_alarm_z: f64,
}

impl Default for HistoryConfig {
    fn default() -> Self {
        HistoryConfig {
            commissioning_ops: 20,
            accept_alpha: 0.999,
            consistency_alpha: 0.9999,
            drift_gain: 0.05,
            drift_per_day: 0.005,
            drift_max_days: 7.0,
            trend_window: 60,
            limit: 1.0,
            confidence: 0.9,
            trend_alarm: true,
            trend_alarm_level: 0.3,
            trend_alarm_z: 3.09,
        }
    }
}

impl HistoryConfig {
    /// Validates every setting.
    pub fn check(&self) -> Result<(), DoorError> {
        let bad = |field: &str, message: &str| {
            Err(DoorError::Config {
                field: field.into(),
                message: message.into(),
            })
        };
        if !(3..=10_000).contains(&self.commissioning_ops) {
            return bad("commissioning_ops", "must be 3 to 10000 operations");
        }
        for (f, v) in [
            ("accept_alpha", self.accept_alpha),
            ("consistency_alpha", self.consistency_alpha),
            ("confidence", self.confidence),
        ] {
            if !(v > 0.5 && v < 1.0) {
                return bad(f, "must be between 0.5 and 1 (exclusive)");
            }
        }
        if !(self.drift_gain >= 0.0 && self.drift_gain <= 1.0) {
            return bad("drift_gain", "must be in [0, 1]");
        }
        for (f, v) in [
            ("drift_per_day", self.drift_per_day),
            ("drift_max_days", self.drift_max_days),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(f, "must be a finite number ≥ 0");
            }
        }
        if !(8..=1000).contains(&self.trend_window) {
            return bad("trend_window", "must be 8 to 1000 operations");
        }
        for (f, v) in [
            ("limit", self.limit),
            ("trend_alarm_level", self.trend_alarm_level),
            ("trend_alarm_z", self.trend_alarm_z),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(f, "must be a positive finite number");
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_bad_values_are_refused() {
        HistoryConfig::default().check().expect("defaults");
        let c = HistoryConfig {
            commissioning_ops: 1,
            ..Default::default()
        };
        assert!(
            c.check()
                .unwrap_err()
                .to_string()
                .contains("commissioning_ops")
        );
        let c = HistoryConfig {
            drift_per_day: f64::NAN,
            ..Default::default()
        };
        assert!(c.check().unwrap_err().to_string().contains("drift_per_day"));
        let c: Result<HistoryConfig, _> = toml::from_str("commissioning_ops = 30\nbogus = 1");
        assert!(c.is_err());
        let c: HistoryConfig = toml::from_str("commissioning_ops = 30").expect("partial");
        assert_eq!(c.commissioning_ops, 30);
        assert_eq!(c.trend_window, 60);
    }
}
