use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Direction of a stroke. `d(t)` of the paper's eq. (4): `+1` opening, `−1` closing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Opening stroke, `d = +1`.
    Open,
    /// Closing stroke, `d = −1`.
    Close,
}

impl Direction {
    /// Both directions, opening first.
    pub const BOTH: [Direction; 2] = [Direction::Open, Direction::Close];

    /// The paper's `d(t)`: `+1.0` opening, `−1.0` closing.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Open => 1.0,
            Direction::Close => -1.0,
        }
    }

    /// `"open"` or `"close"`, as written in `manifest.csv`.
    pub fn as_str(self) -> &'static str {
        match self {
            Direction::Open => "open",
            Direction::Close => "close",
        }
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Direction {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "open" => Ok(Direction::Open),
            "close" => Ok(Direction::Close),
            other => Err(format!("expected `open` or `close`, found `{other}`")),
        }
    }
}

/// One stroke's samples, struct-of-arrays, all of equal length, time increasing.
///
/// - `time_s`: seconds from the start of the stroke;
/// - `current_a`: motor (armature) current, A;
/// - `voltage_v`: armature voltage, V;
/// - `angle_rad`: shaft angle from the encoder, rad (any zero, any sign convention).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Stroke {
    /// Time from the start of the stroke, s.
    pub time_s: Vec<f64>,
    /// Motor current, A.
    pub current_a: Vec<f64>,
    /// Armature voltage, V.
    pub voltage_v: Vec<f64>,
    /// Encoder shaft angle, rad.
    pub angle_rad: Vec<f64>,
}

impl Stroke {
    /// Number of samples (the length of `time_s`).
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// True when the stroke has no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Mean sample period `(t_last − t_first)/(n − 1)`, or `None` with fewer than 2 samples.
    pub fn sample_period(&self) -> Option<f64> {
        let n = self.time_s.len();
        if n < 2 {
            return None;
        }
        Some((self.time_s[n - 1] - self.time_s[0]) / (n - 1) as f64)
    }

    /// Checks the rules of the format: equal lengths, at least `min_samples` samples,
    /// finite values, strictly increasing time. The error message names the first
    /// offending sample (0-based index) and column.
    pub fn validate(&self, min_samples: usize) -> Result<(), String> {
        let n = self.time_s.len();
        for (name, col) in [
            ("current_a", &self.current_a),
            ("voltage_v", &self.voltage_v),
            ("angle_rad", &self.angle_rad),
        ] {
            if col.len() != n {
                return Err(format!(
                    "column `{name}` has {} samples but `time_s` has {n}",
                    col.len()
                ));
            }
        }
        if n < min_samples {
            return Err(format!("{n} samples, at least {min_samples} needed"));
        }
        for (name, col) in [
            ("time_s", &self.time_s),
            ("current_a", &self.current_a),
            ("voltage_v", &self.voltage_v),
            ("angle_rad", &self.angle_rad),
        ] {
            if let Some(k) = col.iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "sample {k}: `{name}` is {}, expected a finite number",
                    col[k]
                ));
            }
        }
        if let Some(k) = self.time_s.windows(2).position(|w| w[1] <= w[0]) {
            return Err(format!(
                "sample {}: time {} does not increase (previous {})",
                k + 1,
                self.time_s[k + 1],
                self.time_s[k]
            ));
        }
        Ok(())
    }
}

/// The two strokes of an operation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Strokes {
    /// The opening stroke.
    pub open: Stroke,
    /// The closing stroke.
    pub close: Stroke,
}

impl Strokes {
    /// The stroke of one direction.
    pub fn get(&self, d: Direction) -> &Stroke {
        match d {
            Direction::Open => &self.open,
            Direction::Close => &self.close,
        }
    }
}

/// One door operation: an opening and a closing stroke of one door.
///
/// Its serde form is the JSON Lines / HTTP form of the interchange format:
/// `{"operation_id": "17", "door_id": "T01-D3", "profile_s": 3.0, "label": null,
///   "started_at": "2026-01-05T07:31:12Z", "ambient_c": 4.5,
///   "strokes": {"open": {...}, "close": {...}}}`;
/// `started_at` and `ambient_c` are left out when unknown, so an operation without them
/// serialises exactly as in format version 1.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Operation {
    /// Identifier, unique per door (and in a dataset).
    pub operation_id: String,
    /// Door identifier, e.g. `T01-D3` (train `T01`, door `D3`).
    pub door_id: String,
    /// The EDCU open/close time setting, s.
    pub profile_s: f64,
    /// `normal`, `roller`, `nut`, another fault name, or `None` when unknown.
    #[serde(default)]
    pub label: Option<String>,
    /// When the operation started (the start of its opening stroke), an instant; `None`
    /// when unknown. Read from RFC 3339 with `Z` or any offset, written as RFC 3339 in
    /// UTC with `Z` ([`format_time`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub started_at: Option<jiff::Timestamp>,
    /// Ambient temperature at the door, °C; `None` when unknown.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ambient_c: Option<f64>,
    /// The two strokes.
    pub strokes: Strokes,
}

/// An example of a time in the form the readers expect (for error messages).
pub const TIME_EXAMPLE: &str = "2026-01-05T07:31:12Z";

/// Parses an RFC 3339 time with `Z` or a numeric offset (`2026-01-05T07:31:12Z`,
/// `2026-01-05T08:31:12.25+01:00`) into the instant it names. The error says what was
/// expected.
pub fn parse_time(s: &str) -> Result<jiff::Timestamp, String> {
    s.parse::<jiff::Timestamp>().map_err(|e| {
        format!("expected an RFC 3339 time with `Z` or an offset, such as {TIME_EXAMPLE} ({e})")
    })
}

/// Writes an instant as RFC 3339 in UTC with `Z`, with as many fraction digits as
/// needed (none for whole seconds, at most 9): `2026-01-05T07:31:12Z`,
/// `2026-01-05T07:31:12.25Z`. [`parse_time`] gives back the same instant.
pub fn format_time(t: jiff::Timestamp) -> String {
    t.to_string()
}

impl Operation {
    /// Minimum number of samples a stroke must have to be accepted.
    pub const MIN_SAMPLES: usize = 50;

    /// Checks the format rules of both strokes and the header fields.
    pub fn validate(&self) -> Result<(), String> {
        if self.operation_id.is_empty() {
            return Err("`operation_id` is empty".into());
        }
        if self.door_id.is_empty() {
            return Err("`door_id` is empty".into());
        }
        if !(self.profile_s.is_finite() && self.profile_s > 0.0) {
            return Err(format!(
                "`profile_s` is {}, expected a positive number",
                self.profile_s
            ));
        }
        if let Some(t) = self.ambient_c
            && !t.is_finite()
        {
            return Err(format!("`ambient_c` is {t}, expected a finite number (°C)"));
        }
        for d in Direction::BOTH {
            self.strokes
                .get(d)
                .validate(Self::MIN_SAMPLES)
                .map_err(|m| format!("{d} stroke: {m}"))?;
        }
        Ok(())
    }
}

/// One row of `truth.csv`: the true mechanical parameters of a stroke, referred to the
/// shaft whose angle is recorded, and the torque constant, such that
/// `Ke·i = J θ'' + α θ' + β d` holds for the recorded signals (apart from deliberately
/// unmodelled effects).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// Operation the stroke belongs to.
    pub operation_id: String,
    /// Which stroke.
    pub direction: Direction,
    /// Inertia, kg m².
    #[serde(rename = "J")]
    pub j: f64,
    /// Viscous friction, N m s/rad.
    pub alpha: f64,
    /// Coulomb friction, N m.
    pub beta: f64,
    /// Torque constant referred to the recorded shaft, N m/A.
    #[serde(rename = "Ke")]
    pub ke: f64,
}

/// One row of `answers.csv`: the true condition of an operation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Answer {
    /// The operation.
    pub operation_id: String,
    /// `normal`, `roller`, `nut`, or another fault name.
    pub label: String,
    /// Fault severity in [0, 1]; 0 for normal operations.
    pub severity: f64,
}

/// Settings a dataset may carry in `dataset.toml`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DatasetInfo {
    /// Torque constant referred to the recorded shaft, N m/A.
    #[serde(default)]
    pub torque_constant: Option<f64>,
    /// Free text: where the data come from.
    #[serde(default)]
    pub source: Option<String>,
}
