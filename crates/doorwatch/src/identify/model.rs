//! The trained identification model: discretization cuts + rough-set rules (paper
//! section 4.B, step 1 "generate fault judgment rules based on sample data").
//!
//! [`IdentifierConfig::fit`] takes numeric condition attributes (e.g. the power-rate
//! features of [`super::features`]) and labels, fits the cuts
//! ([`super::discretize`]), builds the decision table, computes the reducts and the rules
//! ([`super::roughset`]) and freezes them into an [`Identifier`]. Prediction applies the
//! stored cuts unchanged and votes with the stored rules; a stroke no rule matches is
//! `unknown`.

use super::IdentifyError;
use super::discretize::{Cuts, DiscretizerConfig};
use super::roughset::{DecisionTable, Prediction, ReductLimits, RuleClassifier, RuleKind};
use serde::{Deserialize, Serialize};

/// Which reducts the rules come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ReductChoice {
    /// Every reduct (exact; the paper's Table 6 is the union over its four reducts).
    #[default]
    All,
    /// Johnson's greedy reduct only (for tables too large for the exact search).
    Greedy,
}

/// Settings of rule induction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct RoughSetConfig {
    /// Rules from the reducts (default, the paper) or value-reduced minimal rules.
    pub rules: RuleKind,
    /// Which reducts feed reduct rules. Default `all`.
    pub reducts: ReductChoice,
    /// Size guards of the exact computations.
    pub limits: ReductLimits,
}

impl RoughSetConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), IdentifyError> {
        if self.limits.max_reducts == 0 {
            return Err(IdentifyError::config(
                "limits.max_reducts",
                "must be at least 1",
            ));
        }
        Ok(())
    }

    /// Induces the rules of a decision table into a classifier.
    pub fn fit(&self, table: &DecisionTable) -> Result<RuleClassifier, IdentifyError> {
        self.check()?;
        if table.is_empty() {
            return Err(IdentifyError::table("the decision table has no objects"));
        }
        let rules = match self.rules {
            RuleKind::Minimal => table.minimal_rules(&self.limits)?,
            RuleKind::Reduct => {
                let reducts = match self.reducts {
                    ReductChoice::All => table.reducts(&self.limits)?,
                    ReductChoice::Greedy => vec![table.greedy_reduct(&self.limits)?],
                };
                let mut out = Vec::new();
                for r in &reducts {
                    for rule in table.reduct_rules(r)? {
                        // The same rule can come from two reducts that share its
                        // attributes; keep one copy so it votes once.
                        if !out.contains(&rule) {
                            out.push(rule);
                        }
                    }
                }
                out
            }
        };
        Ok(RuleClassifier::new(table, rules))
    }
}

/// Settings of the whole identification model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct IdentifierConfig {
    /// Discretization (default: hierarchical Ward, 3 levels, per attribute).
    pub discretizer: DiscretizerConfig,
    /// Rule induction.
    pub roughset: RoughSetConfig,
}

/// A fitted identification model: frozen cuts and rules.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identifier {
    /// Discretization model.
    pub cuts: Cuts,
    /// Rules and voting.
    pub classifier: RuleClassifier,
}

impl IdentifierConfig {
    /// Validates the settings.
    pub fn check(&self) -> Result<(), IdentifyError> {
        self.discretizer.check()?;
        self.roughset.check()
    }

    /// Fits on `rows[x][a]` (object `x`, attribute `a`) with `labels[x]`; `names` names
    /// the attributes.
    pub fn fit(
        &self,
        names: &[String],
        rows: &[Vec<f64>],
        labels: &[String],
    ) -> Result<Identifier, IdentifyError> {
        self.check()?;
        let m = names.len();
        if let Some((x, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != m) {
            return Err(IdentifyError::Data {
                attribute: 0,
                message: format!("object {x}: {} values, expected {m}", r.len()),
            });
        }
        let columns: Vec<Vec<f64>> = (0..m)
            .map(|a| rows.iter().map(|r| r[a]).collect())
            .collect();
        let cuts = self.discretizer.fit_with_decisions(&columns, labels)?;
        let mut levels = Vec::with_capacity(rows.len());
        for r in rows {
            let mut o = vec![0; m];
            cuts.apply_row(r, &mut o)?;
            levels.push(o);
        }
        let table = DecisionTable::from_levels(names.to_vec(), "class".into(), &levels, labels)?;
        let classifier = self.roughset.fit(&table)?;
        Ok(Identifier { cuts, classifier })
    }
}

impl Identifier {
    /// Classifies one object's numeric attributes with the frozen cuts and rules.
    pub fn predict(&self, row: &[f64]) -> Result<Prediction, IdentifyError> {
        let mut levels = vec![0; row.len()];
        self.cuts.apply_row(row, &mut levels)?;
        let codes: Vec<Option<u32>> = levels
            .iter()
            .zip(&self.classifier.values)
            .map(|(l, dict)| {
                let s = l.to_string();
                dict.iter().position(|d| *d == s).map(|p| p as u32)
            })
            .collect();
        Ok(self.classifier.predict_codes(&codes))
    }

    /// Readable text of the rules that matched a prediction.
    pub fn rule_texts(&self, p: &Prediction) -> Vec<String> {
        p.matched
            .iter()
            .map(|&k| self.classifier.rule_text(k))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_and_predicts_separable_classes() {
        let names: Vec<String> = vec!["x".into(), "y".into()];
        let rows: Vec<Vec<f64>> = (0..30)
            .map(|k| {
                let c = (k % 3) as f64;
                vec![c + 0.01 * (k as f64 % 5.0), 0.5]
            })
            .collect();
        let labels: Vec<String> = (0..30).map(|k| format!("c{}", k % 3)).collect();
        let id = IdentifierConfig::default()
            .fit(&names, &rows, &labels)
            .unwrap();
        for (r, l) in rows.iter().zip(&labels) {
            assert_eq!(&id.predict(r).unwrap().label, l);
        }
        assert_eq!(id.predict(&[2.9, 0.5]).unwrap().label, "c2");
        // A JSON round trip keeps the model.
        let back: Identifier = serde_json::from_str(&serde_json::to_string(&id).unwrap()).unwrap();
        assert_eq!(back, id);
        assert!(id.predict(&[1.0]).is_err());
        assert!(
            IdentifierConfig::default()
                .fit(&names, &[vec![1.0]], &["a".into()])
                .is_err()
        );
    }
}
