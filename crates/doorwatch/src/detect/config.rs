//! The PCA monitoring settings ([`PcaConfig`]) and their option types.

use super::DetectError;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How many principal components `l` to keep.
///
/// Written (in TOML/JSON configs and on the command line) as `cpv:F`, `fixed:L`, `vre`
/// or `kaiser`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub enum Components {
    /// Cumulative percent variance: the **smallest** `l` with
    /// `Σ_{i≤l} λ_i / Σ_i λ_i ≥ F` (greater than *or equal*), `0 < F < 1`.
    Cpv(f64),
    /// Exactly `L` components, `1 ≤ L ≤ m − 1`.
    Fixed(usize),
    /// Minimum variance of the reconstruction error (Qin & Dunia 2000): the `l` in
    /// `1..=m−1` minimising `VRE(l) = Σ_i u_i(l) / r_ii` with
    /// `u_i(l) = ξ̃_iᵀ R ξ̃_i / (ξ̃_iᵀ ξ̃_i)²`, `ξ̃_i = (I − P_l P_lᵀ) ξ_i`; the smallest
    /// such `l` on ties.
    Vre,
    /// Kaiser's rule on the correlation matrix: the number of eigenvalues strictly
    /// greater than 1 (the mean eigenvalue), at least 1.
    Kaiser,
}

impl Default for Components {
    fn default() -> Self {
        Components::Cpv(0.9)
    }
}

impl fmt::Display for Components {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Components::Cpv(x) => write!(f, "cpv:{x}"),
            Components::Fixed(l) => write!(f, "fixed:{l}"),
            Components::Vre => f.write_str("vre"),
            Components::Kaiser => f.write_str("kaiser"),
        }
    }
}

impl FromStr for Components {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let bad = || {
            format!(
                "expected `cpv:F` (0 < F < 1), `fixed:L` (L ≥ 1), `vre` or `kaiser`, found `{s}`"
            )
        };
        match s.split_once(':') {
            None => match s {
                "vre" => Ok(Components::Vre),
                "kaiser" => Ok(Components::Kaiser),
                _ => Err(bad()),
            },
            Some(("cpv", v)) => {
                let x: f64 = v.trim().parse().map_err(|_| bad())?;
                if x > 0.0 && x < 1.0 {
                    Ok(Components::Cpv(x))
                } else {
                    Err(format!("`cpv:F` needs 0 < F < 1, found `{s}`"))
                }
            }
            Some(("fixed", v)) => {
                let l: usize = v.trim().parse().map_err(|_| bad())?;
                if l >= 1 {
                    Ok(Components::Fixed(l))
                } else {
                    Err(format!("`fixed:L` needs L ≥ 1, found `{s}`"))
                }
            }
            Some(_) => Err(bad()),
        }
    }
}

impl TryFrom<String> for Components {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Components> for String {
    fn from(c: Components) -> String {
        c.to_string()
    }
}

macro_rules! string_enum {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $text:literal),+ $(,)? }) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
        pub enum $name {
            $($(#[$vmeta])* #[serde(rename = $text)] $variant),+
        }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The name used in configs and on the command line.
            pub fn as_str(self) -> &'static str {
                match self { $($name::$variant => $text),+ }
            }
        }

        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                match s.trim() {
                    $($text => Ok($name::$variant),)+
                    other => Err(format!(
                        "expected one of {}, found `{other}`",
                        [$(concat!("`", $text, "`")),+].join(", ")
                    )),
                }
            }
        }
    };
}

string_enum! {
    /// Method of the SPE (Q) control limit `δ²` (paper eq. 15, corrected by NOTES.md).
    SpeLimit {
        /// Jackson & Mudholkar (1979):
        /// `δ² = θ1 [c_α √(2 θ2 h0²) / θ1 + 1 + θ2 h0 (h0 − 1) / θ1²]^(1/h0)`,
        /// `θ_i = Σ_{j>l} λ_j^i`, `h0 = 1 − 2 θ1 θ3 / (3 θ2²)`, `c_α` the one-sided
        /// standard normal quantile at α. When `h0 <` [`JM_H0_MIN`](super::JM_H0_MIN)
        /// the approximation breaks down and Box's limit is used instead (recorded in the
        /// model's warnings and `limit_details.spe_method`).
        Jm = "jm",
        /// Box (1954): `δ² = g χ²_h(α)` with `g = θ2 / θ1`, `h = θ1² / θ2`.
        Box = "box",
    }
}

string_enum! {
    /// Method of the Hotelling T² control limit `τ²` (paper eq. 16, corrected).
    T2Limit {
        /// New observations (independent of the training set):
        /// `τ² = l (N² − 1) / (N (N − l)) · F_α(l, N − l)`.
        F = "f",
        /// Training rows themselves (Tracy, Young & Mason 1992):
        /// `τ² = (N − 1)² / N · Beta_α(l/2, (N − l − 1)/2)`.
        Beta = "beta",
        /// Large-sample approximation `τ² = χ²_l(α)` (Yue & Qin 2001 use it in φ).
        Chi2 = "chi2",
    }
}

string_enum! {
    /// When an observation is declared faulty.
    AlarmRule {
        /// `SPE > δ²` — the paper's choice (section 3.2, last paragraph).
        Spe = "spe",
        /// `SPE > δ²` or `T² > τ²` — the paper's eq. (17). The default.
        SpeOrT2 = "spe-or-t2",
        /// The combined index `φ > ζ²` (Yue & Qin 2001).
        Phi = "phi",
    }
}

string_enum! {
    /// What to do with a training column of zero variance (its sample standard deviation
    /// is `≤ 1e-12 · |mean|`, exactly 0 for a zero column), which cannot be standardized.
    ZeroVariance {
        /// Refuse to fit and name the columns (the default: a constant healthy signal
        /// usually means a broken sensor or a wrong column).
        Error = "error",
        /// Leave the columns out of the model, recording their names and constant values
        /// in [`PcaModel::dropped`](super::PcaModel::dropped) and a warning in
        /// [`PcaModel::warnings`](super::PcaModel::warnings). Scoring still takes rows of
        /// the original width and ignores those columns.
        Drop = "drop",
    }
}

/// Persistence filter: raise an alarm only when at least `k` of the last `n` operations
/// of a door were faulty (`k = n = 1`, the default, alarms on every fault). Cuts false
/// alarms at the price of `k − 1` operations of delay. See
/// [`PersistenceFilter`](super::PersistenceFilter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct Persistence {
    /// Faults needed in the window, `1 ≤ k ≤ n`.
    pub k: usize,
    /// Window length in operations, `1 ≤ n ≤ 64`.
    pub n: usize,
}

impl Persistence {
    /// Longest window supported.
    pub const MAX_WINDOW: usize = 64;

    /// Validates `1 ≤ k ≤ n ≤ 64`.
    pub fn check(&self) -> Result<(), DetectError> {
        if self.k == 0 || self.n == 0 || self.k > self.n || self.n > Self::MAX_WINDOW {
            return Err(DetectError::Config {
                field: "persistence".into(),
                message: format!(
                    "needs 1 ≤ k ≤ n ≤ {}, found {}/{}",
                    Self::MAX_WINDOW,
                    self.k,
                    self.n
                ),
            });
        }
        Ok(())
    }
}

impl Default for Persistence {
    fn default() -> Self {
        Persistence { k: 1, n: 1 }
    }
}

impl fmt::Display for Persistence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl FromStr for Persistence {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || {
            format!(
                "expected `K/N` (alarm when K of the last N operations are faulty), found `{s}`"
            )
        };
        let (k, n) = s.trim().split_once('/').ok_or_else(bad)?;
        let p = Persistence {
            k: k.trim().parse().map_err(|_| bad())?,
            n: n.trim().parse().map_err(|_| bad())?,
        };
        p.check().map_err(|e| e.to_string())?;
        Ok(p)
    }
}

impl TryFrom<String> for Persistence {
    type Error = String;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<Persistence> for String {
    fn from(p: Persistence) -> String {
        p.to_string()
    }
}

/// Settings of PCA fault detection (paper section 3.2, eqs. 8–17 as corrected by
/// NOTES.md). Every field has a default; `check()` validates them once.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `components` | `cpv:0.9` | rule for the number of components `l` ([`Components`]) |
/// | `alpha` | `0.99` | confidence level of every limit, `0.5 < α < 1` |
/// | `spe_limit` | `jm` | SPE limit method ([`SpeLimit`]) |
/// | `spe_cv` | `false` | scale the SPE limit by the leave-one-out SPE of the training rows |
/// | `t2_limit` | `f` | T² limit method ([`T2Limit`]) |
/// | `rule` | `spe-or-t2` | alarm rule ([`AlarmRule`]) |
/// | `zero_variance` | `error` | constant training columns ([`ZeroVariance`]) |
/// | `persistence` | `1/1` | `k/n` persistence filter ([`Persistence`]) |
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PcaConfig {
    /// Rule for the number of retained components.
    pub components: Components,
    /// Confidence level α of the limits (0.99 = 1 % false alarms per statistic).
    pub alpha: f64,
    /// SPE limit method.
    pub spe_limit: SpeLimit,
    /// Scale the SPE limit by `c = Σ SPE(held out) / Σ SPE(in sample) ≥ 1` of the
    /// training rows, each held out of the fit in turn: a few rows' residual eigenvalues
    /// understate a new row's residual variance ([`super::cv`]). Default false.
    pub spe_cv: bool,
    /// T² limit method.
    pub t2_limit: T2Limit,
    /// Alarm rule.
    pub rule: AlarmRule,
    /// Zero-variance training columns: error or drop.
    pub zero_variance: ZeroVariance,
    /// `k`-of-`n` persistence for [`PersistenceFilter`](super::PersistenceFilter).
    pub persistence: Persistence,
}

impl Default for PcaConfig {
    fn default() -> Self {
        PcaConfig {
            components: Components::default(),
            alpha: 0.99,
            spe_limit: SpeLimit::Jm,
            spe_cv: false,
            t2_limit: T2Limit::F,
            rule: AlarmRule::SpeOrT2,
            zero_variance: ZeroVariance::Error,
            persistence: Persistence::default(),
        }
    }
}

impl PcaConfig {
    /// Validates every setting.
    pub fn check(&self) -> Result<(), DetectError> {
        let cfg = |field: &str, message: String| DetectError::Config {
            field: field.into(),
            message,
        };
        if !(self.alpha.is_finite() && self.alpha > 0.5 && self.alpha < 1.0) {
            return Err(cfg(
                "alpha",
                format!(
                    "the confidence level must satisfy 0.5 < α < 1 (e.g. 0.99), found {}",
                    self.alpha
                ),
            ));
        }
        match self.components {
            Components::Cpv(f) if !(f.is_finite() && f > 0.0 && f < 1.0) => {
                return Err(cfg(
                    "components",
                    format!("`cpv:F` needs 0 < F < 1, found {f}"),
                ));
            }
            Components::Fixed(0) => {
                return Err(cfg("components", "`fixed:L` needs L ≥ 1, found 0".into()));
            }
            _ => {}
        }
        self.persistence.check()
    }
}
