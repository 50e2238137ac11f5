//! The trained door model: [`TrainConfig::fit`] (in `train.rs`) → [`DoorModel`] →
//! [`Diagnosis`].

use super::calibration::{FleetCalibration, TemperatureModel};
use super::centroid::CentroidModel;
use super::classifier::{ClassifierScratch, SignatureClassifier};
use super::config::{Method, PaperStrokes, TrainConfig};
use super::directional::DirectionalTest;
use super::model_file::ModelFile;
use super::reference::{Lookup, Reference};
use super::signature::{Signature, SignatureScratch};
use super::{DiagnoseError, Diagnoser, Diagnosis, Verdict};
use crate::dataset::{Direction, Operation};
use crate::detect::{self, Contributions, PcaModel};
use crate::estimate::{self, Estimator, OperationEstimate};
use crate::identify::{FeatureScratch, Identifier, PowerRate};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;

/// The label (and class) of healthy operations.
pub const NORMAL: &str = "normal";
/// The class of a fault no method can name.
const UNKNOWN: &str = "unknown";
/// Maps an operation's six parameters to the offsets the classifier sees (a door with
/// its own reference passes its own: see [`DoorModel::not_estimated`]).
pub(crate) type OffsetsFn<'a> = dyn Fn(&[f64; 6]) -> [f64; 6] + 'a;

/// A stroke that does not move is stalled (a fault) when its mean absolute motor current
/// is at least this multiple of the current the healthy Coulomb friction needs
/// (`β_ref/Kt`); below it the drive was not pushing (a stroke not commanded).
pub const STALL_CURRENT: f64 = 0.5;

/// The paper's identification model: rough-set rules over discretized power-rate angle
/// features of the fault-only training operations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperModel {
    /// Condition attributes (`A0…` opening stroke, `C0…` closing stroke).
    pub attributes: Vec<String>,
    /// Which strokes.
    pub strokes: PaperStrokes,
    /// Frozen cuts and rules.
    pub identifier: Identifier,
    /// Training objects (fault operations).
    pub operations: usize,
    /// Whether the exact reducts were too many and Johnson's greedy reduct was used.
    pub greedy_fallback: bool,
}

/// A training operation left out, with the reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkippedOperation {
    /// The operation.
    pub operation_id: String,
    /// Why.
    pub reason: String,
}

/// What training saw and did.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrainingSummary {
    /// Operations given.
    pub operations: usize,
    /// Operations without a label (not used).
    pub unlabelled: usize,
    /// Operations used per label (`normal` first), after the skips.
    pub classes: Vec<(String, usize)>,
    /// The settings with a reference of their own, s.
    pub settings: Vec<f64>,
    /// Operations left out, with the reasons.
    pub skipped: Vec<SkippedOperation>,
    /// Other remarks (classes too small to train, fallbacks).
    pub notes: Vec<String>,
}

/// The class one identification method gives a detected fault.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodOutcome {
    /// The method.
    pub method: Method,
    /// A trained fault class or `unknown`.
    pub class: String,
    /// Rules or distances behind the answer (readable text).
    pub rules: Vec<String>,
    /// Why the method could not decide, if so.
    pub remark: Option<String>,
}

/// Caller-owned buffers of [`DoorModel::diagnose_with`]: reuse one per thread and the
/// hot path does not allocate once the buffers have grown.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    pub(super) est: estimate::Scratch,
    pca: detect::Scratch,
    contrib: Contributions,
    sig: SignatureScratch,
    pub(super) bands: Vec<f64>,
    features: Vec<f64>,
    cls: ClassifierScratch,
    per_class: Vec<(f64, f64)>,
    power: FeatureScratch,
    pub(super) paper_row: Vec<f64>,
}

impl Scratch {
    /// Empty buffers.
    pub fn new() -> Self {
        Self::default()
    }
}

/// A trained diagnosis model: everything needed to diagnose an operation.
#[derive(Debug, Clone, PartialEq)]
pub struct DoorModel {
    pub(super) file: ModelFile,
    pub(super) estimator: Estimator,
    pub(super) signature: Signature,
    pub(super) power_rate: PowerRate,
}

/// The result of stage 1 and the offsets, for one operation.
/// What decides an alarm in [`DoorModel::assess`]: a PCA model and, when given, the
/// directional test beside it (the static model's, or a door's own in a history).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Detector<'a> {
    pub(crate) pca: &'a PcaModel,
    pub(crate) directional: Option<&'a DirectionalTest>,
}

#[derive(Clone)]
pub(crate) struct Prepared {
    pub(crate) est: OperationEstimate,
    pub(crate) lookup: Lookup,
    /// The offsets the detection and identification see (the fleet reference's by
    /// default; the door's own in a history).
    pub(crate) offsets: [f64; 6],
}

/// Estimates both strokes; an unidentifiable stroke is an error with its reason. With
/// `full`, every rule of the format is checked first ([`Operation::validate`]);
/// otherwise (the hot path) only what the diagnosis uses: the estimator checks the
/// time, current and angle columns itself.
pub(super) fn estimate_checked(
    estimator: &Estimator,
    op: &Operation,
    s: &mut estimate::Scratch,
    full: bool,
) -> Result<OperationEstimate, String> {
    if full {
        op.validate()?;
    } else if !(op.profile_s.is_finite() && op.profile_s > 0.0) {
        return Err(format!(
            "`profile_s` is {}, expected a positive number of seconds",
            op.profile_s
        ));
    }
    let e = estimator
        .estimate_operation(op, s)
        .map_err(|e| e.to_string())?;
    for d in Direction::BOTH {
        let g = &e.get(d).diagnostics;
        if !g.identifiable {
            return Err(format!(
                "{d} stroke: the parameters are not identifiable from its estimation window \
                 (condition number {:.3e} above the bound {:.1e})",
                g.condition,
                estimator.config().max_condition
            ));
        }
    }
    Ok(e)
}

/// Raw residual band amplitudes of both strokes (closing, then opening) into `s.bands`.
pub(super) fn raw_bands(
    sig: &Signature,
    op: &Operation,
    e: &OperationEstimate,
    kt: f64,
    s: &mut Scratch,
) -> Result<(), DiagnoseError> {
    let nb = sig.len();
    s.bands.clear();
    s.bands.resize(2 * nb, 0.0);
    for (k, d) in [Direction::Close, Direction::Open].into_iter().enumerate() {
        let (head, tail) = s.bands.split_at_mut(nb);
        let out = if k == 0 { head } else { tail };
        sig.compute_into(op.strokes.get(d), e.get(d), kt, &mut s.sig, out)
            .map_err(|err| DiagnoseError::Signature {
                message: format!("{d} stroke: {err}"),
            })?;
    }
    Ok(())
}

/// The feature vector of the `signature` classifier into `out`; `false` when the
/// signature is used but its bands are missing.
pub(super) fn features_into(
    config: &TrainConfig,
    reference: &Reference,
    lk: Lookup,
    offsets: &[f64; 6],
    bands: Option<&[f64]>,
    out: &mut Vec<f64>,
) -> bool {
    out.clear();
    if config.classifier.offsets {
        out.extend_from_slice(offsets);
    }
    if config.classifier.signature {
        let Some(b) = bands else {
            return false;
        };
        for (k, a) in b.iter().enumerate() {
            out.push(band_excess(*a, reference.band_power(lk, k)));
        }
    }
    true
}

/// The signature feature of band amplitude `a` against the healthy band power `p`:
/// the signed root of the power excess, `sign(a² − p) √|a² − p|`.
fn band_excess(a: f64, p: f64) -> f64 {
    let d = a * a - p;
    d.signum() * d.abs().sqrt()
}

/// The paper's power-rate angle features of the chosen strokes into `s.paper_row`.
pub(super) fn paper_features(
    pr: &PowerRate,
    strokes: PaperStrokes,
    op: &Operation,
    s: &mut Scratch,
) -> Result<(), crate::identify::IdentifyError> {
    let d = pr.len();
    let dirs: &[Direction] = match strokes {
        PaperStrokes::Open => &[Direction::Open],
        PaperStrokes::Close => &[Direction::Close],
        PaperStrokes::Both => &[Direction::Open, Direction::Close],
    };
    s.paper_row.clear();
    s.paper_row.resize(d * dirs.len(), 0.0);
    for (k, dir) in dirs.iter().enumerate() {
        let out = &mut s.paper_row[k * d..(k + 1) * d];
        pr.compute_into(op.strokes.get(*dir), &mut s.power, out)?;
    }
    Ok(())
}

impl DoorModel {
    /// The fleet calibration, when the model has one (`doorwatch calibrate`).
    pub fn calibration(&self) -> Option<&FleetCalibration> {
        self.file.calibration.as_ref()
    }

    /// Sets (or clears) the fleet calibration.
    pub fn set_calibration(&mut self, c: Option<FleetCalibration>) {
        self.file.calibration = c;
    }

    /// The temperature model `doorwatch train` fitted on the training set's healthy
    /// operations, when they carried `ambient_c` (see
    /// [`fit_temperature`](super::calibration::fit_temperature)).
    pub fn trained_temperature(&self) -> Option<&TemperatureModel> {
        self.file.temperature.as_ref()
    }

    /// The temperature model the per-door path compensates with: the fleet
    /// calibration's when it has one, else the training set's.
    pub fn temperature(&self) -> Option<&TemperatureModel> {
        self.calibration()
            .and_then(|c| c.temperature.as_ref())
            .or(self.trained_temperature())
    }

    /// The healthy reference parameters at an open/close setting (the fleet's).
    pub fn reference_params(&self, profile_s: f64) -> [f64; 6] {
        let r = &self.file.reference;
        r.params(r.lookup(profile_s))
    }

    /// Per trained fault class, the mean relative offsets of its training operations
    /// (Table 2 order): the directions a door's health index is measured along.
    pub fn fault_directions(&self) -> Vec<(String, [f64; 6])> {
        let Some(c) = &self.file.centroid else {
            return Vec::new();
        };
        c.classes
            .iter()
            .map(|(name, z)| {
                (
                    name.clone(),
                    std::array::from_fn(|k| c.mean[k] + c.sd[k] * z[k]),
                )
            })
            .collect()
    }

    /// The directional test beside the PCA, when the model has one.
    pub fn directional(&self) -> Option<&DirectionalTest> {
        self.file.directional.as_ref()
    }

    /// The training settings.
    pub fn config(&self) -> &TrainConfig {
        &self.file.config
    }

    /// The torque constant the parameters are estimated with, N m/A.
    pub fn torque_constant(&self) -> f64 {
        self.file.config.estimate.torque_constant
    }

    /// `normal` then the trained fault classes.
    pub fn classes(&self) -> &[String] {
        &self.file.classes
    }

    /// The healthy reference.
    pub fn reference(&self) -> &Reference {
        &self.file.reference
    }

    /// The PCA detection model.
    pub fn pca(&self) -> &PcaModel {
        &self.file.pca
    }

    /// The `signature` classifier, if fault classes were trained.
    pub fn signature_classifier(&self) -> Option<&SignatureClassifier> {
        self.file.signature.as_ref()
    }

    /// The `centroid` baseline, if fault classes were trained.
    pub fn centroid(&self) -> Option<&CentroidModel> {
        self.file.centroid.as_ref()
    }

    /// The paper's rough-set model, if fault classes were trained.
    pub fn paper(&self) -> Option<&PaperModel> {
        self.file.paper.as_ref()
    }

    /// What training saw.
    pub fn training(&self) -> &TrainingSummary {
        &self.file.training
    }

    /// The method that fills [`Diagnosis::class`].
    pub fn method(&self) -> Method {
        self.file.config.method
    }

    /// Selects the method that fills [`Diagnosis::class`] (every model holds all).
    pub fn set_method(&mut self, m: Method) {
        self.file.config.method = m;
    }

    /// The methods this model can answer with (those that were trained).
    pub fn methods(&self) -> Vec<Method> {
        Method::ALL
            .into_iter()
            .filter(|m| match m {
                Method::Signature => self.file.signature.is_some(),
                Method::Paper => self.file.paper.is_some(),
                Method::Centroid => self.file.centroid.is_some(),
            })
            .collect()
    }

    /// The estimator of stage 1 (its settings are the model's).
    pub fn estimator(&self) -> &Estimator {
        &self.estimator
    }

    /// The signature extractor.
    pub fn signature(&self) -> &Signature {
        &self.signature
    }

    /// The paper's feature extractor.
    pub fn power_rate(&self) -> &PowerRate {
        &self.power_rate
    }

    /// Diagnoses one operation with the model's method, reusing `scratch`. Never
    /// panics on bad data: problems come back as [`Verdict::Undetermined`] with a
    /// reason.
    pub fn diagnose_with(&self, op: &Operation, scratch: &mut Scratch) -> Diagnosis {
        self.run(op, scratch, false).0
    }

    /// Diagnoses one operation and also gives the answer of every trained
    /// identification method (for evaluation); the diagnosis itself is the one of
    /// [`diagnose_with`](Self::diagnose_with).
    pub fn diagnose_all_with(
        &self,
        op: &Operation,
        scratch: &mut Scratch,
    ) -> (Diagnosis, Vec<MethodOutcome>) {
        self.run(op, scratch, true)
    }

    pub(crate) fn blank(&self, op: &Operation) -> Diagnosis {
        Diagnosis {
            operation_id: op.operation_id.clone(),
            door_id: op.door_id.clone(),
            profile_s: op.profile_s,
            verdict: Verdict::Undetermined,
            class: UNKNOWN.into(),
            reason: None,
            params: None,
            offsets: None,
            spe: None,
            t2: None,
            phi: None,
            limits: self.file.pca.limits(),
            top_contributor: None,
            contributions: Vec::new(),
            rules: Vec::new(),
            method: self.method().as_str().into(),
        }
    }

    /// The diagnosis of an operation that could not be estimated (`reason`): `fault`
    /// (class `unknown`) when a stroke is **stalled** — the door does not move, or hardly
    /// (no usable motion run), while the motor draws a mean current of at least
    /// [`STALL_CURRENT`] × the current the healthy reference's Coulomb friction needs
    /// (`β_ref/Kt`): a jammed door or drive, the worst fault there is; else
    /// `undetermined` (no motion and no drive current: a stroke that was not commanded,
    /// or a recording problem). Checked only on this path, so it costs nothing on
    /// estimable operations.
    ///
    /// The class of a stalled operation comes from its other stroke, when that one moved
    /// (see [`stalled_outcome`](Self::stalled_outcome)); `all` asks for it even when the
    /// model's method is another (evaluation), as [`assess`](Self::assess) does.
    /// `offsets` maps the six parameters to the offsets the classifier sees (`None`:
    /// against the model's reference; a door with its own reference passes its own).
    pub(crate) fn not_estimated(
        &self,
        op: &Operation,
        reason: String,
        s: &mut Scratch,
        all: bool,
        offsets: Option<&OffsetsFn<'_>>,
    ) -> (Diagnosis, Vec<MethodOutcome>) {
        let mut d = self.blank(op);
        let kt = self.estimator.config().torque_constant;
        let reference = self.reference_params(op.profile_s);
        for (dir, beta) in [
            (Direction::Close, reference[2]),
            (Direction::Open, reference[5]),
        ] {
            let stroke = op.strokes.get(dir);
            let no_motion = matches!(
                self.estimator.estimate(stroke, &mut s.est),
                Err(estimate::EstimateError::NoMotion { .. })
                    | Err(estimate::EstimateError::TooShort { samples: 0, .. })
            );
            let n = stroke.current_a.len();
            if !no_motion || n == 0 {
                continue;
            }
            let mean_abs = stroke.current_a.iter().map(|i| i.abs()).sum::<f64>() / n as f64;
            let friction = beta / kt;
            if mean_abs.is_finite() && friction > 0.0 && mean_abs >= STALL_CURRENT * friction {
                d.verdict = Verdict::Fault;
                d.reason = Some(format!(
                    "{dir} stroke stalled: the door does not move while the motor draws a mean \
                     {mean_abs:.3} A ({:.1} × the {friction:.3} A the healthy friction needs): a \
                     jammed door or drive ({reason})",
                    mean_abs / friction
                ));
                let primary = self.method();
                let mut outcomes = Vec::new();
                if (all || primary == Method::Signature)
                    && let Some(o) = self.stalled_outcome(op, dir, s, offsets)
                {
                    if primary == Method::Signature {
                        d.class = o.class.clone();
                        d.rules = o.rules.clone();
                    }
                    outcomes.push(o);
                }
                return (d, outcomes);
            }
        }
        d.reason = Some(reason);
        (d, Vec::new())
    }

    /// The `signature` method's answer for an operation whose `stalled` stroke did not
    /// move, from the other stroke alone: its three offsets and its bands, classified by
    /// the model marginalised to those features
    /// ([`SignatureClassifier::classify_marginal`]). A door that jams in one direction
    /// still shows its fault in the other: a roller's flat spot that stops the closing
    /// leaf raises the opening stroke's friction and ripple. Only a moving stroke that is
    /// itself off the healthy spread (its healthy `d²` over the same χ²(k) quantile) is
    /// classified; one that looks healthy leaves the class `unknown` (the fault is in the
    /// stalled direction only, and its nearest class would be a guess). `None` when the model has
    /// no signature classifier, the other stroke cannot be estimated or identified, or
    /// its bands cannot be computed.
    fn stalled_outcome(
        &self,
        op: &Operation,
        stalled: Direction,
        s: &mut Scratch,
        offsets: Option<&OffsetsFn<'_>>,
    ) -> Option<MethodOutcome> {
        let c = self.file.signature.as_ref()?;
        let cfg = &self.file.config.classifier;
        let moving = match stalled {
            Direction::Close => Direction::Open,
            Direction::Open => Direction::Close,
        };
        let stroke = op.strokes.get(moving);
        let est = self.estimator.estimate(stroke, &mut s.est).ok()?;
        if !est.diagnostics.identifiable {
            return None;
        }
        let lookup = self.file.reference.lookup(op.profile_s);
        // Feature layout: [J_c α_c β_c J_o α_o β_o] then the close bands, the open bands.
        // The stalled stroke's three slots hold the reference (their offsets unused).
        let side = usize::from(moving == Direction::Open);
        let mut params = self.file.reference.params(lookup);
        params[3 * side..3 * side + 3].copy_from_slice(&[
            est.params.j,
            est.params.alpha,
            est.params.beta,
        ]);
        let u = match offsets {
            Some(f) => f(&params),
            None => self.file.reference.offsets(lookup, &params),
        };
        let mut keep = Vec::new();
        s.features.clear();
        if cfg.offsets {
            keep.extend(3 * side..3 * side + 3);
            s.features.extend_from_slice(&u[3 * side..3 * side + 3]);
        }
        if cfg.signature {
            let nb = self.signature.len();
            s.bands.clear();
            s.bands.resize(nb, 0.0);
            let kt = self.torque_constant();
            self.signature
                .compute_into(stroke, &est, kt, &mut s.sig, &mut s.bands)
                .ok()?;
            let first = if cfg.offsets { 6 } else { 0 };
            for (k, a) in s.bands.iter().enumerate() {
                let band = side * nb + k;
                keep.push(first + band);
                s.features.push(band_excess(
                    *a,
                    self.file.reference.band_power(lookup, band),
                ));
            }
        }
        let q = self.file.reference.spread_index(lookup);
        let (dec, d2_healthy) = c.classify_marginal(&s.features, &keep, q)?;
        let name = &c.classes()[dec.best].name;
        let thr = c.marginal_threshold(keep.len())?;
        let k = keep.len();
        let (class, rule) = if d2_healthy.is_nan() || d2_healthy <= thr {
            (
                UNKNOWN.to_string(),
                format!(
                    "{moving} stroke alone: it looks healthy (d² = {d2_healthy:.1} ≤ {thr:.1} from \
                     the healthy spread): the stalled stroke's fault cannot be named from it"
                ),
            )
        } else if dec.unknown {
            (
                UNKNOWN.to_string(),
                format!(
                    "{moving} stroke alone: nearest class {name}: d² = {:.1} > {thr:.1} (χ²({k}) \
                     limit): no trained class explains it",
                    dec.d2
                ),
            )
        } else {
            (
                name.clone(),
                format!(
                    "{moving} stroke alone: {name}: d² = {:.1} ≤ {thr:.1} (χ²({k}) limit), \
                     magnitude {:.2} of the training mean",
                    dec.d2, dec.magnitude
                ),
            )
        };
        Some(MethodOutcome {
            method: Method::Signature,
            class,
            rules: vec![rule],
            remark: None,
        })
    }

    pub(crate) fn prepare(&self, op: &Operation, s: &mut Scratch) -> Result<Prepared, String> {
        let est = estimate_checked(&self.estimator, op, &mut s.est, false)?;
        let lookup = self.file.reference.lookup(op.profile_s);
        let offsets = self
            .file
            .reference
            .offsets(lookup, &est.params().to_array());
        if offsets.iter().any(|v| !v.is_finite()) {
            return Err("the relative offsets are not finite".into());
        }
        Ok(Prepared {
            est,
            lookup,
            offsets,
        })
    }

    fn run(&self, op: &Operation, s: &mut Scratch, all: bool) -> (Diagnosis, Vec<MethodOutcome>) {
        match self.prepare(op, s) {
            Ok(prep) => {
                let detector = Detector {
                    pca: &self.file.pca,
                    directional: self.file.directional.as_ref(),
                };
                self.assess(op, &prep, detector, None, s, all)
            }
            Err(reason) => self.not_estimated(op, reason, s, all, None),
        }
    }

    /// Stages 2 and 3 on prepared offsets: the detector's PCA scores them, and its
    /// directional test (when given) raises an alarm the PCA does not; `forced` (when
    /// given) replaces both (a door's commissioning test decides instead); then
    /// identification of a fault.
    pub(crate) fn assess(
        &self,
        op: &Operation,
        prep: &Prepared,
        detector: Detector<'_>,
        forced: Option<bool>,
        s: &mut Scratch,
        all: bool,
    ) -> (Diagnosis, Vec<MethodOutcome>) {
        let Detector { pca, directional } = detector;
        let mut d = self.blank(op);
        d.limits = pca.limits();
        d.params = Some(prep.est.params());
        d.offsets = Some(prep.offsets);
        d.reason = self.file.reference.remark(prep.lookup, op.profile_s);
        let stats =
            match pca.score_with_contributions_into(&prep.offsets, &mut s.pca, &mut s.contrib) {
                Ok(st) => st,
                Err(e) => {
                    d.reason = Some(format!("detection: {e}"));
                    return (d, Vec::new());
                }
            };
        d.spe = Some(stats.spe);
        d.t2 = Some(stats.t2);
        d.phi = Some(stats.phi);
        let vars = pca.variables();
        d.contributions = vars
            .iter()
            .cloned()
            .zip(s.contrib.basis_rbc().iter().copied())
            .collect();
        d.top_contributor = vars.get(s.contrib.top).cloned();
        let mut fault = stats.fault;
        if !fault && let Some(t) = directional {
            let s = t.score(&prep.offsets);
            if s.t > t.limit {
                fault = true;
                let r = t.remark(s);
                d.reason = Some(match d.reason.take() {
                    Some(prev) => format!("{prev}; {r}"),
                    None => r,
                });
            }
        }
        if !forced.unwrap_or(fault) {
            d.verdict = Verdict::Healthy;
            d.class = NORMAL.into();
            return (d, Vec::new());
        }
        d.verdict = Verdict::Fault;
        let primary = self.method();
        let methods: Vec<Method> = if all { self.methods() } else { vec![primary] };
        let mut outcomes = Vec::with_capacity(methods.len());
        for m in methods {
            outcomes.push(self.identify(m, op, prep, s));
        }
        if let Some(o) = outcomes.iter().find(|o| o.method == primary) {
            d.class = o.class.clone();
            d.rules = o.rules.clone();
            if let Some(r) = &o.remark {
                d.reason = Some(match d.reason.take() {
                    Some(prev) => format!("{prev}; {r}"),
                    None => r.clone(),
                });
            }
        } else {
            d.reason = Some(format!(
                "the `{primary}` method was not trained (no fault classes): the fault is unknown"
            ));
        }
        (d, outcomes)
    }

    fn identify(
        &self,
        m: Method,
        op: &Operation,
        prep: &Prepared,
        s: &mut Scratch,
    ) -> MethodOutcome {
        let mut out = MethodOutcome {
            method: m,
            class: UNKNOWN.into(),
            rules: Vec::new(),
            remark: None,
        };
        match m {
            Method::Signature => {
                let Some(c) = &self.file.signature else {
                    out.remark = Some("no fault classes were trained".into());
                    return out;
                };
                let cfg = &self.file.config;
                if cfg.classifier.signature
                    && let Err(e) =
                        raw_bands(&self.signature, op, &prep.est, self.torque_constant(), s)
                {
                    out.remark = Some(format!("identification impossible: {e}"));
                    return out;
                }
                let bands = cfg.classifier.signature.then_some(&s.bands[..]);
                features_into(
                    cfg,
                    &self.file.reference,
                    prep.lookup,
                    &prep.offsets,
                    bands,
                    &mut s.features,
                );
                let q = self.file.reference.spread_index(prep.lookup);
                if let Some((best, d2, a)) =
                    c.classify_into(&s.features, q, &mut s.cls, &mut s.per_class)
                {
                    let name = &c.classes()[best].name;
                    let thr = c.threshold();
                    if d2 <= thr {
                        out.class = name.clone();
                        out.rules.push(format!(
                            "{name}: d² = {d2:.1} ≤ {thr:.1} (χ² limit), magnitude {a:.2} of the training mean"
                        ));
                    } else {
                        out.rules.push(format!(
                            "nearest class {name}: d² = {d2:.1} > {thr:.1} (χ² limit): no trained class explains the fault"
                        ));
                    }
                }
            }
            Method::Centroid => {
                if let Some(c) = &self.file.centroid
                    && let Some((i, dist)) = c.classify(&prep.offsets)
                {
                    let name = c.classes[i].0.clone();
                    out.rules.push(format!(
                        "nearest centroid {name} at distance {dist:.2} (standardized offsets)"
                    ));
                    out.class = name;
                }
            }
            Method::Paper => {
                let Some(p) = &self.file.paper else {
                    out.remark = Some("the paper's rules were not trained".into());
                    return out;
                };
                if let Err(e) = paper_features(&self.power_rate, p.strokes, op, s) {
                    out.remark = Some(format!("paper features: {e}"));
                    return out;
                }
                match p.identifier.predict(&s.paper_row) {
                    Ok(pred) => {
                        out.rules = p.identifier.rule_texts(&pred);
                        out.class = pred.label;
                        if out.rules.is_empty() {
                            out.remark = Some("no rule matches".into());
                        }
                    }
                    Err(e) => out.remark = Some(format!("paper rules: {e}")),
                }
            }
        }
        out
    }
}

impl Diagnoser for DoorModel {
    fn diagnose(&self, op: &Operation) -> Diagnosis {
        thread_local! {
            static SCRATCH: RefCell<Scratch> = RefCell::new(Scratch::new());
        }
        SCRATCH.with(|s| match s.try_borrow_mut() {
            Ok(mut s) => self.diagnose_with(op, &mut s),
            Err(_) => self.diagnose_with(op, &mut Scratch::new()),
        })
    }
}
