//! One operation of a door's history: [`Fleet::step`] (the method is in the
//! [module docs](super)).

use super::fleet::{Fleet, M6, V6};
use super::state::{DoorReport, DoorState, Phase};
use super::trend::{hinge_fit, prognosis_over_onsets};
use crate::dataset::Operation;
use crate::diagnose::{Detector, Diagnosis, DoorModel, Scratch, Verdict};

/// When and in what conditions an operation happened (from the operation, or from the
/// service's receive time).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observation {
    /// Start of the operation, Unix seconds.
    pub t: Option<f64>,
    /// Ambient temperature, °C.
    pub ambient_c: Option<f64>,
}

const SECONDS_PER_DAY: f64 = 86_400.0;

fn quad(v: &V6, m: &M6) -> f64 {
    v.dot(&(m * v))
}

fn append(reason: &mut Option<String>, text: String) {
    *reason = Some(match reason.take() {
        Some(r) => format!("{r}; {text}"),
        None => text,
    });
}

/// The coordinate-wise median of accepted log ratios.
fn median(rows: &[[f64; 6]]) -> V6 {
    V6::from_fn(|k, _| {
        let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n == 0 {
            0.0
        } else if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    })
}

/// An operation's estimation — stage 1, the expensive part of a diagnosis — made before
/// its door's state is at hand: [`Estimated::of`] runs on any thread (it needs only the
/// model), [`Fleet::apply`] then finishes the diagnosis with the door's state. The
/// service estimates on its worker pool and applies in its writer, in the transaction
/// that stores the operation and the door's new state.
#[derive(Clone)]
pub struct Estimated(Result<crate::diagnose::Prepared, String>);

impl std::fmt::Debug for Estimated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.0 {
            Ok(p) => f
                .debug_struct("Estimated")
                .field("params", &p.est.params())
                .finish_non_exhaustive(),
            Err(reason) => f.debug_tuple("Estimated").field(reason).finish(),
        }
    }
}

impl Estimated {
    /// Estimates `op`'s parameters with `model`'s estimator.
    pub fn of(model: &DoorModel, op: &Operation, scratch: &mut Scratch) -> Self {
        Estimated(model.prepare(op, scratch))
    }
}

/// A diagnosis made with a door's state ([`Fleet::judge`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Judged {
    /// The diagnosis.
    pub diagnosis: Diagnosis,
    /// What the door's state says.
    pub report: DoorReport,
    /// The operation started before the door's latest applied one (a late arrival): it
    /// was judged against a copy of the door's state, which it left unchanged.
    pub late: bool,
}

impl Fleet<'_> {
    /// Diagnoses `op` as the next operation of the door whose state is `state`, and
    /// advances the state. Never panics on bad data: an operation that cannot be
    /// estimated is `undetermined` and leaves the door's reference and trend alone.
    pub fn step(
        &self,
        state: &mut DoorState,
        op: &Operation,
        obs: Observation,
        scratch: &mut Scratch,
    ) -> (Diagnosis, DoorReport) {
        let est = Estimated::of(self.model, op, scratch);
        self.apply(state, op, est, obs, scratch)
    }

    /// [`step`](Self::step) in two halves, for an arrival order that is not time order:
    /// an operation that started before the door's latest applied one (`obs.t <
    /// state.last_t`) is judged against a copy of the current state — the closest to
    /// the state at its time that is kept — and does not rewind or advance the door;
    /// its `reason` says so. Any other operation is [`apply`](Self::apply)'d.
    pub fn judge(
        &self,
        state: &mut DoorState,
        op: &Operation,
        est: Estimated,
        obs: Observation,
        scratch: &mut Scratch,
    ) -> Judged {
        let late = matches!((obs.t, state.last_t), (Some(t), Some(l)) if t < l);
        if !late {
            let (diagnosis, report) = self.apply(state, op, est, obs, scratch);
            return Judged {
                diagnosis,
                report,
                late,
            };
        }
        let mut copy = state.clone();
        let (mut diagnosis, report) = self.apply(&mut copy, op, est, obs, scratch);
        let behind = state.last_t.zip(obs.t).map_or(0.0, |(l, t)| l - t);
        let text = format!(
            "late arrival: started {behind:.0} s before the door's latest operation; judged \
             against the door's current state, which it leaves unchanged"
        );
        diagnosis.reason = Some(match diagnosis.reason.take() {
            Some(r) => format!("{text}; {r}"),
            None => text,
        });
        Judged {
            diagnosis,
            report,
            late,
        }
    }

    /// The second half of [`step`](Self::step): the diagnosis of an estimated
    /// operation with the door's state, which it advances.
    pub fn apply(
        &self,
        state: &mut DoorState,
        op: &Operation,
        est: Estimated,
        obs: Observation,
        scratch: &mut Scratch,
    ) -> (Diagnosis, DoorReport) {
        state.operations = state.operations.saturating_add(1);
        let mut report = DoorReport {
            door_state: state.phase,
            operations_in_reference: state.operations_in_reference,
            health_index: None,
            health_class: None,
            trend: None,
            ops_to_limit: None,
            days_to_limit: None,
            days_lo: None,
            days_hi: None,
            confidence: self.cfg.confidence,
            trend_alarm: false,
        };
        let mut prep = match est.0 {
            Ok(p) => p,
            Err(reason) => {
                // A stalled door's class from its moving stroke, against the door's own
                // reference once it has one (as every monitored operation).
                let own = state.reference.map(|r| {
                    move |p: &[f64; 6]| -> [f64; 6] {
                        let z = self.log_ratios(p, op.profile_s, obs.ambient_c);
                        std::array::from_fn(|k| (z[k] - r[k]).exp() - 1.0)
                    }
                });
                let offsets = own.as_ref().map(|f| f as &crate::diagnose::OffsetsFn<'_>);
                let (d, _) = self
                    .model
                    .not_estimated(op, reason, scratch, false, offsets);
                state.saw(obs.t);
                return (d, report);
            }
        };
        let params = prep.est.params().to_array();
        let z = self.log_ratios(&params, op.profile_s, obs.ambient_c);
        if z.iter().any(|v| !v.is_finite()) {
            let mut d = self.model.blank(op);
            d.reason = Some("the parameters' log ratios are not finite".into());
            return (d, report);
        }
        let d = match state.phase {
            Phase::Commissioning => self.commission(state, op, &mut prep, z, obs, scratch),
            Phase::Monitoring => self.monitor(state, op, &mut prep, z, obs, scratch, &mut report),
        };
        report.operations_in_reference = match state.phase {
            Phase::Monitoring => state.operations_in_reference,
            Phase::Commissioning => u32::try_from(state.accepted.len()).unwrap_or(u32::MAX),
        };
        state.alarm_run = if d.verdict == Verdict::Fault {
            state.alarm_run.saturating_add(1)
        } else {
            0
        };
        state.saw(obs.t);
        (d, report)
    }

    fn commission(
        &self,
        state: &mut DoorState,
        op: &Operation,
        prep: &mut crate::diagnose::Prepared,
        z: V6,
        obs: Observation,
        s: &mut Scratch,
    ) -> Diagnosis {
        let v = z - self.between_mean;
        let (k_far, d_fleet) = (0..6)
            .map(|k| (k, v[k].abs() / self.accept_sd[k]))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        let d2_door = (state.accepted.len() >= 5).then(|| {
            let w = z - median(&state.accepted);
            quad(&w, &self.within_inv)
        });
        let fleet_ok = d_fleet <= self.accept_limit;
        let door_ok = d2_door.is_none_or(|d| d <= self.consistency_limit);
        prep.offsets = std::array::from_fn(|k| v[k].exp() - 1.0);
        let accept = fleet_ok && door_ok;
        let detector = Detector {
            pca: self.model.pca(),
            directional: None,
        };
        let (mut d, _) = self
            .model
            .assess(op, prep, detector, Some(!accept), s, false);
        let n = self.cfg.commissioning_ops;
        if accept {
            state.accepted.push(std::array::from_fn(|k| z[k]));
        } else {
            state.refused = state.refused.saturating_add(1);
        }
        let mut text = format!(
            "commissioning: {} of {n} operations in the door's reference",
            state.accepted.len()
        );
        if !fleet_ok {
            text.push_str(&format!(
                "; refused: outside the fleet's healthy spread between doors ({} off by \
                 {d_fleet:.1} sd > {:.1})",
                crate::diagnose::OperationParams::NAMES[k_far],
                self.accept_limit
            ));
        } else if let Some(dd) = d2_door.filter(|_| !door_ok) {
            text.push_str(&format!(
                "; refused: unlike the door's earlier operations (d² = {dd:.1} > {:.1})",
                self.consistency_limit
            ));
        }
        if state.refused as usize >= 2 * n && state.accepted.len() < n {
            text.push_str(&format!(
                "; {} operations refused: the door may be faulty already — inspect it",
                state.refused
            ));
        }
        append(&mut d.reason, text);
        if state.accepted.len() >= n {
            // The reference: the mean of the accepted operations that agree with their
            // median (a last guard against an outlier that slipped in early).
            let med = median(&state.accepted);
            let good: Vec<&[f64; 6]> = state
                .accepted
                .iter()
                .filter(|r| {
                    let w = V6::from_column_slice(&r[..]) - med;
                    quad(&w, &self.within_inv) <= self.consistency_limit
                })
                .collect();
            let used: Vec<&[f64; 6]> = if good.len() >= 3 {
                good
            } else {
                state.accepted.iter().collect()
            };
            let m = used.len() as f64;
            state.reference = Some(std::array::from_fn(|k| {
                used.iter().map(|r| r[k]).sum::<f64>() / m
            }));
            state.operations_in_reference = u32::try_from(used.len()).unwrap_or(u32::MAX);
            state.reference_t = obs.t;
            state.phase = Phase::Monitoring;
            state.accepted.clear();
            state.refused = 0;
            state.window = vec![Default::default(); self.directions.len()];
            state.window_t.clear();
        }
        d
    }

    #[allow(clippy::too_many_arguments)]
    fn monitor(
        &self,
        state: &mut DoorState,
        op: &Operation,
        prep: &mut crate::diagnose::Prepared,
        z: V6,
        obs: Observation,
        s: &mut Scratch,
        report: &mut DoorReport,
    ) -> Diagnosis {
        let Some(r) = state.reference else {
            // Cannot happen through `step` (monitoring always has a reference); be safe.
            state.recommission();
            return self.commission(state, op, prep, z, obs, s);
        };
        let r = V6::from_column_slice(&r);
        let u = V6::from_fn(|k, _| (z[k] - r[k]).exp() - 1.0);
        prep.offsets = std::array::from_fn(|k| u[k]);
        let detector = Detector {
            pca: self.pca,
            directional: self.directional.as_ref(),
        };
        let (mut d, _) = self.model.assess(op, prep, detector, None, s, false);

        // Health index along every trained fault direction, into the trend window.
        if state.window.len() != self.directions.len() {
            state.window = vec![Default::default(); self.directions.len()];
        }
        let cap = self.cfg.trend_window;
        for (w, dir) in state.window.iter_mut().zip(&self.directions) {
            w.push_back(dir.proj.dot(&u));
            while w.len() > cap {
                w.pop_front();
            }
        }
        state.window_t.push_back(obs.t.unwrap_or(f64::NAN));
        while state.window_t.len() > cap {
            state.window_t.pop_front();
        }
        self.trend(state, &mut d, report);

        // Drift: only a healthy verdict moves the reference, by a bounded amount.
        if d.verdict == Verdict::Healthy {
            if let (Some(t), Some(t0)) = (obs.t, state.reference_t) {
                let days = ((t - t0) / SECONDS_PER_DAY).clamp(0.0, self.cfg.drift_max_days);
                let cap = self.cfg.drift_per_day * days;
                let moved =
                    V6::from_fn(|k, _| (self.cfg.drift_gain * (z[k] - r[k])).clamp(-cap, cap));
                let nr = r + moved;
                state.reference = Some(std::array::from_fn(|k| nr[k]));
                state.reference_t = Some(t.max(t0));
            } else if state.reference_t.is_none() {
                state.reference_t = obs.t;
            }
        }
        d
    }

    /// The trend fit and prognosis of the highest class, and the trend alarm.
    fn trend(&self, state: &DoorState, d: &mut Diagnosis, report: &mut DoorReport) {
        let mut best: Option<(usize, super::trend::HingeFit, Vec<f64>)> = None;
        for (c, w) in state.window.iter().enumerate() {
            let y: Vec<f64> = w.iter().copied().collect();
            let fit = match hinge_fit(&y, self.directions[c].sigma) {
                Some(f) => f,
                None => match y.last() {
                    Some(&v) => super::trend::HingeFit {
                        onset: 0,
                        level: v,
                        slope: 0.0,
                        slope_se: f64::INFINITY,
                        level_se: self.directions[c].sigma,
                    },
                    None => continue,
                },
            };
            if best.as_ref().is_none_or(|(_, b, _)| fit.level > b.level) {
                best = Some((c, fit, y));
            }
        }
        let Some((c, fit, y)) = best else { return };
        let name = &self.directions[c].name;
        report.health_index = Some(fit.level);
        report.health_class = Some(name.clone());
        if fit.slope_se.is_finite() {
            report.trend = Some(fit.slope);
        }
        let sigma = self.directions[c].sigma;
        if let Some(p) = prognosis_over_onsets(&y, sigma, self.cfg.limit, self.cfg.confidence) {
            let rate = self.rate(state);
            report.ops_to_limit = Some(p.ops_to_limit);
            if let Some(per_day) = rate {
                report.days_to_limit = Some(p.ops_to_limit / per_day);
                report.days_lo = Some(p.ops_lo / per_day);
                report.days_hi = p.ops_hi.map(|h| h / per_day);
            }
        }
        let zt = self.cfg.trend_alarm_z;
        if self.cfg.trend_alarm
            && d.verdict == Verdict::Healthy
            && fit.slope_se.is_finite()
            && fit.level - zt * fit.level_se > self.cfg.trend_alarm_level
            && fit.slope - zt * fit.slope_se > 0.0
        {
            d.verdict = Verdict::Fault;
            d.class = name.clone();
            report.trend_alarm = true;
            append(
                &mut d.reason,
                format!(
                    "trend: the {name} health index rises {:.3} per operation to {:.2} \
                     (limit {:.2})",
                    fit.slope, fit.level, self.cfg.limit
                ),
            );
        }
    }

    /// The door's operations per day over the trend window (`None` without times).
    fn rate(&self, state: &DoorState) -> Option<f64> {
        let t: Vec<f64> = state
            .window_t
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .collect();
        let (first, last) = (t.first()?, t.last()?);
        let span = (last - first) / SECONDS_PER_DAY;
        (t.len() >= 2 && span > 0.0).then(|| (t.len() - 1) as f64 / span)
    }
}
