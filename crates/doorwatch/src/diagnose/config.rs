//! Training settings of the diagnosis model ([`TrainConfig`]) and their option types.

use super::DiagnoseError;
use crate::detect::{AlarmRule, PcaConfig};
use crate::estimate::EstimateConfig;
use crate::identify::{IdentifierConfig, PowerRateConfig};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

fn cfg_err(field: &str, message: impl Into<String>) -> DiagnoseError {
    DiagnoseError::Config {
        field: field.into(),
        message: message.into(),
    }
}

/// The fault-identification methods a [`DoorModel`](super::DoorModel) carries. Every
/// trained model holds all of them, so that `doorwatch evaluate` can report them side
/// by side; [`TrainConfig::method`] picks the one that fills
/// [`Diagnosis::class`](super::Diagnosis::class).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize, Default,
)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The best measured method (the default): the six parameter offsets plus the
    /// order spectrum of the torque residual (friction ripple per stroke length), each
    /// fault class a ray from the healthy state with a severity-scaled scatter, and a
    /// rejection test that answers `unknown` for a fault no class explains. See
    /// [`super::classifier`].
    #[default]
    Signature,
    /// The paper's method: power-change-rate angle features (eq. 18) of the opening
    /// stroke ([`PaperStrokes`]), dynamic hierarchical clustering, rough-set rules
    /// trained on the fault-only operations; `unknown` when no rule matches.
    Paper,
    /// A plain baseline: the nearest fault-class centroid of the standardized parameter
    /// offsets (no signature, no rejection). Kept for comparison.
    Centroid,
}

impl Method {
    /// Every method, the default first.
    pub const ALL: [Method; 3] = [Method::Signature, Method::Paper, Method::Centroid];

    /// The method's name as written in configs, on the command line and in results.
    pub fn as_str(self) -> &'static str {
        match self {
            Method::Signature => "signature",
            Method::Paper => "paper",
            Method::Centroid => "centroid",
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim() {
            "signature" | "best" => Ok(Method::Signature),
            "paper" => Ok(Method::Paper),
            "centroid" => Ok(Method::Centroid),
            other => Err(format!(
                "expected `best` (= `signature`), `signature`, `paper` or `centroid`, found `{other}`"
            )),
        }
    }
}

/// Which strokes feed the paper's power-rate features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PaperStrokes {
    /// The opening stroke only (the paper's Table 5: "opening procedure"). Default.
    #[default]
    Open,
    /// The closing stroke only.
    Close,
    /// Both: attributes `A0…` of the opening stroke then `C0…` of the closing stroke.
    /// Measured more accurate than the opening stroke alone (`bench/pipeline/sweep.sh`:
    /// smallest Table 7 cell 88 % vs 64 % on the independent simulator), but its 20
    /// attributes have so many reducts that the model holds ~18 000 rules (a 17 MB
    /// file instead of 0.2 MB), so it is the option, not the default.
    Both,
}

/// Settings of the paper's identification method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PaperConfig {
    /// Power-rate angle features (discrete degree D = 10, the paper's best). The torque
    /// constant is set from the estimation's `torque_constant`.
    pub features: PowerRateConfig,
    /// Discretization (hierarchical Ward, 3 levels) and rough-set rules (all reducts,
    /// reduct-projection rules).
    pub identifier: IdentifierConfig,
    /// Which strokes. Default `open` (the paper).
    pub strokes: PaperStrokes,
}

impl Default for PaperConfig {
    fn default() -> Self {
        Self {
            features: PowerRateConfig::default(),
            identifier: IdentifierConfig::default(),
            strokes: PaperStrokes::Open,
        }
    }
}

/// Settings of the residual order spectrum (the signature features).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SignatureConfig {
    /// Number of uniform angle bins the residual is averaged into before the FFT; a
    /// power of two, 64 … 4096. Default 256 (Nyquist 128 cycles per estimation window,
    /// above the LIF's pass band).
    pub bins: usize,
    /// Lowest band edge, cycles per stroke. Default 2.
    pub min_order: f64,
    /// Highest band edge, cycles per stroke. Default 64.
    pub max_order: f64,
    /// Number of log-spaced bands between them, per stroke. Default 10 (half octaves).
    pub bands: usize,
    /// The residual is computed on block means of the samples spanning about this
    /// period, s (0: on every sample). Default 0.001: the LIF's pass band ends near
    /// 15 Hz, so finer samples add cost, not information (at 256 µs this makes the
    /// features 4× cheaper).
    pub resample_s: f64,
}

impl Default for SignatureConfig {
    fn default() -> Self {
        Self {
            bins: 256,
            min_order: 2.0,
            max_order: 64.0,
            bands: 10,
            resample_s: 0.001,
        }
    }
}

impl SignatureConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), DiagnoseError> {
        if !(self.bins.is_power_of_two() && (64..=4096).contains(&self.bins)) {
            return Err(cfg_err(
                "signature.bins",
                format!("{} must be a power of two in 64 … 4096", self.bins),
            ));
        }
        if !(self.min_order.is_finite() && self.min_order > 0.0) {
            return Err(cfg_err(
                "signature.min_order",
                format!(
                    "{} must be a positive number of cycles per stroke",
                    self.min_order
                ),
            ));
        }
        if !(self.max_order.is_finite() && self.max_order > self.min_order) {
            return Err(cfg_err(
                "signature.max_order",
                format!(
                    "{} must be a number above min_order = {}",
                    self.max_order, self.min_order
                ),
            ));
        }
        if self.max_order > self.bins as f64 / 2.0 {
            return Err(cfg_err(
                "signature.max_order",
                format!(
                    "{} is above the Nyquist order of {} bins ({})",
                    self.max_order,
                    self.bins,
                    self.bins / 2
                ),
            ));
        }
        if !(self.resample_s.is_finite() && (0.0..=0.01).contains(&self.resample_s)) {
            return Err(cfg_err(
                "signature.resample_s",
                format!("{} must be in [0, 0.01] s", self.resample_s),
            ));
        }
        if !(1..=32).contains(&self.bands) {
            return Err(cfg_err(
                "signature.bands",
                format!("{} must be between 1 and 32", self.bands),
            ));
        }
        Ok(())
    }
}

/// Settings of the `signature` classifier (see [`super::classifier`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClassifierConfig {
    /// Use the six parameter offsets as features. Default true.
    pub offsets: bool,
    /// Use the residual order-spectrum bands as features. Default true.
    pub signature: bool,
    /// Shrinkage of the healthy correlation matrix towards the identity, in [0, 1).
    /// Default 0.2.
    pub healthy_shrinkage: f64,
    /// Pseudo-count of the per-setting healthy spread: a setting with `n` healthy
    /// operations uses `exp(w ln s_setting + (1 − w) ln s_pooled)`, `w = n/(n + n0)`.
    /// Default 10.
    pub setting_pseudo_count: f64,
    /// Shrinkage of each class's scatter covariance towards its diagonal, in [0, 1].
    /// Default 0.5.
    pub class_shrinkage: f64,
    /// Factor on the class scatter covariance of the residual band features (a margin
    /// for the variability the few labelled operations do not show: 4 doubles its
    /// standard deviations). Default 8. With `loo_inflation`, the largest factor a class
    /// may get.
    pub class_inflation: f64,
    /// Factor on the class scatter of the six offsets (the cross terms with the bands
    /// take the geometric mean of the two factors). Default 2. The offsets are six
    /// precisely estimated numbers whose class scatter the labelled operations show
    /// well; the bands' scatter at 50–100 % severity says little about their scatter at
    /// other severities and encoders (measured on 2 × 20 physics variants,
    /// docs/generalise.md). Models of format version 4 and older used `class_inflation`
    /// for both.
    pub offset_inflation: f64,
    /// Calibrate each class's factor by leave-one-out instead of using `class_inflation`
    /// for all: the smallest factor in `[1, class_inflation]` at which every labelled
    /// operation of the class, held out of the class's fit, passes the rejection test,
    /// times `loo_margin`. Default false.
    pub loo_inflation: bool,
    /// Margin on the leave-one-out factor (≥ 1). Default 1.5.
    pub loo_margin: f64,
    /// Confidence level of the rejection test: a detected fault is `unknown` when its
    /// distance to the best class exceeds the χ²(p) quantile at this level (p = number
    /// of features). Default 0.999.
    pub reject_confidence: f64,
    /// Fewest labelled operations a fault class needs. Default 3.
    pub min_class_size: usize,
}

impl Default for ClassifierConfig {
    fn default() -> Self {
        Self {
            offsets: true,
            signature: true,
            healthy_shrinkage: 0.2,
            setting_pseudo_count: 10.0,
            class_shrinkage: 0.5,
            class_inflation: 8.0,
            offset_inflation: 2.0,
            loo_inflation: false,
            loo_margin: 1.5,
            reject_confidence: 0.999,
            min_class_size: 3,
        }
    }
}

impl ClassifierConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), DiagnoseError> {
        if !self.offsets && !self.signature {
            return Err(cfg_err(
                "classifier",
                "at least one of `offsets` and `signature` must be true",
            ));
        }
        if !(0.0..1.0).contains(&self.healthy_shrinkage) {
            return Err(cfg_err(
                "classifier.healthy_shrinkage",
                format!("{} is outside [0, 1)", self.healthy_shrinkage),
            ));
        }
        if !(self.setting_pseudo_count.is_finite() && self.setting_pseudo_count >= 0.0) {
            return Err(cfg_err(
                "classifier.setting_pseudo_count",
                format!("{} must be a number ≥ 0", self.setting_pseudo_count),
            ));
        }
        if !(0.0..=1.0).contains(&self.class_shrinkage) {
            return Err(cfg_err(
                "classifier.class_shrinkage",
                format!("{} is outside [0, 1]", self.class_shrinkage),
            ));
        }
        if !(self.class_inflation.is_finite() && self.class_inflation > 0.0) {
            return Err(cfg_err(
                "classifier.class_inflation",
                format!("{} must be a positive number", self.class_inflation),
            ));
        }
        if !(self.offset_inflation.is_finite() && self.offset_inflation > 0.0) {
            return Err(cfg_err(
                "classifier.offset_inflation",
                format!("{} must be a positive number", self.offset_inflation),
            ));
        }
        if !(self.loo_margin.is_finite() && self.loo_margin >= 1.0) {
            return Err(cfg_err(
                "classifier.loo_margin",
                format!("{} must be a number ≥ 1", self.loo_margin),
            ));
        }
        if !(self.reject_confidence > 0.5 && self.reject_confidence < 1.0) {
            return Err(cfg_err(
                "classifier.reject_confidence",
                format!("{} is outside (0.5, 1)", self.reject_confidence),
            ));
        }
        if self.min_class_size < 2 {
            return Err(cfg_err(
                "classifier.min_class_size",
                format!("{}; at least 2 operations are needed", self.min_class_size),
            ));
        }
        Ok(())
    }
}

/// How the healthy reference depends on the open/close time setting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ReferenceMode {
    /// One reference per trained setting (default): the estimated parameters of a
    /// healthy door change with the speed profile (unmodelled friction and encoder
    /// effects differ), by up to 8 % in α between 2.5 s and 4 s on the independent
    /// simulator. A setting not seen in training is interpolated linearly between the
    /// neighbouring trained settings (the nearest outside their range), and the
    /// diagnosis says so in `reason`.
    #[default]
    PerSetting,
    /// One reference for every setting (all healthy operations pooled).
    Pooled,
}

/// Settings of `doorwatch train` / [`TrainConfig::fit`]. Every
/// field has a documented default; [`TrainConfig::check`] validates them once.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `estimate` | [`EstimateConfig::default`] | stage 1 (the torque constant comes from the CLI or `dataset.toml`) |
/// | `reference` | `per-setting` | healthy reference per open/close setting ([`ReferenceMode`]) |
/// | `min_setting_size` | 5 | fewest healthy operations a setting needs for its own reference (fewer: pooled) |
/// | `held_out_reference` | true | the PCA's training offsets from a reference without the operation itself |
/// | `pca` | `cpv:0.9`, α = 0.999, `spe-or-t2`, `spe_cv` | stage 2 on the six offsets |
/// | `directional_alpha` | 1e-4 | false-alarm rate of the directional test along the trained fault directions (0: off) |
/// | `method` | `signature` | the method that fills `class` ([`Method`]) |
/// | `classifier` | see [`ClassifierConfig`] | the `signature` method |
/// | `signature` | 10 half-octave bands, 2–64 cycles/stroke | the residual order spectrum |
/// | `paper` | D = 10, 3 Ward levels, all reducts, opening stroke | the `paper` method |
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Parameter estimation.
    pub estimate: EstimateConfig,
    /// Healthy reference per setting or pooled.
    pub reference: ReferenceMode,
    /// Fewest healthy operations of a setting for a reference of its own. Default 5.
    pub min_setting_size: usize,
    /// Train the PCA on the healthy operations' offsets from their setting's reference
    /// with the operation itself left out ([`super::reference::Reference::held_out_offsets`]), so that the
    /// training rows scatter as a new operation's do (in sample, with ≈ 25 operations per
    /// setting, they scatter ≈ 8 % less in variance). Default true; models of format
    /// version 3 and older were trained without it.
    pub held_out_reference: bool,
    /// PCA detection on the six offsets. Default: `cpv:0.9`, α = 0.999 (measured: false
    /// alarms ≤ 1 % on both simulators, where α = 0.99 with `spe-or-t2` gave 1.5–7 %),
    /// rule `spe-or-t2` (eq. 17), `spe_cv` on (the SPE limit scaled by the training rows'
    /// leave-one-out SPE: on 20 physics variants of the independent simulator the worst
    /// false-alarm rate 1.5 → 1.0 %, docs/generalise.md). A `[pca]` table that sets some keys keeps these
    /// defaults for the others (not [`PcaConfig::default`]'s α = 0.99).
    #[serde(deserialize_with = "pca_with_train_defaults")]
    pub pca: PcaConfig,
    /// Family-wise false-alarm rate of the directional test beside the PCA
    /// ([`super::directional`]): a one-sided matched test of the offsets along each trained
    /// fault class's mean direction. Default 1e-4; 0 turns it off (models of format
    /// version 4 and older were trained without it).
    pub directional_alpha: f64,
    /// The method whose answer is the diagnosis' `class`. Default `signature`.
    pub method: Method,
    /// The `signature` classifier.
    pub classifier: ClassifierConfig,
    /// The residual order spectrum.
    pub signature: SignatureConfig,
    /// The paper's method.
    pub paper: PaperConfig,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            estimate: EstimateConfig::default(),
            reference: ReferenceMode::PerSetting,
            min_setting_size: 5,
            held_out_reference: true,
            pca: PcaConfig {
                alpha: 0.999,
                spe_cv: true,
                rule: AlarmRule::SpeOrT2,
                ..PcaConfig::default()
            },
            directional_alpha: 1e-4,
            method: Method::Signature,
            classifier: ClassifierConfig::default(),
            signature: SignatureConfig::default(),
            paper: PaperConfig::default(),
        }
    }
}

/// Reads a `[pca]` table over the training defaults of [`TrainConfig::default`]: the keys
/// given replace those of the default, the others keep it (serde's own default for a
/// partial table would be [`PcaConfig::default`], whose α is 0.99).
fn pca_with_train_defaults<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PcaConfig, D::Error> {
    use serde::de::Error;
    let serde_json::Value::Object(given) = serde_json::Value::deserialize(d)? else {
        return Err(D::Error::custom("`pca` must be a table of PCA settings"));
    };
    let mut base = serde_json::to_value(TrainConfig::default().pca).map_err(D::Error::custom)?;
    if let serde_json::Value::Object(b) = &mut base {
        b.extend(given);
    }
    serde_json::from_value(base).map_err(|e| D::Error::custom(format!("pca: {e}")))
}

impl TrainConfig {
    /// Validates every setting; the error names the field.
    pub fn check(&self) -> Result<(), DiagnoseError> {
        self.estimate
            .check()
            .map_err(|e| cfg_err("estimate", e.to_string()))?;
        self.pca
            .check()
            .map_err(|e| cfg_err("pca", e.to_string()))?;
        self.classifier.check()?;
        self.signature.check()?;
        self.paper
            .features
            .check()
            .map_err(|e| cfg_err("paper.features", e.to_string()))?;
        self.paper
            .identifier
            .check()
            .map_err(|e| cfg_err("paper.identifier", e.to_string()))?;
        if !(self.directional_alpha == 0.0
            || (self.directional_alpha > 0.0 && self.directional_alpha < 0.5))
        {
            return Err(cfg_err(
                "directional_alpha",
                format!(
                    "{} is not 0 (off) or a false-alarm rate in (0, 0.5)",
                    self.directional_alpha
                ),
            ));
        }
        if self.min_setting_size < 2 {
            return Err(cfg_err(
                "min_setting_size",
                format!(
                    "{}; at least 2 operations are needed",
                    self.min_setting_size
                ),
            ));
        }
        Ok(())
    }

    /// Reads settings from TOML (every key optional, unknown keys rejected) and checks
    /// them.
    pub fn from_toml(text: &str) -> Result<Self, DiagnoseError> {
        let c: Self = toml::from_str(text).map_err(|e| DiagnoseError::Config {
            field: "(file)".into(),
            message: e.to_string().trim_end().to_string(),
        })?;
        c.check()?;
        Ok(c)
    }

    /// The settings as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_check_and_round_trip() {
        let c = TrainConfig::default();
        c.check().unwrap();
        assert_eq!(TrainConfig::from_toml(&c.to_toml()).unwrap(), c);
        let j: TrainConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(j, c);
        assert!(TrainConfig::from_toml("methd = \"paper\"").is_err());
        let p =
            TrainConfig::from_toml("method = \"paper\"\n[classifier]\nsignature = false").unwrap();
        assert_eq!(p.method, Method::Paper);
        assert!(!p.classifier.signature);
    }

    #[test]
    fn bad_values_name_the_field() {
        type Set = Box<dyn Fn(&mut TrainConfig)>;
        let cases: Vec<(&str, Set)> = vec![
            ("estimate", Box::new(|c| c.estimate.torque_constant = -1.0)),
            ("pca", Box::new(|c| c.pca.alpha = 1.5)),
            (
                "classifier",
                Box::new(|c| {
                    c.classifier.offsets = false;
                    c.classifier.signature = false;
                }),
            ),
            (
                "classifier.class_inflation",
                Box::new(|c| c.classifier.class_inflation = 0.0),
            ),
            (
                "classifier.offset_inflation",
                Box::new(|c| c.classifier.offset_inflation = f64::NAN),
            ),
            (
                "classifier.reject_confidence",
                Box::new(|c| c.classifier.reject_confidence = 1.0),
            ),
            ("signature.bins", Box::new(|c| c.signature.bins = 100)),
            (
                "signature.max_order",
                Box::new(|c| c.signature.max_order = 1.0),
            ),
            ("signature.bands", Box::new(|c| c.signature.bands = 0)),
            (
                "paper.features",
                Box::new(|c| c.paper.features.discrete_degree = 0),
            ),
            ("min_setting_size", Box::new(|c| c.min_setting_size = 1)),
            ("directional_alpha", Box::new(|c| c.directional_alpha = 0.5)),
            (
                "directional_alpha",
                Box::new(|c| c.directional_alpha = -1e-4),
            ),
            (
                "directional_alpha",
                Box::new(|c| c.directional_alpha = f64::NAN),
            ),
        ];
        for (field, set) in cases {
            let mut c = TrainConfig::default();
            set(&mut c);
            match c.check() {
                Err(DiagnoseError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: expected a Config error, got {other:?}"),
            }
        }
    }

    #[test]
    fn a_partial_pca_table_keeps_the_training_defaults() {
        let c = TrainConfig::from_toml("[pca]\nrule = \"phi\"").unwrap();
        assert_eq!(c.pca.rule, AlarmRule::Phi);
        assert_eq!(c.pca.alpha, TrainConfig::default().pca.alpha);
        assert_eq!(c.pca.alpha, 0.999);
        let c = TrainConfig::from_toml("[pca]\nalpha = 0.99").unwrap();
        assert_eq!(c.pca.rule, AlarmRule::SpeOrT2);
        assert_eq!(c.pca.alpha, 0.99);
        let e = TrainConfig::from_toml("[pca]\nalhpa = 0.99").unwrap_err();
        assert!(e.to_string().contains("alhpa"), "{e}");
        assert!(TrainConfig::from_toml("pca = 3").is_err());
    }

    #[test]
    fn method_names() {
        for m in Method::ALL {
            assert_eq!(m.as_str().parse::<Method>(), Ok(m));
        }
        assert_eq!("best".parse::<Method>(), Ok(Method::Signature));
        assert!("nearest".parse::<Method>().is_err());
    }
}
