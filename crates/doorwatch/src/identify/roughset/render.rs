//! Rendering of rules: readable text (`IF A0 = 1 AND A2 = 1 THEN Fault = 1`) and JSON,
//! for a [`DecisionTable`] and a [`RuleClassifier`].

use super::{DecisionTable, Rule, RuleClassifier};
use std::fmt::Write as _;

impl DecisionTable {
    /// A rule as readable text: `IF A0 = 1 AND A2 = 1 THEN Fault = 1`.
    pub fn rule_text(&self, rule: &Rule) -> String {
        rule_text(
            &self.attributes,
            &self.values,
            &self.decision,
            &self.decision_values,
            rule,
        )
    }

    /// A rule as JSON: `conditions` {attribute: value}, `decision`, `support`, `matches`,
    /// `accuracy`, `coverage`, `text`.
    pub fn rule_json(&self, rule: &Rule) -> serde_json::Value {
        rule_json(
            &self.attributes,
            &self.values,
            &self.decision,
            &self.decision_values,
            rule,
        )
    }
}

impl RuleClassifier {
    /// A rule as readable text.
    pub fn rule_text(&self, k: usize) -> String {
        rule_text(
            &self.attributes,
            &self.values,
            &self.decision,
            &self.decision_values,
            &self.rules[k],
        )
    }

    /// A rule as JSON (see [`DecisionTable::rule_json`]).
    pub fn rule_json(&self, k: usize) -> serde_json::Value {
        rule_json(
            &self.attributes,
            &self.values,
            &self.decision,
            &self.decision_values,
            &self.rules[k],
        )
    }
}

fn rule_text(
    attributes: &[String],
    values: &[Vec<String>],
    decision: &str,
    decision_values: &[String],
    rule: &Rule,
) -> String {
    let mut s = String::from("IF ");
    if rule.conditions.is_empty() {
        s.push_str("TRUE");
    }
    for (k, &(a, v)) in rule.conditions.iter().enumerate() {
        if k > 0 {
            s.push_str(" AND ");
        }
        let _ = write!(s, "{} = {}", attributes[a], values[a][v as usize]);
    }
    let _ = write!(
        s,
        " THEN {} = {}",
        decision, decision_values[rule.decision as usize]
    );
    s
}

fn rule_json(
    attributes: &[String],
    values: &[Vec<String>],
    decision: &str,
    decision_values: &[String],
    rule: &Rule,
) -> serde_json::Value {
    let mut cond = serde_json::Map::new();
    for &(a, v) in &rule.conditions {
        cond.insert(
            attributes[a].clone(),
            serde_json::Value::String(values[a][v as usize].clone()),
        );
    }
    serde_json::json!({
        "conditions": cond,
        "decision": decision_values[rule.decision as usize],
        "support": rule.support,
        "matches": rule.matches,
        "accuracy": rule.accuracy,
        "coverage": rule.coverage,
        "text": rule_text(attributes, values, decision, decision_values, rule),
    })
}
