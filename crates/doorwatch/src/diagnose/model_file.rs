//! The door-model file: its format and versions, the checks a file passes on load
//! ([`DoorModel::load`]), what a file of an older version gets for the settings it
//! lacks, and [`DoorModel::save`].

use super::calibration::{FleetCalibration, TemperatureModel};
use super::centroid::CentroidModel;
use super::classifier::SignatureClassifier;
use super::config::TrainConfig;
use super::directional::DirectionalTest;
use super::model::{DoorModel, NORMAL, PaperModel, TrainingSummary};
use super::reference::Reference;
use super::signature::Signature;
use super::{DiagnoseError, OperationParams};
use crate::dataset::write_replacing;
use crate::detect::PcaModel;
use crate::estimate::Estimator;
use crate::identify::PowerRate;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` field of a door-model file.
pub const FORMAT: &str = "doorwatch-door-model";
/// The model-file version this build writes. Version 2 added the optional fleet
/// calibration, version 3 the optional temperature model of the training set, version 4
/// the held-out training settings `held_out_reference` and `pca.spe_cv` (on by default),
/// version 5 the directional test (`directional_alpha`, `directional`) and the offsets'
/// own class-scatter factor (`classifier.offset_inflation`); older files are read as
/// they are, the settings they lack as they were trained (off; the offsets' factor the
/// bands' one).
pub const FORMAT_VERSION: u32 = 5;
/// The first model-file version whose configuration has `held_out_reference` and
/// `pca.spe_cv`.
const HELD_OUT_VERSION: u64 = 4;
/// The first model-file version with the directional test.
const DIRECTIONAL_VERSION: u64 = 5;
/// The oldest model-file version this build reads.
pub const OLDEST_FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct ModelFile {
    pub(super) format: String,
    pub(super) format_version: u32,
    pub(super) created_by: String,
    pub(super) config: TrainConfig,
    /// `normal` then the trained fault classes.
    pub(super) classes: Vec<String>,
    pub(super) reference: Reference,
    pub(super) pca: PcaModel,
    pub(super) signature: Option<SignatureClassifier>,
    pub(super) centroid: Option<CentroidModel>,
    pub(super) paper: Option<PaperModel>,
    pub(super) training: TrainingSummary,
    /// Fleet calibration (format version 2): temperature, between- and within-door
    /// spreads (`doorwatch calibrate`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) calibration: Option<FleetCalibration>,
    /// How the parameters move with the ambient temperature, fitted by `doorwatch
    /// train` on healthy training operations with `ambient_c` (format version 3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) temperature: Option<TemperatureModel>,
    /// The directional test beside the PCA (format version 5; absent when off or when
    /// the training set had no fault class).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(super) directional: Option<DirectionalTest>,
}

impl DoorModel {
    pub(super) fn from_file(file: ModelFile, path: Option<&Path>) -> Result<Self, DiagnoseError> {
        let bad = |message: String| DiagnoseError::Model {
            path: path.map(Path::to_path_buf),
            message,
        };
        file.config
            .check()
            .map_err(|e| bad(format!("its settings are invalid: {e}")))?;
        let estimator = Estimator::new(file.config.estimate.clone())?;
        let signature = Signature::new(file.config.signature.clone())?;
        let power_rate = PowerRate::new(file.config.paper.features.clone())?;
        if file.pca.input_variables() != OperationParams::NAMES {
            return Err(bad(format!(
                "its PCA model monitors {:?}, expected the six offsets {:?}",
                file.pca.input_variables(),
                OperationParams::NAMES
            )));
        }
        if file.classes.first().map(String::as_str) != Some(NORMAL) {
            return Err(bad("its class list does not start with `normal`".into()));
        }
        let nbands = 2 * signature.len();
        for r in file
            .reference
            .settings
            .iter()
            .chain(std::iter::once(&file.reference.pooled))
        {
            if r.band_power.len() != nbands || r.params.iter().any(|v| !(v.is_finite() && *v > 0.0))
            {
                return Err(bad(
                    "its healthy reference does not match its settings (band count or \
                     non-positive parameters)"
                        .into(),
                ));
            }
        }
        if let Some(c) = &file.signature {
            let want = 6 * usize::from(file.config.classifier.offsets)
                + nbands * usize::from(file.config.classifier.signature);
            if c.features().len() != want {
                return Err(bad(format!(
                    "its classifier has {} features, its settings imply {want}",
                    c.features().len()
                )));
            }
            if c.spreads().len() != file.reference.settings.len() {
                return Err(bad(
                    "its classifier and its reference disagree on the trained settings".into(),
                ));
            }
        }
        if let Some(t) = &file.directional {
            t.check().map_err(bad)?;
            if let Some(d) = t
                .directions
                .iter()
                .find(|d| !file.classes.iter().skip(1).any(|c| *c == d.class))
            {
                return Err(bad(format!(
                    "its directional test names `{}`, which is not a trained class",
                    d.class
                )));
            }
        }
        Ok(Self {
            file,
            estimator,
            signature,
            power_rate,
        })
    }

    /// Reads a model from its JSON text. A file of another format or format version is
    /// refused with a message that says what to do.
    pub fn from_json(text: &str) -> Result<Self, DiagnoseError> {
        Self::from_json_at(text, None)
    }

    fn from_json_at(text: &str, path: Option<&Path>) -> Result<Self, DiagnoseError> {
        let bad = |message: String| DiagnoseError::Model {
            path: path.map(Path::to_path_buf),
            message,
        };
        let mut value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
            bad(format!(
                "not a JSON document (line {}, column {}: {e})",
                e.line(),
                e.column()
            ))
        })?;
        match value.get("format").and_then(|f| f.as_str()) {
            Some(FORMAT) => {}
            Some(other) => {
                return Err(bad(format!(
                    "is a `{other}` file, not a doorwatch door model (`{FORMAT}`); make one \
                     with `doorwatch train DATASET --out MODEL.json`"
                )));
            }
            None => {
                return Err(bad(
                    "has no `format` field: not a doorwatch door model; make one \
                     with `doorwatch train DATASET --out MODEL.json`"
                        .to_string(),
                ));
            }
        }
        let version = match value.get("format_version").and_then(|v| v.as_u64()) {
            Some(v)
                if (u64::from(OLDEST_FORMAT_VERSION)..=u64::from(FORMAT_VERSION)).contains(&v) =>
            {
                v
            }
            Some(v) => {
                return Err(bad(format!(
                    "door-model format version {v}, but this doorwatch ({}) reads versions \
                     {OLDEST_FORMAT_VERSION} to {FORMAT_VERSION} only; retrain the model with this version \
                     (`doorwatch train`){}",
                    env!("CARGO_PKG_VERSION"),
                    value
                        .get("created_by")
                        .and_then(|c| c.as_str())
                        .map(|c| format!(" — the file was written by {c}"))
                        .unwrap_or_default()
                )));
            }
            None => return Err(bad("has no valid `format_version` field".into())),
        };
        older_settings_off(&mut value, version);
        let file: ModelFile = serde_path_to_error::deserialize(value).map_err(|e| {
            bad(format!(
                "field `{}`: {}",
                e.path(),
                e.inner().to_string().trim_end()
            ))
        })?;
        Self::from_file(file, path)
    }

    /// Loads a model file written by [`DoorModel::save`] / `doorwatch train`.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, DiagnoseError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|error| DiagnoseError::Io {
            path: path.to_path_buf(),
            error,
        })?;
        Self::from_json_at(&text, Some(path))
    }

    /// The model as pretty-printed JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.file).unwrap_or_default()
    }

    /// Writes the model to `path` (through a temporary file renamed into place).
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), DiagnoseError> {
        let path = path.as_ref();
        write_replacing(path, (self.to_json() + "\n").as_bytes()).map_err(|error| {
            DiagnoseError::Io {
                path: path.to_path_buf(),
                error,
            }
        })
    }
}

/// A model file older than [`HELD_OUT_VERSION`] was trained without the held-out
/// settings, one older than [`DIRECTIONAL_VERSION`] without the directional test: they
/// are set off (today's defaults are on), so that the model diagnoses as it did and what
/// its configuration refits later (a fleet calibration) is fitted as it was.
fn older_settings_off(value: &mut serde_json::Value, version: u64) {
    let Some(config) = value.get_mut("config").and_then(|c| c.as_object_mut()) else {
        return;
    };
    if version < DIRECTIONAL_VERSION {
        config
            .entry("directional_alpha")
            .or_insert(serde_json::Value::from(0.0));
        // One factor on the whole class scatter then: the offsets took the bands' one.
        if let Some(c) = config.get_mut("classifier").and_then(|c| c.as_object_mut()) {
            let k = c
                .get("class_inflation")
                .cloned()
                .unwrap_or(serde_json::Value::from(4.0));
            c.entry("offset_inflation").or_insert(k);
        }
    }
    if version < HELD_OUT_VERSION {
        config
            .entry("held_out_reference")
            .or_insert(serde_json::Value::Bool(false));
        if let Some(pca) = config.get_mut("pca").and_then(|p| p.as_object_mut()) {
            pca.entry("spe_cv")
                .or_insert(serde_json::Value::Bool(false));
        }
    }
}
