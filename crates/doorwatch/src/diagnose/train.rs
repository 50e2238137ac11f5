//! Training ([`TrainConfig::fit`]): one function per stage of the [module docs](super) —
//! estimation, the healthy reference, the offsets, PCA, and each identification method.

use super::calibration::{
    DoorSeries, MIN_TEMPERATURE_OPERATIONS, TemperatureModel, fit_temperature,
};
use super::centroid::CentroidModel;
use super::classifier::{Row, SignatureClassifier};
use super::config::{PaperStrokes, TrainConfig};
use super::directional::DirectionalTest;
use super::model::{
    DoorModel, NORMAL, PaperModel, Scratch, SkippedOperation, TrainingSummary, estimate_checked,
    features_into, paper_features, raw_bands,
};
use super::model_file::{FORMAT, FORMAT_VERSION, ModelFile};
use super::reference::{HealthyRow, Lookup, Reference};
use super::signature::Signature;
use super::{DiagnoseError, OperationParams};
use crate::dataset::Operation;
use crate::detect::{self, PcaModel};
use crate::estimate::{Estimator, OperationEstimate};
use crate::identify::{self, PowerRate};
use rayon::prelude::*;

/// Fewest healthy operations that give a reference and PCA limits.
const MIN_HEALTHY: usize = 10;

fn train_err(message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Train {
        message: message.into(),
    }
}

/// The label of a training operation; `None` when missing or blank.
fn label_of(op: &Operation) -> Option<&str> {
    op.label.as_deref().filter(|l| !l.trim().is_empty())
}

/// The configuration being trained (with the torque constant copied where the paper's
/// features need it) and the feature makers built from it.
struct Tools {
    config: TrainConfig,
    estimator: Estimator,
    signature: Signature,
    power_rate: PowerRate,
}

impl Tools {
    fn new(cfg: &TrainConfig) -> Result<Self, DiagnoseError> {
        let mut config = cfg.clone();
        config.paper.features.torque_constant = config.estimate.torque_constant;
        Ok(Self {
            estimator: Estimator::new(config.estimate.clone())?,
            signature: Signature::new(config.signature.clone())?,
            power_rate: PowerRate::new(config.paper.features.clone())?,
            config,
        })
    }
}

/// Per training operation: the estimate (or why not), residual bands, paper features.
struct TrainItem {
    est: Result<OperationEstimate, String>,
    bands: Option<Vec<f64>>,
    paper: Option<Vec<f64>>,
    note: Option<String>,
}

/// A labelled operation whose estimate is usable: its index, label and estimate.
type Good<'a> = (usize, &'a str, &'a OperationEstimate);

/// A usable operation with its reference lookup and relative offsets (Table 2 order).
type Prepared<'a> = (usize, &'a str, Lookup, [f64; 6]);

impl TrainConfig {
    /// Trains a model on labelled operations (labels from [`Operation::label`]:
    /// `normal`, a fault name, or `None` = not used). See the [module docs](super).
    pub fn fit(&self, ops: &[Operation]) -> Result<DoorModel, DiagnoseError> {
        self.fit_with_progress(ops, &|_| {})
    }

    /// [`fit`](Self::fit), calling `progress(k)` after every `k` operations estimated
    /// (from several threads).
    pub fn fit_with_progress(
        &self,
        ops: &[Operation],
        progress: &(dyn Fn(usize) + Sync),
    ) -> Result<DoorModel, DiagnoseError> {
        self.check()?;
        let tools = Tools::new(self)?;
        let items = estimate_all(&tools, ops, progress);
        let (mut summary, good) = summarize(ops, &items);
        let reference = fit_reference(&tools, ops, &items, &good, &summary)?;
        summary.settings = reference.trained_settings();
        let prepared = offsets(&reference, ops, &good);
        let hoff: Vec<[f64; 6]> = prepared
            .iter()
            .filter(|p| p.1 == NORMAL)
            .map(|p| p.3)
            .collect();
        let held_out: Vec<[f64; 6]>;
        let pca_rows: &[[f64; 6]] = if self.held_out_reference {
            held_out = prepared
                .iter()
                .zip(&good)
                .filter(|(p, _)| p.1 == NORMAL)
                .map(|(p, g)| reference.held_out_offsets(p.2, &g.2.params().to_array()))
                .collect();
            &held_out
        } else {
            &hoff
        };
        let pca = fit_pca(&tools.config, pca_rows, &mut summary)?;
        let temperature = fit_training_temperature(ops, &prepared, &mut summary);
        let classes = trained_classes(&tools.config, &mut summary);
        let trained = |l: &str| classes.iter().skip(1).any(|c| c == l);
        let signature = fit_signature(
            &tools,
            &reference,
            &items,
            &prepared,
            &trained,
            &classes,
            &mut summary,
        )?;
        let directional =
            fit_directional(&tools.config, pca_rows, &prepared, &classes, &mut summary);
        let centroid = fit_centroid(&tools.config, &hoff, &prepared, &trained, &classes)?;
        let paper = fit_paper(&tools, &items, &prepared, &trained, &classes, &mut summary)?;
        let file = ModelFile {
            format: FORMAT.into(),
            format_version: FORMAT_VERSION,
            created_by: format!("doorwatch {}", env!("CARGO_PKG_VERSION")),
            config: tools.config,
            classes,
            reference,
            pca,
            signature,
            centroid,
            paper,
            training: summary,
            calibration: None,
            temperature,
            directional,
        };
        DoorModel::from_file(file, None)
    }
}

/// Stage 1: estimates every labelled operation, with its raw residual bands and (fault
/// operations) the paper's features, in parallel.
fn estimate_all(
    tools: &Tools,
    ops: &[Operation],
    progress: &(dyn Fn(usize) + Sync),
) -> Vec<TrainItem> {
    let config = &tools.config;
    let kt = config.estimate.torque_constant;
    let use_sig = config.classifier.signature;
    ops.par_iter()
        .map_init(Scratch::new, |s, op| {
            let label = label_of(op);
            let item = if label.is_none() {
                TrainItem {
                    est: Err("no label".into()),
                    bands: None,
                    paper: None,
                    note: None,
                }
            } else {
                let est = estimate_checked(&tools.estimator, op, &mut s.est, true);
                let mut note = None;
                let bands = match (&est, use_sig) {
                    (Ok(e), true) => match raw_bands(&tools.signature, op, e, kt, s) {
                        Ok(()) => Some(s.bands.clone()),
                        Err(err) => {
                            note = Some(format!("{}: {err}", op.operation_id));
                            None
                        }
                    },
                    _ => None,
                };
                let paper = match (&est, label) {
                    (Ok(_), Some(l)) if l != NORMAL => {
                        match paper_features(&tools.power_rate, config.paper.strokes, op, s) {
                            Ok(()) => Some(s.paper_row.clone()),
                            Err(err) => {
                                note = Some(format!("{}: paper features: {err}", op.operation_id));
                                None
                            }
                        }
                    }
                    _ => None,
                };
                TrainItem {
                    est,
                    bands,
                    paper,
                    note,
                }
            };
            progress(1);
            item
        })
        .collect()
}

/// What stage 1 gave: the summary's counts, skips, notes and classes, and the usable
/// operations.
fn summarize<'a>(ops: &'a [Operation], items: &'a [TrainItem]) -> (TrainingSummary, Vec<Good<'a>>) {
    let mut summary = TrainingSummary {
        operations: ops.len(),
        ..TrainingSummary::default()
    };
    for (op, it) in ops.iter().zip(items) {
        match (label_of(op), &it.est) {
            (None, _) => summary.unlabelled += 1,
            (Some(_), Err(reason)) => summary.skipped.push(SkippedOperation {
                operation_id: op.operation_id.clone(),
                reason: reason.clone(),
            }),
            _ => {}
        }
        if let Some(n) = &it.note {
            summary.notes.push(n.clone());
        }
    }
    let good: Vec<Good<'a>> = ops
        .iter()
        .zip(items)
        .enumerate()
        .filter_map(|(k, (op, it))| Some((k, label_of(op)?, it.est.as_ref().ok()?)))
        .collect();
    let mut labels: Vec<&str> = good.iter().map(|g| g.1).collect();
    labels.sort_unstable();
    labels.dedup();
    // `normal`, then the paper's F(1) roller and F(2) nut, then the others.
    labels.sort_by_key(|l| match *l {
        NORMAL => 0,
        "roller" => 1,
        "nut" => 2,
        _ => 3,
    });
    for l in &labels {
        summary
            .classes
            .push((l.to_string(), good.iter().filter(|g| g.1 == *l).count()));
    }
    (summary, good)
}

/// Stage 2: the healthy reference per setting, from the usable `normal` operations.
fn fit_reference(
    tools: &Tools,
    ops: &[Operation],
    items: &[TrainItem],
    good: &[Good<'_>],
    summary: &TrainingSummary,
) -> Result<Reference, DiagnoseError> {
    let healthy: Vec<&Good<'_>> = good.iter().filter(|g| g.1 == NORMAL).collect();
    if healthy.len() < MIN_HEALTHY {
        return Err(train_err(format!(
            "{} healthy (`normal`) operations could be estimated; at least {MIN_HEALTHY} \
             are needed for the reference and the PCA limits ({} operations given, {} \
             unlabelled, {} skipped)",
            healthy.len(),
            ops.len(),
            summary.unlabelled,
            summary.skipped.len()
        )));
    }
    let nbands = 2 * tools.signature.len();
    let hrows: Vec<HealthyRow<'_>> = healthy
        .iter()
        .map(|(k, _, e)| HealthyRow {
            profile_s: ops[*k].profile_s,
            params: e.params().to_array(),
            bands: items[*k].bands.as_deref(),
        })
        .collect();
    let config = &tools.config;
    Ok(Reference::fit(
        config.reference,
        config.min_setting_size,
        &hrows,
        nbands,
    ))
}

/// Stage 3: the relative offsets (Table 2) of every usable operation from its setting's
/// reference.
fn offsets<'a>(reference: &Reference, ops: &[Operation], good: &[Good<'a>]) -> Vec<Prepared<'a>> {
    good.iter()
        .map(|(k, l, e)| {
            let lk = reference.lookup(ops[*k].profile_s);
            (*k, *l, lk, reference.offsets(lk, &e.params().to_array()))
        })
        .collect()
}

/// Stage 4b: how the healthy parameters move with the ambient temperature, when the
/// healthy training operations carry `ambient_c`: the pooled within-door slope of the
/// log ratio `ln(1 + offset)` on `ambient_c` ([`fit_temperature`], one door is enough).
/// The reference and the PCA are not compensated: the rig's Table 7 stands as trained.
/// A training set with temperatures that cannot give a fit gets a note saying why.
fn fit_training_temperature(
    ops: &[Operation],
    prepared: &[Prepared<'_>],
    summary: &mut TrainingSummary,
) -> Option<TemperatureModel> {
    let mut doors: Vec<DoorSeries> = Vec::new();
    let mut with_t = 0usize;
    for (k, label, _, off) in prepared {
        if *label != NORMAL {
            continue;
        }
        let op = &ops[*k];
        with_t += usize::from(op.ambient_c.is_some());
        let z: [f64; 6] = std::array::from_fn(|j| off[j].ln_1p());
        let row = (op.ambient_c, z);
        match doors.iter_mut().find(|d| d.door_id == op.door_id) {
            Some(d) => d.rows.push(row),
            None => doors.push(DoorSeries {
                door_id: op.door_id.clone(),
                rows: vec![row],
            }),
        }
    }
    if with_t == 0 {
        return None;
    }
    let t = fit_temperature(&doors, 1);
    if t.is_none() {
        summary.notes.push(format!(
            "temperature: {with_t} healthy operation(s) carry ambient_c, too few (at least \
             {MIN_TEMPERATURE_OPERATIONS}) or without a spread of temperature within a door: \
             no temperature model"
        ));
    }
    t
}

/// Stage 4: PCA detection on the healthy offsets. When the cumulative-variance rule asks
/// for all six components (nearly uncorrelated offsets), five are kept so that SPE has
/// a residual subspace, and a note says so.
fn fit_pca(
    config: &TrainConfig,
    hoff: &[[f64; 6]],
    summary: &mut TrainingSummary,
) -> Result<PcaModel, DiagnoseError> {
    Ok(
        match config.pca.fit(hoff.as_flattened(), &OperationParams::NAMES) {
            Err(detect::DetectError::Components { message })
                if matches!(config.pca.components, detect::Components::Cpv(_)) =>
            {
                summary.notes.push(format!(
                    "PCA: {message}; {} kept instead (`fixed:5`)",
                    "5 components"
                ));
                let mut c = config.pca.clone();
                c.components = detect::Components::Fixed(OperationParams::NAMES.len() - 1);
                c.fit(hoff.as_flattened(), &OperationParams::NAMES)?
            }
            other => other?,
        },
    )
}

/// `normal`, then the fault classes with enough operations to train (a note for each
/// class left out).
fn trained_classes(config: &TrainConfig, summary: &mut TrainingSummary) -> Vec<String> {
    let mut classes = vec![NORMAL.to_string()];
    for (l, n) in &summary.classes {
        if l == NORMAL {
            continue;
        }
        if *n >= config.classifier.min_class_size {
            classes.push(l.clone());
        } else {
            summary.notes.push(format!(
                "class `{l}` has {n} usable operation(s), fewer than {}: not trained \
                 (its faults will be `unknown`)",
                config.classifier.min_class_size
            ));
        }
    }
    classes
}

/// Stage 4c: the directional test along each trained fault class's mean offsets, on the
/// PCA's healthy rows ([`DirectionalTest`]). Off at `directional_alpha = 0` and without
/// fault classes; a training set that cannot give one gets a note saying why.
fn fit_directional(
    config: &TrainConfig,
    healthy: &[[f64; 6]],
    prepared: &[Prepared],
    classes: &[String],
    summary: &mut TrainingSummary,
) -> Option<DirectionalTest> {
    if config.directional_alpha == 0.0 || classes.len() < 2 {
        return None;
    }
    let directions: Vec<(String, [f64; 6])> = classes
        .iter()
        .skip(1)
        .map(|c| {
            let rows: Vec<&[f64; 6]> = prepared.iter().filter(|p| p.1 == c).map(|p| &p.3).collect();
            let n = rows.len().max(1) as f64;
            let mean = std::array::from_fn(|j| rows.iter().map(|r| r[j]).sum::<f64>() / n);
            (c.clone(), mean)
        })
        .collect();
    match DirectionalTest::fit(healthy, &directions, config.directional_alpha) {
        Ok(t) => Some(t),
        Err(e) => {
            summary
                .notes
                .push(format!("{e}: not fitted (SPE and T² alone detect)"));
            None
        }
    }
}

/// Stage 5a: the signature classifier (offsets and residual order spectrum).
fn fit_signature(
    tools: &Tools,
    reference: &Reference,
    items: &[TrainItem],
    prepared: &[Prepared<'_>],
    trained: &dyn Fn(&str) -> bool,
    classes: &[String],
    summary: &mut TrainingSummary,
) -> Result<Option<SignatureClassifier>, DiagnoseError> {
    let config = &tools.config;
    let mut names: Vec<String> = Vec::new();
    if config.classifier.offsets {
        names.extend(OperationParams::NAMES.iter().map(|s| s.to_string()));
    }
    if config.classifier.signature {
        for suffix in ["c", "o"] {
            names.extend(
                tools
                    .signature
                    .band_names()
                    .into_iter()
                    .map(|n| format!("{n}_{suffix}")),
            );
        }
    }
    let feats: Vec<Option<Vec<f64>>> = prepared
        .iter()
        .map(|(k, _, lk, off)| {
            let mut out = Vec::new();
            features_into(
                config,
                reference,
                *lk,
                off,
                items[*k].bands.as_deref(),
                &mut out,
            )
            .then_some(out)
        })
        .collect();
    fn row<'f>(reference: &Reference, lk: Lookup, f: &'f Option<Vec<f64>>) -> Option<Row<'f>> {
        Some(Row {
            setting: reference.spread_index(lk),
            z: f.as_deref()?,
        })
    }
    let hr: Vec<Row<'_>> = prepared
        .iter()
        .zip(&feats)
        .filter(|(p, _)| p.1 == NORMAL)
        .filter_map(|(p, f)| row(reference, p.2, f))
        .collect();
    let fr: Vec<(&str, Row<'_>)> = prepared
        .iter()
        .zip(&feats)
        .filter(|(p, _)| trained(p.1))
        .filter_map(|(p, f)| Some((p.1, row(reference, p.2, f)?)))
        .collect();
    if classes.len() > 1 {
        Ok(Some(SignatureClassifier::fit(
            &config.classifier,
            names,
            &summary.settings,
            &hr,
            &fr,
        )?))
    } else {
        summary
            .notes
            .push("no fault class to train: every detected fault will be `unknown`".into());
        Ok(None)
    }
}

/// Stage 5b: the nearest-centroid baseline on the standardized offsets.
fn fit_centroid(
    config: &TrainConfig,
    hoff: &[[f64; 6]],
    prepared: &[Prepared<'_>],
    trained: &dyn Fn(&str) -> bool,
    classes: &[String],
) -> Result<Option<CentroidModel>, DiagnoseError> {
    if classes.len() <= 1 {
        return Ok(None);
    }
    let cf: Vec<(&str, [f64; 6])> = prepared
        .iter()
        .filter(|p| trained(p.1))
        .map(|p| (p.1, p.3))
        .collect();
    Ok(Some(CentroidModel::fit(
        hoff,
        &cf,
        config.classifier.min_class_size,
    )?))
}

/// The condition attributes of the paper's decision table (`A0…` opening stroke, `C0…`
/// closing stroke).
fn paper_attributes(pr: &PowerRate, strokes: PaperStrokes) -> Vec<String> {
    let d = pr.len();
    let open = (0..d).map(|b| format!("A{b}"));
    let close = (0..d).map(|b| format!("C{b}"));
    match strokes {
        PaperStrokes::Open => open.collect(),
        PaperStrokes::Close => close.collect(),
        PaperStrokes::Both => open.chain(close).collect(),
    }
}

/// Stage 5c: the paper's rough-set rules on the fault-only operations (Johnson's greedy
/// reduct when the exact reducts are too many).
fn fit_paper(
    tools: &Tools,
    items: &[TrainItem],
    prepared: &[Prepared<'_>],
    trained: &dyn Fn(&str) -> bool,
    classes: &[String],
    summary: &mut TrainingSummary,
) -> Result<Option<PaperModel>, DiagnoseError> {
    let config = &tools.config;
    let pr: Vec<(&str, &Vec<f64>)> = prepared
        .iter()
        .filter(|p| trained(p.1))
        .filter_map(|p| Some((p.1, items[p.0].paper.as_ref()?)))
        .collect();
    if classes.len() <= 1 || pr.is_empty() {
        return Ok(None);
    }
    let attrs = paper_attributes(&tools.power_rate, config.paper.strokes);
    let rows: Vec<Vec<f64>> = pr.iter().map(|(_, r)| (*r).clone()).collect();
    let labs: Vec<String> = pr.iter().map(|(l, _)| l.to_string()).collect();
    let mut greedy = false;
    let id = match config.paper.identifier.fit(&attrs, &rows, &labs) {
        Ok(id) => id,
        Err(identify::IdentifyError::TooLarge { .. }) => {
            greedy = true;
            let mut c = config.paper.identifier.clone();
            c.roughset.reducts = identify::ReductChoice::Greedy;
            summary
                .notes
                .push("paper: too many exact reducts; Johnson's greedy reduct used".into());
            c.fit(&attrs, &rows, &labs)?
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Some(PaperModel {
        attributes: attrs,
        strokes: config.paper.strokes,
        identifier: id,
        operations: rows.len(),
        greedy_fallback: greedy,
    }))
}
