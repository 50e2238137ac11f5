//! The fleet figures of a diagnosed history with answers ([`fleet_figures`]): false
//! alarms after commissioning, how early each faulty door is caught, class accuracy.

use super::Phase;
use crate::diagnose::Verdict;
use serde::{Deserialize, Serialize};

/// One diagnosed operation of a history, with its answer.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetRow<'a> {
    /// The door.
    pub door_id: &'a str,
    /// The verdict.
    pub verdict: Verdict,
    /// The class given.
    pub class: &'a str,
    /// The true label (`normal` or a fault class).
    pub label: &'a str,
    /// The true severity (0 healthy … 1 the full Table 4 shift).
    pub severity: f64,
    /// The door's phase when judged (`None` for a static diagnosis: counted as
    /// monitoring wherever the history run was monitoring — pass the history's phase).
    pub phase: Phase,
}

/// How early one faulty door was caught.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultyDoor {
    /// The door.
    pub door_id: String,
    /// Its fault class.
    pub label: String,
    /// Severity at its first fault verdict on a faulty operation (`None`: never).
    pub first_alarm: Option<f64>,
    /// Severity at the third of its first three consecutive fault verdicts on faulty
    /// operations (`None`: never).
    pub first_three: Option<f64>,
}

/// The fleet figures (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FleetFigures {
    /// Healthy operations judged in monitoring.
    pub healthy_monitored: usize,
    /// Of which called faults.
    pub false_alarms: usize,
    /// Healthy operations judged while commissioning, and of which called faults.
    pub healthy_commissioning: usize,
    /// Fault verdicts among them.
    pub commissioning_alarms: usize,
    /// Per faulty door.
    pub faulty_doors: Vec<FaultyDoor>,
    /// Detected faulty operations at severity ≥ `class_min_severity`.
    pub classified: usize,
    /// Of which with the right class.
    pub class_correct: usize,
    /// The severity from which classes are counted.
    pub class_min_severity: f64,
}

impl FleetFigures {
    /// False alarms after commissioning, fraction.
    pub fn false_alarm_rate(&self) -> f64 {
        self.false_alarms as f64 / self.healthy_monitored.max(1) as f64
    }
    /// Class accuracy on detected faulty operations, fraction.
    pub fn class_accuracy(&self) -> f64 {
        self.class_correct as f64 / self.classified.max(1) as f64
    }
    /// The largest severity at which a faulty door's first three alarms came (`None`
    /// if a faulty door never had three in a row, or there is no faulty door).
    pub fn worst_first_three(&self) -> Option<f64> {
        let mut worst: Option<f64> = None;
        for d in &self.faulty_doors {
            let v = d.first_three?;
            worst = Some(worst.map_or(v, |w: f64| w.max(v)));
        }
        worst
    }
}

/// Computes the figures from rows in time order per door (rows of different doors may
/// interleave). `class_min_severity` is the severity from which the class accuracy
/// counts (the figure uses 0.3).
pub fn fleet_figures(rows: &[FleetRow<'_>], class_min_severity: f64) -> FleetFigures {
    let mut f = FleetFigures {
        healthy_monitored: 0,
        false_alarms: 0,
        healthy_commissioning: 0,
        commissioning_alarms: 0,
        faulty_doors: Vec::new(),
        classified: 0,
        class_correct: 0,
        class_min_severity,
    };
    // Per faulty door: (index into faulty_doors, run of consecutive alarms).
    let mut runs: std::collections::HashMap<&str, (usize, u32)> = Default::default();
    for r in rows {
        let fault = r.verdict == Verdict::Fault;
        let healthy = r.severity <= 0.0 || r.label == "normal";
        if healthy {
            match r.phase {
                Phase::Monitoring => {
                    f.healthy_monitored += 1;
                    f.false_alarms += usize::from(fault);
                }
                Phase::Commissioning => {
                    f.healthy_commissioning += 1;
                    f.commissioning_alarms += usize::from(fault);
                }
            }
            if let Some((_, run)) = runs.get_mut(r.door_id) {
                *run = 0;
            }
            continue;
        }
        let n = f.faulty_doors.len();
        let (i, run) = runs.entry(r.door_id).or_insert((n, 0));
        if *i == n {
            f.faulty_doors.push(FaultyDoor {
                door_id: r.door_id.to_string(),
                label: r.label.to_string(),
                first_alarm: None,
                first_three: None,
            });
        }
        let door = &mut f.faulty_doors[*i];
        if fault {
            *run += 1;
            door.first_alarm.get_or_insert(r.severity);
            if *run >= 3 {
                door.first_three.get_or_insert(r.severity);
            }
            if r.severity >= class_min_severity {
                f.classified += 1;
                f.class_correct += usize::from(r.class == r.label);
            }
        } else {
            *run = 0;
        }
    }
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row<'a>(door: &'a str, v: Verdict, class: &'a str, label: &'a str, s: f64) -> FleetRow<'a> {
        FleetRow {
            door_id: door,
            verdict: v,
            class,
            label,
            severity: s,
            phase: Phase::Monitoring,
        }
    }

    #[test]
    fn counts_false_alarms_first_alarms_and_classes() {
        use Verdict::{Fault as F, Healthy as H};
        let rows = vec![
            row("A", H, "normal", "normal", 0.0),
            row("A", F, "roller", "normal", 0.0),
            row("B", H, "normal", "roller", 0.1),
            row("B", F, "roller", "roller", 0.15),
            row("B", H, "normal", "roller", 0.2),
            row("B", F, "unknown", "roller", 0.25),
            row("B", F, "roller", "roller", 0.3),
            row("B", F, "nut", "roller", 0.35),
            FleetRow {
                phase: Phase::Commissioning,
                ..row("C", F, "nut", "normal", 0.0)
            },
        ];
        let f = fleet_figures(&rows, 0.3);
        assert_eq!((f.healthy_monitored, f.false_alarms), (2, 1));
        assert_eq!((f.healthy_commissioning, f.commissioning_alarms), (1, 1));
        assert_eq!(f.faulty_doors.len(), 1);
        assert_eq!(f.faulty_doors[0].first_alarm, Some(0.15));
        assert_eq!(f.faulty_doors[0].first_three, Some(0.35));
        assert_eq!((f.classified, f.class_correct), (2, 1));
        assert_eq!(f.worst_first_three(), Some(0.35));
        assert!((f.false_alarm_rate() - 0.5).abs() < 1e-15);
    }
}
