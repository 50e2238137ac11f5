//! The rule classifier: support-weighted voting over the rules of a [`DecisionTable`].

use super::{DecisionTable, Rule};
use crate::identify::IdentifyError;
use serde::{Deserialize, Serialize};

/// The answer of the rule classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    /// Decision code, or `None` when no rule matches.
    pub class: Option<u32>,
    /// The decision value, or `"unknown"`.
    pub label: String,
    /// Summed support per decision code (over matching rules), ascending code; only
    /// classes with a vote.
    pub votes: Vec<(u32, f64)>,
    /// Indices of the matching rules.
    pub matched: Vec<usize>,
}

/// A serialisable rule classifier: support-weighted voting over matching rules; ties to
/// the larger class prior, then the lowest label; `unknown` when nothing matches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RuleClassifier {
    /// Condition attribute names.
    pub attributes: Vec<String>,
    /// Value dictionaries per attribute.
    pub values: Vec<Vec<String>>,
    /// Decision name.
    pub decision: String,
    /// Decision values.
    pub decision_values: Vec<String>,
    /// Training objects per decision code (the class prior).
    pub class_sizes: Vec<usize>,
    /// The rules.
    pub rules: Vec<Rule>,
}

impl RuleClassifier {
    /// A classifier over rules derived from `table`.
    pub fn new(table: &DecisionTable, rules: Vec<Rule>) -> Self {
        Self {
            attributes: table.attributes.clone(),
            values: table.values.clone(),
            decision: table.decision.clone(),
            decision_values: table.decision_values.clone(),
            class_sizes: table.class_sizes(),
            rules,
        }
    }

    /// Encodes an object given as strings, one per attribute; a value never seen in
    /// training becomes `None` (it matches no condition on that attribute).
    pub fn encode(&self, object: &[&str]) -> Result<Vec<Option<u32>>, IdentifyError> {
        if object.len() != self.attributes.len() {
            return Err(IdentifyError::table(format!(
                "{} values, expected {} (one per condition attribute)",
                object.len(),
                self.attributes.len()
            )));
        }
        Ok(object
            .iter()
            .zip(&self.values)
            .map(|(s, dict)| dict.iter().position(|d| d == s).map(|k| k as u32))
            .collect())
    }

    /// Classifies an encoded object.
    pub fn predict_codes(&self, object: &[Option<u32>]) -> Prediction {
        let mut votes = vec![0.0f64; self.decision_values.len()];
        let mut matched = Vec::new();
        for (k, r) in self.rules.iter().enumerate() {
            if r.matches_codes(object) {
                votes[r.decision as usize] += r.support as f64;
                matched.push(k);
            }
        }
        if matched.is_empty() {
            return Prediction {
                class: None,
                label: "unknown".into(),
                votes: Vec::new(),
                matched,
            };
        }
        let mut voted = vec![false; votes.len()];
        for &k in &matched {
            voted[self.rules[k].decision as usize] = true;
        }
        let mut best: Option<usize> = None;
        for c in (0..votes.len()).filter(|&c| voted[c]) {
            best = match best {
                None => Some(c),
                Some(b) => {
                    let better = votes[c] > votes[b]
                        || (votes[c] == votes[b] && self.class_sizes[c] > self.class_sizes[b]);
                    Some(if better { c } else { b })
                }
            };
        }
        let class = best.map(|c| c as u32);
        let votes_out = (0..votes.len())
            .filter(|&c| voted[c])
            .map(|c| (c as u32, votes[c]))
            .collect();
        Prediction {
            class,
            label: class
                .map(|c| self.decision_values[c as usize].clone())
                .unwrap_or_else(|| "unknown".into()),
            votes: votes_out,
            matched,
        }
    }

    /// Classifies an object given as strings.
    pub fn predict(&self, object: &[&str]) -> Result<Prediction, IdentifyError> {
        Ok(self.predict_codes(&self.encode(object)?))
    }
}

#[cfg(test)]
mod tests {
    use super::super::levels as table;
    use super::*;

    #[test]
    fn classifier_votes_and_unknown() {
        let t = table(&[&[1, 1], &[1, 2], &[2, 1], &[2, 2]], &["x", "x", "y", "y"]);
        let rules = t.reduct_rules(&[0]).unwrap();
        assert_eq!(rules.len(), 2);
        let c = RuleClassifier::new(&t, rules);
        assert_eq!(c.predict(&["2", "9"]).unwrap().label, "y");
        let u = c.predict(&["7", "1"]).unwrap();
        assert_eq!(u.class, None);
        assert_eq!(u.label, "unknown");
        assert!(c.predict(&["1"]).is_err());
    }
}
