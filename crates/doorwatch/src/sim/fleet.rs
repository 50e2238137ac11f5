//! Fleet histories: which door operates when, at which temperature, with which healthy
//! factors and which fault severity. The physics stays the simulator's: a fleet only
//! chooses each operation's parameters, time and temperature. Model: [`FleetConfig`]
//! and `docs/simulator.md`, "Fleet histories".

use super::SimError;
use super::ambient::{Ambient, DAY_S, friction_factors};
use super::config::SimConfig;
use super::fault::{Fault, FaultKind};
use super::fleet_config::FleetConfig;
use super::plan::{DatasetSummary, write_operations};
use super::simulator::{OperationSpec, Simulator, door_seed, mix64, operation_seed};
use crate::dataset::{DatasetWriter, Event, EventKind, write_events_csv};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::path::Path;

/// A fault of one door: its kind and when it starts, grows and is repaired.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoorFault {
    /// The kind.
    pub kind: FaultKind,
    /// Index (0-based, in the door's own operations) of the first faulty operation.
    pub onset: usize,
    /// Operations over which the severity rises to 1 (`1/g, 2/g, …, 1`).
    pub growth_ops: usize,
    /// Operations at full severity after the one that reaches 1.
    pub full_ops: usize,
}

impl DoorFault {
    /// Index of the last faulty operation; the repair comes after it.
    pub fn last(&self) -> usize {
        self.onset + self.growth_ops + self.full_ops - 1
    }

    /// Severity of the door's operation `k`: 0 before the onset, then
    /// `min(1, (k − onset + 1)/growth_ops)` up to [`last`](Self::last), 0 after the repair.
    pub fn severity(&self, k: usize) -> f64 {
        if k < self.onset || k > self.last() {
            return 0.0;
        }
        ((k - self.onset + 1) as f64 / self.growth_ops as f64).min(1.0)
    }
}

/// One door of the fleet.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetDoor {
    /// Door id, `T01-D1` …
    pub door_id: String,
    /// Its open/close time setting, s.
    pub profile_s: f64,
    /// Healthy factors on J, α, β (both directions), drawn once per door.
    pub factors: [f64; 3],
    /// Its fault, if it develops one.
    pub fault: Option<DoorFault>,
    /// A routine maintenance event after this operation (0-based index), if any.
    pub routine_after: Option<usize>,
    /// Its operations in the history.
    pub operations: usize,
}

/// One operation of the fleet history.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetOperation {
    /// What to simulate (id `<door>-<n>`, the door's setting, the fault at its severity).
    pub spec: OperationSpec,
    /// Its simulation seed (from the master seed, the door id and its index).
    pub seed: u64,
    /// Index of the door in [`FleetPlan::doors`].
    pub door: usize,
    /// Start of the operation.
    pub started_at: jiff::Timestamp,
    /// Ambient temperature at the start, rounded to 0.1 °C (the friction follows it).
    pub ambient_c: f64,
    /// Healthy factors (door × temperature) on the six parameters, Table 2 order.
    pub scale: [f64; 6],
}

/// What happened at a maintenance event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FleetEventKind {
    /// The fault was repaired (the door is healthy again).
    Repair(FaultKind),
    /// Routine maintenance of a healthy door (nothing changes).
    Routine,
}

/// A maintenance event, between two operations of a door.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetEvent {
    /// The door.
    pub door_id: String,
    /// When: halfway between the two operations (whole seconds).
    pub at: jiff::Timestamp,
    /// What.
    pub kind: FleetEventKind,
    /// The door's operation index after which it happened.
    pub after: usize,
}

impl FleetEvent {
    /// The note written to `events.csv`.
    pub fn note(&self) -> String {
        match self.kind {
            FleetEventKind::Repair(k) => format!("repair of the {k} fault"),
            FleetEventKind::Routine => "routine maintenance".into(),
        }
    }

    /// Whether a part was replaced (a worn roller, nut or motor) rather than serviced.
    pub fn is_replacement(&self) -> bool {
        matches!(
            self.kind,
            FleetEventKind::Repair(FaultKind::Roller | FaultKind::Nut | FaultKind::Motor)
        )
    }
}

/// A whole fleet history, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetPlan {
    /// The doors, in id order.
    pub doors: Vec<FleetDoor>,
    /// Every operation, in time order (ties: door order).
    pub operations: Vec<FleetOperation>,
    /// Maintenance events, in time order.
    pub events: Vec<FleetEvent>,
    /// Start of the history.
    pub start: jiff::Timestamp,
    /// Whether `ambient_c` goes to the manifest.
    pub write_ambient: bool,
}

/// A door's own random stream `stream`: depends on the master seed and the door id only.
fn door_rng(key: u64, stream: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(mix64(key ^ mix64(stream.wrapping_add(0x666c_6565_7400))))
}

/// A lognormal factor with mean 1 and relative standard deviation `sd`
/// (`exp(s z − s²/2)`, `s² = ln(1 + sd²)`, `z` standard normal cut at ±4).
fn lognormal(rng: &mut ChaCha8Rng, sd: f64) -> f64 {
    let s = (1.0 + sd * sd).ln().sqrt();
    let z: f64 = rng.sample::<f64, _>(StandardNormal).clamp(-4.0, 4.0);
    (s * z - 0.5 * s * s).exp()
}

/// Door ids `T01-D1` … of `trains × doors_per_train` doors (train numbers zero-padded
/// to two digits, or more for 100 trains and more).
pub fn fleet_door_ids(trains: u32, doors_per_train: u32) -> Vec<String> {
    let width = trains.to_string().len().max(2);
    let mut ids = Vec::new();
    for t in 1..=trains {
        for d in 1..=doors_per_train {
            ids.push(format!("T{t:0width$}-D{d}"));
        }
    }
    ids
}

fn timestamp(start: jiff::Timestamp, t_s: i64) -> Result<jiff::Timestamp, SimError> {
    start
        .checked_add(jiff::SignedDuration::from_secs(t_s))
        .map_err(|e| SimError::Spec {
            message: format!("fleet.start plus {t_s} s is out of range: {e}"),
        })
}

impl FleetPlan {
    /// Plans the history of `cfg.fleet` with master seed `seed` (checks `cfg` first).
    pub fn build(cfg: &SimConfig, seed: u64) -> Result<Self, SimError> {
        cfg.check()?;
        let f = &cfg.fleet;
        let start = f.start_time()?;
        let ids = fleet_door_ids(f.trains, f.doors_per_train);
        let n_ops = f.operations_per_door() as usize;
        let keys: Vec<u64> = ids
            .iter()
            .map(|id| mix64(mix64(seed) ^ door_seed(id)))
            .collect();

        // Which doors develop a fault, and which get routine maintenance: the doors in
        // the order of a per-door uniform draw; exact counts.
        let mut order: Vec<(f64, usize)> = keys
            .iter()
            .enumerate()
            .map(|(k, &key)| (door_rng(key, 4).random::<f64>(), k))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let n_faulty = ((f.faulty_fraction * ids.len() as f64).round() as usize).min(ids.len());
        let n_routine =
            (f.routine_maintenance_fraction * (ids.len() - n_faulty) as f64).round() as usize;
        let mut fault_kind: Vec<Option<FaultKind>> = vec![None; ids.len()];
        let mut routine = vec![false; ids.len()];
        for (rank, &(_, k)) in order.iter().enumerate() {
            if rank < n_faulty {
                fault_kind[k] = Some(f.fault_kinds[rank % f.fault_kinds.len()]);
            } else if rank < n_faulty + n_routine {
                routine[k] = true;
            }
        }

        let ambient = Ambient::new(&f.ambient, start, f.days, seed);
        let width = n_ops.to_string().len();
        let mut doors = Vec::with_capacity(ids.len());
        let mut operations = Vec::with_capacity(ids.len().saturating_mul(n_ops));
        let mut events = Vec::new();
        for (k, id) in ids.iter().enumerate() {
            let key = keys[k];
            let mut frng = door_rng(key, 1);
            let factors = [
                lognormal(&mut frng, f.door_j_sd),
                lognormal(&mut frng, f.door_alpha_sd),
                lognormal(&mut frng, f.door_beta_sd),
            ];
            let mut erng = door_rng(key, 3);
            let fault = fault_kind[k].map(|kind| plan_fault(f, kind, n_ops, &mut erng));
            let routine_after = (routine[k] && n_ops >= 4)
                .then(|| erng.random_range(n_ops / 4..(3 * n_ops / 4).max(n_ops / 4 + 1)));
            let door = FleetDoor {
                door_id: id.clone(),
                profile_s: f.profiles[k % f.profiles.len()],
                factors,
                fault,
                routine_after,
                operations: n_ops,
            };
            let times = schedule(f, &mut door_rng(key, 2));
            for (j, &t) in times.iter().enumerate() {
                let ambient_c = (ambient.at(t as f64) * 10.0).round() / 10.0;
                let [ta, tb] = friction_factors(&f.ambient, ambient_c);
                let [fj, fa, fb] = factors;
                let severity = fault.map_or(0.0, |x| x.severity(j));
                let op_fault = match fault {
                    Some(x) if severity > 0.0 => Some(Fault::new(x.kind, severity)?),
                    _ => None,
                };
                operations.push(FleetOperation {
                    spec: OperationSpec {
                        operation_id: format!("{id}-{:0width$}", j + 1),
                        door_id: id.clone(),
                        profile_s: door.profile_s,
                        fault: op_fault,
                    },
                    seed: operation_seed(key, j as u64),
                    door: k,
                    started_at: timestamp(start, t)?,
                    ambient_c,
                    scale: [fj, fa * ta, fb * tb, fj, fa * ta, fb * tb],
                });
            }
            let mut event = |after: usize, kind: FleetEventKind| -> Result<(), SimError> {
                if after + 1 < times.len() {
                    let at = times[after] + (times[after + 1] - times[after]) / 2;
                    events.push(FleetEvent {
                        door_id: id.clone(),
                        at: timestamp(start, at)?,
                        kind,
                        after,
                    });
                }
                Ok(())
            };
            if let Some(x) = fault {
                event(x.last(), FleetEventKind::Repair(x.kind))?;
            }
            if let Some(r) = routine_after {
                event(r, FleetEventKind::Routine)?;
            }
            doors.push(door);
        }
        operations.sort_by(|a, b| a.started_at.cmp(&b.started_at).then(a.door.cmp(&b.door)));
        let rank: std::collections::HashMap<&str, usize> = ids
            .iter()
            .enumerate()
            .map(|(k, id)| (id.as_str(), k))
            .collect();
        events.sort_by(|a, b| {
            a.at.cmp(&b.at)
                .then(rank[a.door_id.as_str()].cmp(&rank[b.door_id.as_str()]))
        });
        Ok(Self {
            doors,
            operations,
            events,
            start,
            write_ambient: f.write_ambient,
        })
    }

    /// Lowest and highest `ambient_c` of the operations, °C.
    pub fn temperature_range(&self) -> [f64; 2] {
        self.operations
            .iter()
            .fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], o| {
                [lo.min(o.ambient_c), hi.max(o.ambient_c)]
            })
    }

    /// Operation `k` (0-based) of door `door` (an index into [`doors`](Self::doors)).
    pub fn door_operation(&self, door: usize, k: usize) -> Option<&FleetOperation> {
        self.operations.iter().filter(|o| o.door == door).nth(k)
    }

    /// First and last operation start.
    pub fn time_span(&self) -> Option<[jiff::Timestamp; 2]> {
        Some([
            self.operations.first()?.started_at,
            self.operations.last()?.started_at,
        ])
    }
}

/// A faulty door's onset and growth: growth uniform in `growth_ops`, onset uniform
/// among the indices that leave room for the growth, the full-severity operations and
/// one healthy operation after the repair (at `onset_after_ops` if there is no room).
fn plan_fault(f: &FleetConfig, kind: FaultKind, n_ops: usize, rng: &mut ChaCha8Rng) -> DoorFault {
    let [glo, ghi] = f.growth_ops;
    let growth_ops = rng.random_range(glo..=ghi) as usize;
    let full_ops = f.maintenance_after_ops as usize;
    let lo = f.onset_after_ops as usize;
    let hi = n_ops.saturating_sub(growth_ops + full_ops);
    let onset = if hi > lo {
        rng.random_range(lo..hi)
    } else {
        lo
    };
    DoorFault {
        kind,
        onset,
        growth_ops,
        full_ops,
    }
}

/// A door's operation times, s after the start: each day's service hours cut into
/// `operations_per_day` equal slots, one operation at a uniform time within the first
/// `slot − 10 s` of each slot (whole seconds), so strictly increasing.
fn schedule(f: &FleetConfig, rng: &mut ChaCha8Rng) -> Vec<i64> {
    let [from, to] = f.service_hours;
    let per_day = f64::from(f.operations_per_day);
    let slot = (to - from) * 3600.0 / per_day;
    let mut times = Vec::with_capacity(f.operations_per_door() as usize);
    for d in 0..f.days {
        for j in 0..f.operations_per_day {
            let t0 = f64::from(d) * DAY_S + from * 3600.0 + f64::from(j) * slot;
            let u: f64 = rng.random();
            times.push((t0 + u * (slot - 10.0)).floor() as i64);
        }
    }
    times
}

/// Simulates a fleet history and writes it to `dir` as [`write_dataset`] does, plus
/// `started_at` and (if [`FleetPlan::write_ambient`]) `ambient_c` per operation in the
/// manifest and `events.csv` with the maintenance events. Operation `k` of the plan is
/// simulated with its own seed and scale, so the bytes do not depend on `parallel`.
///
/// [`write_dataset`]: super::write_dataset
pub fn write_fleet_dataset(
    sim: &Simulator,
    plan: &FleetPlan,
    dir: &Path,
    parallel: bool,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<DatasetSummary, SimError> {
    let mut writer = DatasetWriter::create(dir)?;
    writer.write_info(&sim.dataset_info())?;
    let simulate = |k: usize| {
        let o = &plan.operations[k];
        let (mut op, truth, answer, timeouts) =
            sim.simulate_operation_scaled(&o.spec, o.seed, &o.scale)?;
        op.started_at = Some(o.started_at);
        op.ambient_c = plan.write_ambient.then_some(o.ambient_c);
        Ok((op, truth, answer, timeouts))
    };
    let summary = write_operations(
        &mut writer,
        plan.operations.len(),
        &simulate,
        parallel,
        progress,
    )?;
    writer.finish()?;
    if !plan.events.is_empty() {
        let events: Vec<Event> = plan
            .events
            .iter()
            .map(|e| Event {
                door_id: e.door_id.clone(),
                at: e.at,
                kind: if e.is_replacement() {
                    EventKind::Replacement
                } else {
                    EventKind::Maintenance
                },
                note: Some(e.note()),
            })
            .collect();
        write_events_csv(dir.join("events.csv"), &events)?;
    }
    Ok(summary)
}
