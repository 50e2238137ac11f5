use super::EstimateError;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Which part of a stroke the regression uses.
///
/// Serialised (TOML, JSON, CLI) as `"whole"`, `"paper"` or `"A..B"` (seconds after the
/// stroke's first sample, e.g. `"0.8..2.2"`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Window {
    /// The moving part of the stroke (default): every run of samples where the door moves
    /// in the stroke's net direction faster than
    /// [`EstimateConfig::motion_threshold`] × the stroke's peak speed and lies
    /// [`EstimateConfig::end_zone`] × travel away from both ends of the travel, less
    /// [`EstimateConfig::speed_span_s`]/2 at each end of a run. This excludes standstill,
    /// the breakaway (static friction, Stribeck region), the end stops, locks and seals
    /// and any rebound; a LIF row is used only if its whole support (`2L + 1` samples)
    /// lies inside one run.
    #[default]
    Whole,
    /// The paper's steady-speed window, 0.8–2.2 s after the first sample, as printed.
    /// At constant speed the regressors are collinear (see `NOTES.md`): expect
    /// `identifiable = false`.
    Paper,
    /// Rows whose whole LIF support lies in `[start_s, end_s]`, seconds after the first
    /// sample.
    Range {
        /// Start, s.
        start_s: f64,
        /// End, s.
        end_s: f64,
    },
}

impl Window {
    /// The paper's window, s.
    pub const PAPER: (f64, f64) = (0.8, 2.2);

    /// The time interval of a time-based window, `None` for [`Window::Whole`].
    pub fn interval(&self) -> Option<(f64, f64)> {
        match *self {
            Window::Whole => None,
            Window::Paper => Some(Self::PAPER),
            Window::Range { start_s, end_s } => Some((start_s, end_s)),
        }
    }
}

impl fmt::Display for Window {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Window::Whole => f.write_str("whole"),
            Window::Paper => f.write_str("paper"),
            Window::Range { start_s, end_s } => write!(f, "{start_s}..{end_s}"),
        }
    }
}

impl FromStr for Window {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let t = s.trim();
        match t {
            "whole" => return Ok(Window::Whole),
            "paper" => return Ok(Window::Paper),
            _ => {}
        }
        let Some((a, b)) = t.split_once("..") else {
            return Err(format!(
                "expected `whole`, `paper` or `A..B` (seconds, e.g. `0.8..2.2`), found `{s}`"
            ));
        };
        let parse = |x: &str, what: &str| {
            x.trim().parse::<f64>().map_err(|_| {
                format!("window `{s}`: the {what} `{x}` is not a number (expected `A..B` seconds)")
            })
        };
        let (start_s, end_s) = (parse(a, "start")?, parse(b, "end")?);
        if !(start_s.is_finite() && end_s.is_finite() && start_s >= 0.0 && end_s > start_s) {
            return Err(format!(
                "window `{s}`: expected 0 ≤ A < B (seconds after the stroke's first sample)"
            ));
        }
        Ok(Window::Range { start_s, end_s })
    }
}

impl TryFrom<String> for Window {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Window> for String {
    fn from(w: Window) -> String {
        w.to_string()
    }
}

/// The solver of the LIF regression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// Batch least squares on the column-scaled normal equations (3×3 Cholesky).
    Ls,
    /// Recursive least squares with forgetting factor [`EstimateConfig::forgetting`]
    /// (the paper's solver); `λ = 1` gives the batch least-squares answer.
    Rls,
    /// Instrumental variables: the instruments are the LIF outputs of a smoothed angle
    /// (a noise-free stand-in for the reference trajectory), which removes the bias that
    /// closed-loop control puts into least squares at short LIF windows. With a coarse
    /// encoder the smoothed angle still carries the quantization noise that is in `Γ2 θ`
    /// (weak instruments) and `ls` is better; measured in `docs/estimation.md`.
    Iv,
}

impl Solver {
    /// `"ls"`, `"rls"` or `"iv"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Solver::Ls => "ls",
            Solver::Rls => "rls",
            Solver::Iv => "iv",
        }
    }
}

impl fmt::Display for Solver {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Solver {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "ls" => Ok(Solver::Ls),
            "rls" => Ok(Solver::Rls),
            "iv" => Ok(Solver::Iv),
            other => Err(format!("expected `ls`, `rls` or `iv`, found `{other}`")),
        }
    }
}

/// Settings of the parameter estimation. Every field has a documented default
/// (`EstimateConfig::default()`); validate once with [`EstimateConfig::check`]
/// ([`super::Estimator::new`] does).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EstimateConfig {
    /// Torque constant `Kt`, N m/A, referred to the shaft whose angle is recorded.
    /// Default 1.0: J, α, β are then per unit torque constant (relative offsets are
    /// unaffected).
    pub torque_constant: f64,
    /// The part of the stroke to use. Default [`Window::Whole`].
    pub window: Window,
    /// LIF window `L`, samples. Default `None`: `L = round(lif_span_s / Ts)` (at least 2).
    pub lif_window: Option<usize>,
    /// LIF window span used when `lif_window` is `None`, s. Default
    /// [`EstimateConfig::DEFAULT_LIF_SPAN_S`].
    pub lif_span_s: f64,
    /// Solver. Default [`Solver::Ls`].
    pub solver: Solver,
    /// RLS forgetting factor `λ` per row, in (0, 1]. Default 1 (no forgetting: within a
    /// stroke, forgetting only weights the estimate towards the end of the stroke).
    pub forgetting: f64,
    /// Motion threshold of the `whole` window, as a fraction of the stroke's peak speed,
    /// in (0, 1). Default 0.1.
    pub motion_threshold: f64,
    /// End zones of the `whole` window, as a fraction of the stroke's net travel, in
    /// [0, 0.5): the first and last `end_zone × travel` are left out, where door hardware
    /// outside the model acts (locks, seals, the end-stop buffers). Default 0.03.
    pub end_zone: f64,
    /// Span of the centred difference that estimates the speed for the `whole` window, s.
    /// Default 0.01 (at least 2 samples).
    pub speed_span_s: f64,
    /// Span of the centred moving average that smooths the angle for the instruments of
    /// the `iv` solver, as a multiple of the LIF window `L`. Default 1 (`L + 1` samples).
    pub iv_smoothing: f64,
    /// Bound on the condition number of the column-scaled normal matrix above which a
    /// stroke is reported `identifiable = false`. Default 1e4 (see the module docs: the
    /// whole-stroke windows of two independent simulators stay below 2.1e3, constant-speed
    /// windows lie above 6e4 on one and mostly above 1e4 on the other).
    pub max_condition: f64,
    /// Timestamp jitter tolerated, in sample periods, in [0, 0.5). Default 0.1. See
    /// [`crate::signal::lif::uniform_period`].
    pub max_jitter: f64,
    /// Minimum number of regression rows. Default 50.
    pub min_rows: usize,
}

impl EstimateConfig {
    /// Default LIF window span `L·Ts`, s (chosen from the accuracy-vs-L measurement in
    /// the module docs).
    pub const DEFAULT_LIF_SPAN_S: f64 = 0.03;

    /// Validates every field; the error names the field and the accepted range.
    pub fn check(&self) -> Result<(), EstimateError> {
        fn bad(field: &str, message: String) -> Result<(), EstimateError> {
            Err(EstimateError::Config {
                field: field.into(),
                message,
            })
        }
        let pos = |x: f64| x.is_finite() && x > 0.0;
        if !pos(self.torque_constant) {
            return bad(
                "torque_constant",
                format!("{} is not a positive number (N m/A)", self.torque_constant),
            );
        }
        if let Some(l) = self.lif_window.filter(|&l| l < 2) {
            return bad("lif_window", format!("{l} samples; at least 2 are needed"));
        }
        if !pos(self.lif_span_s) {
            return bad(
                "lif_span_s",
                format!("{} is not a positive number of seconds", self.lif_span_s),
            );
        }
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return bad(
                "forgetting",
                format!("{} is outside (0, 1]", self.forgetting),
            );
        }
        if !(self.motion_threshold > 0.0 && self.motion_threshold < 1.0) {
            return bad(
                "motion_threshold",
                format!(
                    "{} is outside (0, 1) (fraction of peak speed)",
                    self.motion_threshold
                ),
            );
        }
        if !(self.end_zone >= 0.0 && self.end_zone < 0.5) {
            return bad(
                "end_zone",
                format!(
                    "{} is outside [0, 0.5) (fraction of the travel)",
                    self.end_zone
                ),
            );
        }
        if !pos(self.speed_span_s) {
            return bad(
                "speed_span_s",
                format!("{} is not a positive number of seconds", self.speed_span_s),
            );
        }
        if !(self.iv_smoothing.is_finite() && self.iv_smoothing > 0.0 && self.iv_smoothing <= 10.0)
        {
            return bad(
                "iv_smoothing",
                format!(
                    "{} is outside (0, 10] (multiple of the LIF window)",
                    self.iv_smoothing
                ),
            );
        }
        if !(self.max_condition.is_finite() && self.max_condition >= 1.0) {
            return bad(
                "max_condition",
                format!("{} is not a number ≥ 1", self.max_condition),
            );
        }
        if !(self.max_jitter >= 0.0 && self.max_jitter < 0.5) {
            return bad(
                "max_jitter",
                format!("{} is outside [0, 0.5) sample periods", self.max_jitter),
            );
        }
        if self.min_rows < 4 {
            return bad(
                "min_rows",
                format!(
                    "{}; at least 4 rows are needed for 3 parameters",
                    self.min_rows
                ),
            );
        }
        Ok(())
    }

    /// Reads a configuration from TOML (every key optional, unknown keys rejected) and
    /// checks it. The error names the line and column or the field.
    pub fn from_toml(text: &str) -> Result<Self, EstimateError> {
        let c: Self = toml::from_str(text).map_err(|e| EstimateError::Config {
            field: "(file)".into(),
            message: e.to_string().trim_end().to_string(),
        })?;
        c.check()?;
        Ok(c)
    }

    /// The configuration as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_default()
    }

    /// The LIF window `L` used at sample period `ts`.
    pub fn lif_window_for(&self, ts: f64) -> usize {
        match self.lif_window {
            Some(l) => l,
            None => ((self.lif_span_s / ts).round() as usize).max(2),
        }
    }
}

impl Default for EstimateConfig {
    fn default() -> Self {
        Self {
            torque_constant: 1.0,
            window: Window::Whole,
            lif_window: None,
            lif_span_s: Self::DEFAULT_LIF_SPAN_S,
            solver: Solver::Ls,
            forgetting: 1.0,
            motion_threshold: 0.1,
            end_zone: 0.01,
            speed_span_s: 0.01,
            iv_smoothing: 1.0,
            max_condition: 1e4,
            max_jitter: 0.1,
            min_rows: 50,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_parses_and_round_trips() {
        assert_eq!("whole".parse::<Window>(), Ok(Window::Whole));
        assert_eq!("paper".parse::<Window>(), Ok(Window::Paper));
        let w: Window = "0.5..1.75".parse().unwrap();
        assert_eq!(
            w,
            Window::Range {
                start_s: 0.5,
                end_s: 1.75
            }
        );
        assert_eq!(w.to_string().parse::<Window>(), Ok(w));
        for bad in ["", "1..", "..2", "2..1", "a..b", "-1..2", "both"] {
            assert!(bad.parse::<Window>().is_err(), "{bad:?} accepted");
        }
        let json = serde_json::to_string(&w).unwrap();
        assert_eq!(json, "\"0.5..1.75\"");
        assert_eq!(serde_json::from_str::<Window>(&json).unwrap(), w);
        assert!(serde_json::from_str::<Window>("\"3..1\"").is_err());
    }

    #[test]
    fn defaults_pass_and_bad_values_name_the_field() {
        EstimateConfig::default().check().unwrap();
        type Set = Box<dyn Fn(&mut EstimateConfig)>;
        let cases: Vec<(&str, Set)> = vec![
            ("torque_constant", Box::new(|c| c.torque_constant = 0.0)),
            (
                "torque_constant",
                Box::new(|c| c.torque_constant = f64::NAN),
            ),
            ("lif_window", Box::new(|c| c.lif_window = Some(1))),
            ("lif_span_s", Box::new(|c| c.lif_span_s = -1.0)),
            ("forgetting", Box::new(|c| c.forgetting = 1.01)),
            ("forgetting", Box::new(|c| c.forgetting = 0.0)),
            ("motion_threshold", Box::new(|c| c.motion_threshold = 1.0)),
            ("speed_span_s", Box::new(|c| c.speed_span_s = 0.0)),
            ("end_zone", Box::new(|c| c.end_zone = 0.5)),
            ("iv_smoothing", Box::new(|c| c.iv_smoothing = f64::INFINITY)),
            ("max_condition", Box::new(|c| c.max_condition = 0.5)),
            ("max_jitter", Box::new(|c| c.max_jitter = 0.5)),
            ("min_rows", Box::new(|c| c.min_rows = 3)),
        ];
        for (field, set) in cases {
            let mut c = EstimateConfig::default();
            set(&mut c);
            match c.check() {
                Err(EstimateError::Config { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: expected a Config error, got {other:?}"),
            }
        }
    }

    #[test]
    fn config_serde_defaults_and_unknown_fields() {
        let c: EstimateConfig = toml::from_str("solver = \"iv\"\nwindow = \"paper\"").unwrap();
        assert_eq!(c.solver, Solver::Iv);
        assert_eq!(c.window, Window::Paper);
        assert_eq!(c.lif_span_s, EstimateConfig::DEFAULT_LIF_SPAN_S);
        assert!(toml::from_str::<EstimateConfig>("lif_windw = 3").is_err());
        assert!(EstimateConfig::from_toml("lif_windw = 3").is_err());
        assert!(EstimateConfig::from_toml("forgetting = 2.0").is_err());
        let d = EstimateConfig::default();
        assert_eq!(EstimateConfig::from_toml(&d.to_toml()).unwrap(), d);
        let back: EstimateConfig =
            serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn lif_window_from_span() {
        let c = EstimateConfig::default();
        assert_eq!(c.lif_window_for(1e-3), 30);
        assert_eq!(c.lif_window_for(2.56e-4), 117);
        assert_eq!(c.lif_window_for(1.0), 2);
        let c = EstimateConfig {
            lif_window: Some(20),
            ..c
        };
        assert_eq!(c.lif_window_for(2.56e-4), 20);
    }
}
