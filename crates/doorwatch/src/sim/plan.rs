//! Plans of operations (which door, which setting, which fault) and writing datasets.

use super::SimError;
use super::fault::{Class, Fault};
use super::simulator::{OperationSpec, Simulator, mix64, operation_seed};
use crate::dataset::DatasetWriter;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// What a dataset should hold. [`PlanOptions::build`] turns it into operation specs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanOptions {
    /// Number of operations (each an opening and a closing stroke).
    pub operations: usize,
    /// Open/close time settings, s; operations of each class cycle through them, so
    /// they are spread evenly.
    pub profiles: Vec<f64>,
    /// Classes and their weights; the counts are the weights' shares of `operations`
    /// rounded by largest remainder (exact, not random).
    pub mix: Vec<(String, f64)>,
    /// Severity range `[lo, hi]` of faulty operations, drawn uniformly per operation.
    pub severity: [f64; 2],
    /// Door ids; operations are assigned to them in turn.
    pub doors: Vec<String>,
    /// Master seed (the order of the operations and the severities come from it).
    pub seed: u64,
    /// Shuffle the operations (`true`), or keep them grouped by class.
    pub shuffle: bool,
}

impl Default for PlanOptions {
    fn default() -> Self {
        Self {
            operations: 120,
            profiles: vec![2.5, 3.0, 3.5, 4.0],
            mix: vec![
                ("normal".into(), 1.0),
                ("roller".into(), 1.0),
                ("nut".into(), 1.0),
            ],
            severity: [1.0, 1.0],
            doors: vec!["T01-D1".into()],
            seed: 1,
            shuffle: true,
        }
    }
}

fn spec_err(message: impl Into<String>) -> SimError {
    SimError::Spec {
        message: message.into(),
    }
}

/// Parses a class mix `normal=0.5,roller=0.25,nut=0.25` (weights need not sum to 1).
pub fn parse_mix(s: &str) -> Result<Vec<(String, f64)>, String> {
    let mut out: Vec<(String, f64)> = Vec::new();
    for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let (name, w) = part
            .split_once('=')
            .ok_or_else(|| format!("`{part}`: expected CLASS=WEIGHT, e.g. roller=0.25"))?;
        let name = name.trim();
        name.parse::<Class>()?;
        let w: f64 = w
            .trim()
            .parse()
            .map_err(|_| format!("`{part}`: weight `{}` is not a number", w.trim()))?;
        if !(w.is_finite() && w >= 0.0) {
            return Err(format!("`{part}`: weight must be ≥ 0"));
        }
        if out.iter().any(|(n, _)| n == name) {
            return Err(format!("class `{name}` given twice"));
        }
        out.push((name.to_string(), w));
    }
    if out.is_empty() {
        return Err("empty mix; expected e.g. normal=0.5,roller=0.25,nut=0.25".into());
    }
    if out.iter().all(|(_, w)| *w == 0.0) {
        return Err("every weight is 0".into());
    }
    Ok(out)
}

/// Parses a severity `0.7` or a range `0.5..1.0` (also `0.5..=1.0`, `0.5-1.0`).
pub fn parse_severity(s: &str) -> Result<[f64; 2], String> {
    let s = s.trim();
    let num = |t: &str| -> Result<f64, String> {
        let v: f64 = t
            .trim()
            .parse()
            .map_err(|_| format!("`{}` is not a number", t.trim()))?;
        if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
            return Err(format!("severity {v} is outside [0, 1]"));
        }
        Ok(v)
    };
    let pair = s
        .split_once("..=")
        .or_else(|| s.split_once(".."))
        .or_else(|| {
            s.get(1..)
                .and_then(|r| r.split_once('-').map(|(a, b)| (&s[..a.len() + 1], b)))
        });
    let [lo, hi] = match pair {
        Some((a, b)) => [num(a)?, num(b)?],
        None => {
            let v = num(s)?;
            [v, v]
        }
    };
    if lo > hi {
        return Err(format!("range {lo}..{hi} is empty (low > high)"));
    }
    Ok([lo, hi])
}

/// Parses a duration: `1ms`, `256us` (or `256µs`), `4.096ms`, `0.5s`, or seconds `0.001`.
pub fn parse_duration(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let (num, scale) = if let Some(n) = t.strip_suffix("us").or_else(|| t.strip_suffix("µs")) {
        (n, 1e-6)
    } else if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else {
        (t, 1.0)
    };
    let v: f64 = num.trim().parse().map_err(|_| {
        format!("`{s}` is not a duration; expected e.g. 1ms, 256us, 0.001 (seconds)")
    })?;
    let v = v * scale;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("`{s}` must be a positive duration"));
    }
    Ok(v)
}

/// Door ids from `--doors`: a number `N` gives `PREFIX1 … PREFIXN`; otherwise a
/// comma-separated list of ids.
pub fn door_ids(spec: &str, prefix: &str) -> Result<Vec<String>, String> {
    let spec = spec.trim();
    if let Ok(n) = spec.parse::<usize>() {
        if n == 0 || n > 100_000 {
            return Err(format!("{n} doors: expected 1 to 100000"));
        }
        return Ok((1..=n).map(|k| format!("{prefix}{k}")).collect());
    }
    let ids: Vec<String> = spec
        .split(',')
        .map(|p| p.trim().to_string())
        .filter(|p| !p.is_empty())
        .collect();
    if ids.is_empty() {
        return Err("no door ids; expected a number or a list like T01-D1,T01-D2".into());
    }
    for id in &ids {
        if id.contains(['"', '\n', '\r']) {
            return Err(format!("door id `{id}` holds a quote or line break"));
        }
    }
    let mut seen = std::collections::BTreeSet::new();
    for id in &ids {
        if !seen.insert(id) {
            return Err(format!("door id `{id}` given twice"));
        }
    }
    Ok(ids)
}

/// Counts per class by largest remainder: exact shares of `n`, ties to the earlier class.
fn apportion(n: usize, weights: &[f64]) -> Vec<usize> {
    let total: f64 = weights.iter().sum();
    let quotas: Vec<f64> = weights.iter().map(|w| w / total * n as f64).collect();
    let mut counts: Vec<usize> = quotas.iter().map(|q| q.floor() as usize).collect();
    let mut left = n - counts.iter().sum::<usize>();
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| {
        let ra = quotas[a] - quotas[a].floor();
        let rb = quotas[b] - quotas[b].floor();
        rb.total_cmp(&ra).then(a.cmp(&b))
    });
    for &k in &order {
        if left == 0 {
            break;
        }
        counts[k] += 1;
        left -= 1;
    }
    counts
}

impl PlanOptions {
    /// Builds the operation specs: class counts by largest remainder, each class cycling
    /// through the profiles, then (if `shuffle`) shuffled by the seed; ids `1…N`
    /// zero-padded; doors in turn; severities uniform in the range.
    pub fn build(&self) -> Result<Vec<OperationSpec>, SimError> {
        if self.operations == 0 {
            return Err(spec_err("the number of operations must be at least 1"));
        }
        if self.operations > 10_000_000 {
            return Err(spec_err("at most 10000000 operations"));
        }
        if self.profiles.is_empty() {
            return Err(spec_err("no open/close time settings given"));
        }
        for p in &self.profiles {
            if !(p.is_finite() && *p > 0.0) {
                return Err(spec_err(format!(
                    "open/close time {p} must be a positive number"
                )));
            }
        }
        if self.doors.is_empty() {
            return Err(spec_err("no door ids given"));
        }
        let [lo, hi] = self.severity;
        if !(lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi && hi <= 1.0) {
            return Err(spec_err(format!(
                "severity range {lo}..{hi} must lie in [0, 1]"
            )));
        }
        let mut classes = Vec::new();
        let mut weights = Vec::new();
        for (name, w) in &self.mix {
            let c: Class = name.parse().map_err(spec_err)?;
            if !(w.is_finite() && *w >= 0.0) {
                return Err(spec_err(format!("weight of `{name}` must be ≥ 0")));
            }
            classes.push(c);
            weights.push(*w);
        }
        if weights.iter().sum::<f64>() <= 0.0 {
            return Err(spec_err("the class mix has no positive weight"));
        }
        let counts = apportion(self.operations, &weights);
        let mut plan: Vec<(Class, f64)> = Vec::with_capacity(self.operations);
        // Each class cycles through the profiles, continuing where the previous class
        // stopped, so both every class and the whole plan are spread evenly.
        let mut cursor = 0usize;
        for (c, n) in classes.iter().zip(&counts) {
            for _ in 0..*n {
                plan.push((*c, self.profiles[cursor % self.profiles.len()]));
                cursor += 1;
            }
        }
        let mut rng = ChaCha8Rng::seed_from_u64(mix64(self.seed ^ 0x706c_616e));
        if self.shuffle {
            plan.shuffle(&mut rng);
        }
        let width = self.operations.to_string().len();
        let mut specs = Vec::with_capacity(plan.len());
        for (k, (class, profile_s)) in plan.into_iter().enumerate() {
            let u: f64 = rng.random();
            let fault = match class {
                Class::Normal => None,
                Class::Fault(kind) => Some(Fault::new(kind, lo + (hi - lo) * u)?),
            };
            specs.push(OperationSpec {
                operation_id: format!("{:0width$}", k + 1),
                door_id: self.doors[k % self.doors.len()].clone(),
                profile_s,
                fault,
            });
        }
        Ok(specs)
    }
}

/// What [`write_dataset`] wrote.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct DatasetSummary {
    /// Operations written.
    pub operations: usize,
    /// Strokes written (two per operation).
    pub strokes: usize,
    /// Samples written over all strokes.
    pub samples: usize,
    /// Operations per label.
    pub labels: BTreeMap<String, usize>,
    /// Operations per open/close time setting (as written in the manifest).
    pub profiles: BTreeMap<String, usize>,
    /// Shortest and longest stroke, s.
    pub stroke_duration_s: [f64; 2],
    /// Strokes that did not reach the end stop: the EDCU switched off on its timeout
    /// (e.g. a strong obstruction). They are written like the others.
    pub timeouts: usize,
}

/// Simulates `specs` (operation `k` with seed [`operation_seed`]`(seed, k)`) and writes
/// them with `truth.csv`, `answers.csv` and `dataset.toml` to `dir` (which must not hold
/// a dataset already). With `parallel`, operations are simulated on the rayon pool in
/// bounded batches; the bytes written are the same either way. `progress` is called
/// with the number of operations written so far.
pub fn write_dataset(
    sim: &Simulator,
    specs: &[OperationSpec],
    seed: u64,
    dir: &Path,
    parallel: bool,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<DatasetSummary, SimError> {
    let mut ids = std::collections::BTreeSet::new();
    for s in specs {
        if !ids.insert(s.operation_id.as_str()) {
            return Err(spec_err(format!(
                "operation id `{}` appears twice",
                s.operation_id
            )));
        }
    }
    let mut writer = DatasetWriter::create(dir)?;
    writer.write_info(&sim.dataset_info())?;
    let summary = write_operations(
        &mut writer,
        specs.len(),
        &|k| sim.simulate_operation_counted(&specs[k], operation_seed(seed, k as u64)),
        parallel,
        progress,
    )?;
    writer.finish()?;
    Ok(summary)
}

/// One simulated operation: the operation, its truth (open, close), its answer and the
/// number of strokes that ran into the EDCU's timeout.
pub(super) type Simulated = Result<
    (
        crate::dataset::Operation,
        [crate::dataset::Truth; 2],
        crate::dataset::Answer,
        usize,
    ),
    SimError,
>;

/// Writes operations `0..n` (`simulate(k)` gives operation `k`) to `writer` in order;
/// with `parallel`, batch `b + 1` is simulated on the rayon pool while batch `b` is
/// written, so the bytes do not depend on the number of threads.
pub(super) fn write_operations(
    writer: &mut DatasetWriter,
    n: usize,
    simulate: &(dyn Fn(usize) -> Simulated + Sync),
    parallel: bool,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<DatasetSummary, SimError> {
    let mut summary = DatasetSummary {
        stroke_duration_s: [f64::INFINITY, 0.0],
        ..DatasetSummary::default()
    };
    let batch = if parallel {
        (rayon::current_num_threads() * 4).max(4)
    } else {
        1
    };
    let compute = |range: std::ops::Range<usize>| -> Vec<Simulated> {
        if parallel {
            range.into_par_iter().map(simulate).collect()
        } else {
            range.map(simulate).collect()
        }
    };
    let mut done = 0usize;
    let mut write = |results: Vec<Simulated>| -> Result<(), SimError> {
        for r in results {
            let (op, truth, answer, timeouts) = r?;
            summary.timeouts += timeouts;
            writer.write_operation(&op, Some(&truth), Some(&answer))?;
            summary.operations += 1;
            *summary.labels.entry(answer.label.clone()).or_default() += 1;
            *summary
                .profiles
                .entry(ryu::Buffer::new().format(op.profile_s).to_string())
                .or_default() += 1;
            for d in crate::dataset::Direction::BOTH {
                let s = op.strokes.get(d);
                summary.strokes += 1;
                summary.samples += s.len();
                if let Some(&t) = s.time_s.last() {
                    summary.stroke_duration_s[0] = summary.stroke_duration_s[0].min(t);
                    summary.stroke_duration_s[1] = summary.stroke_duration_s[1].max(t);
                }
            }
            done += 1;
        }
        progress(done);
        Ok(())
    };
    // Pipelined: batch b + 1 is simulated while batch b is written (in order).
    let mut pending: Option<Vec<Simulated>> = None;
    let mut from = 0usize;
    while from < n {
        let to = n.min(from + batch);
        let previous = pending.take();
        let (written, next) = if parallel {
            rayon::join(|| previous.map_or(Ok(()), &mut write), || compute(from..to))
        } else {
            (previous.map_or(Ok(()), &mut write), compute(from..to))
        };
        written?;
        pending = Some(next);
        from = to;
    }
    if let Some(last) = pending {
        write(last)?;
    }
    if summary.strokes == 0 {
        summary.stroke_duration_s = [0.0, 0.0];
    }
    Ok(summary)
}
