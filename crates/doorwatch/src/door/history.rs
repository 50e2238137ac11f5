//! A fleet's history as doors: which operations belong to which door in what order
//! ([`order_by_door`]), a door with its pending maintenance events ([`DoorHistory`]),
//! and the first pass that calibrates a model from the doors' commissioning
//! operations ([`calibration_row`], [`calibrate`]).

use super::{Fleet, Observation};
use crate::dataset::Operation;
use crate::diagnose::{DiagnoseError, Diagnosis, DoorModel, DoorSeries, Scratch, fit_calibration};
use std::collections::HashMap;

use super::state::{DoorReport, DoorState};

/// A maintenance event as a door's history sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct DoorEvent {
    /// When, Unix seconds.
    pub t: f64,
    /// Whether the door re-commissions (maintenance, replacement) or not (inspection).
    pub recommission: bool,
    /// The event's kind as written (`maintenance`, `replacement`, `inspection`).
    pub kind: String,
}

/// Groups operations by door (doors in order of first appearance) and orders each
/// door's operations by start time, ties and unknown times in input order. `keys` are
/// `(door_id, started_at)` per operation in input order; the result holds indices into
/// `keys`.
pub fn order_by_door<'a>(
    keys: impl IntoIterator<Item = (&'a str, Option<f64>)>,
) -> Vec<Vec<usize>> {
    let mut index: HashMap<&'a str, usize> = HashMap::new();
    let mut doors: Vec<Vec<(f64, usize)>> = Vec::new();
    for (i, (door, t)) in keys.into_iter().enumerate() {
        let d = *index.entry(door).or_insert_with(|| {
            doors.push(Vec::new());
            doors.len() - 1
        });
        doors[d].push((t.unwrap_or(f64::NEG_INFINITY), i));
    }
    doors
        .into_iter()
        .map(|mut v| {
            v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            v.into_iter().map(|(_, i)| i).collect()
        })
        .collect()
}

/// One door's state and its events not yet applied.
#[derive(Debug, Clone, PartialEq)]
pub struct DoorHistory {
    /// The door's state.
    pub state: DoorState,
    events: Vec<DoorEvent>,
    next: usize,
}

impl DoorHistory {
    /// A new door with its maintenance events (any order).
    pub fn new(door_id: &str, mut events: Vec<DoorEvent>) -> Self {
        events.sort_by(|a, b| a.t.total_cmp(&b.t));
        DoorHistory {
            state: DoorState::new(door_id),
            events,
            next: 0,
        }
    }

    /// Applies the events due at `t` (at or before it), then diagnoses `op`. Returns
    /// the diagnosis, the door's report and the kinds of the events applied.
    pub fn step(
        &mut self,
        fleet: &Fleet<'_>,
        op: &Operation,
        obs: Observation,
        scratch: &mut Scratch,
    ) -> (Diagnosis, DoorReport, Vec<String>) {
        let mut applied = Vec::new();
        if let Some(t) = obs.t {
            while let Some(e) = self.events.get(self.next).filter(|e| e.t <= t) {
                if e.recommission {
                    self.state.recommission();
                }
                applied.push(e.kind.clone());
                self.next += 1;
            }
        }
        let (mut d, report) = fleet.step(&mut self.state, op, obs, scratch);
        if !applied.is_empty() {
            let text = format!("after {}", applied.join(", "));
            d.reason = Some(match d.reason.take() {
                Some(r) => format!("{text}; {r}"),
                None => text,
            });
        }
        (d, report, applied)
    }
}

/// Uncompensated log ratios of an operation's parameters to the model's fleet
/// reference: a row of the calibration ([`DoorSeries`]).
pub fn calibration_row(
    model: &DoorModel,
    op: &Operation,
    scratch: &mut Scratch,
) -> Result<[f64; 6], String> {
    let prep = model.prepare(op, scratch)?;
    let x = prep.est.params().to_array();
    let r = model.reference_params(op.profile_s);
    let z: [f64; 6] = std::array::from_fn(|k| (x[k] / r[k]).ln());
    if z.iter().all(|v| v.is_finite()) {
        Ok(z)
    } else {
        Err("the parameters' log ratios are not finite".into())
    }
}

/// `model` with a fleet calibration fitted on `series` (see
/// [`crate::diagnose::calibration`]), recorded as coming from `source`.
pub fn calibrate(
    model: &DoorModel,
    series: &[DoorSeries],
    source: &str,
) -> Result<DoorModel, DiagnoseError> {
    let cal = fit_calibration(
        series,
        &model.config().pca,
        source,
        model.trained_temperature(),
    )?;
    let mut m = model.clone();
    m.set_calibration(Some(cal));
    Ok(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orders_by_door_then_time_with_ties_in_input_order() {
        let keys = [
            ("B", Some(5.0)),
            ("A", Some(3.0)),
            ("B", Some(1.0)),
            ("A", Some(3.0)),
            ("A", Some(1.0)),
        ];
        let o = order_by_door(keys.iter().map(|(d, t)| (*d, *t)));
        assert_eq!(o, vec![vec![2, 0], vec![4, 1, 3]]);
    }
}
