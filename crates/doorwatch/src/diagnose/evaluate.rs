//! Evaluation against known answers: the paper's Table 7 (accuracy per open/close
//! setting and condition) and Table 4 (mean estimated parameters per condition), the
//! confusion matrix, false-alarm and missed-detection rates — for every identification
//! method of a model.
//!
//! An operation is *correct* for a method when the method's class equals the true
//! label; for a true label the model was not trained on (an unknown fault), the correct
//! answer is `unknown`. A healthy verdict answers `normal`; an undetermined operation
//! answers `undetermined` (never correct) for every method. Table 7's *Average* row is
//! the mean of the setting rows, as in the paper.

use super::{Diagnosis, Method, MethodOutcome, OperationParams, Verdict};
use serde::{Deserialize, Serialize};

/// The paper's Table 7 (as corrected in NOTES.md): O/C time setting and accuracy (%)
/// for normal, roller failure F(1), drive-nut fault F(2).
pub const PAPER_TABLE7: [(f64, [f64; 3]); 4] = [
    (2.5, [82.0, 78.0, 82.0]),
    (3.0, [93.0, 86.0, 91.0]),
    (3.5, [100.0, 92.0, 93.0]),
    (4.0, [100.0, 92.0, 96.0]),
];

/// The paper's Table 7 average row.
pub const PAPER_TABLE7_AVERAGE: [f64; 3] = [93.75, 87.0, 90.5];

/// The classes of the paper's Tables 4 and 7, in column order.
pub const PAPER_CLASSES: [&str; 3] = ["normal", "roller", "nut"];

/// The paper's Table 4: rows in Table 2 order (`J_c, α'_c, β_c, J_o, α'_o, β_o`),
/// columns normal, roller failure, drive-nut fault.
pub const PAPER_TABLE4: [[f64; 3]; 6] = [
    [0.00643, 0.00741, 0.00844],
    [0.0056, 0.0080, 0.0041],
    [1.272, 1.681, 1.370],
    [0.00785, 0.00771, 0.00443],
    [0.0038, 0.0067, 0.0039],
    [1.28, 1.63, 1.31],
];

/// The label an undetermined operation gets in the tables.
pub const UNDETERMINED: &str = "undetermined";

/// One evaluated operation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// The operation.
    pub operation_id: String,
    /// The door.
    pub door_id: String,
    /// The open/close setting, s.
    pub profile_s: f64,
    /// The true label.
    pub truth: String,
    /// The true severity, when known.
    pub severity: Option<f64>,
    /// The verdict.
    pub verdict: Verdict,
    /// The class per method (the evaluation's `methods` order).
    pub predicted: Vec<String>,
    /// SPE, when computed.
    pub spe: Option<f64>,
    /// T², when computed.
    pub t2: Option<f64>,
    /// Estimated parameters, when both strokes were estimated.
    pub params: Option<OperationParams>,
    /// Relative offsets, Table 2 order.
    pub offsets: Option<[f64; 6]>,
    /// Why undetermined, or other remarks.
    pub reason: Option<String>,
}

impl Record {
    /// Builds a record from a diagnosis and the answers of every method
    /// ([`super::DoorModel::diagnose_all_with`]).
    pub fn new(
        d: &Diagnosis,
        outcomes: &[MethodOutcome],
        methods: &[Method],
        truth: &str,
        severity: Option<f64>,
    ) -> Self {
        let predicted = methods
            .iter()
            .map(|m| match d.verdict {
                Verdict::Healthy => "normal".to_string(),
                Verdict::Undetermined => UNDETERMINED.to_string(),
                Verdict::Fault => outcomes
                    .iter()
                    .find(|o| o.method == *m)
                    .map_or_else(|| "unknown".to_string(), |o| o.class.clone()),
            })
            .collect();
        Self {
            operation_id: d.operation_id.clone(),
            door_id: d.door_id.clone(),
            profile_s: d.profile_s,
            truth: truth.to_string(),
            severity,
            verdict: d.verdict,
            predicted,
            spe: d.spe,
            t2: d.t2,
            params: d.params,
            offsets: d.offsets,
            reason: d.reason.clone(),
        }
    }
}

/// A confusion matrix: rows true labels, columns answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confusion {
    /// Row labels.
    pub truth: Vec<String>,
    /// Column labels.
    pub predicted: Vec<String>,
    /// `counts[row][column]`.
    pub counts: Vec<Vec<usize>>,
}

/// The evaluation of one identification method.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodEvaluation {
    /// The method.
    pub method: String,
    /// Accuracy in % per `[setting][class]` (`None`: no operation in the cell).
    pub table7: Vec<Vec<Option<f64>>>,
    /// Operations per `[setting][class]`.
    pub counts: Vec<Vec<usize>>,
    /// Mean of the setting rows per class (the paper's Average row).
    pub average: Vec<Option<f64>>,
    /// Correct answers over all operations, %.
    pub overall: f64,
    /// Confusion matrix.
    pub confusion: Confusion,
}

/// Detection figures (independent of the identification method).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Healthy operations assessed (not undetermined).
    pub healthy: usize,
    /// Healthy operations with a fault verdict.
    pub false_alarms: usize,
    /// Faulty operations assessed.
    pub faulty: usize,
    /// Faulty operations with a healthy verdict.
    pub missed: usize,
    /// Operations that could not be assessed.
    pub undetermined: usize,
    /// `false_alarms / healthy`, %.
    pub false_alarm_rate: Option<f64>,
    /// `missed / faulty`, %.
    pub missed_rate: Option<f64>,
}

/// Mean estimated parameters per true condition (the paper's Table 4 layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table4 {
    /// Conditions (columns).
    pub conditions: Vec<String>,
    /// Operations with parameters per condition.
    pub operations: Vec<usize>,
    /// `mean[condition][k]`, `k` in Table 2 order.
    pub mean: Vec<[Option<f64>; 6]>,
}

/// Everything `doorwatch evaluate` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// Operations evaluated.
    pub operations: usize,
    /// The methods, in the order of [`Record::predicted`].
    pub methods: Vec<String>,
    /// The model's own method.
    pub primary: String,
    /// The classes the model was trained on (`normal` first).
    pub trained_classes: Vec<String>,
    /// Table 7 rows: the settings, s.
    pub settings: Vec<f64>,
    /// Table 7 columns: the true classes (trained ones first).
    pub classes: Vec<String>,
    /// Per method.
    pub per_method: Vec<MethodEvaluation>,
    /// Detection.
    pub detection: Detection,
    /// Table 4.
    pub table4: Table4,
}

fn pct(k: usize, n: usize) -> Option<f64> {
    (n > 0).then(|| 100.0 * k as f64 / n as f64)
}

/// Evaluates records made with `methods` (in that order) by a model trained on
/// `trained_classes` (`normal` first) whose own method is `primary`.
pub fn evaluate(
    records: &[Record],
    methods: &[Method],
    primary: Method,
    trained_classes: &[String],
) -> Evaluation {
    let mut settings: Vec<f64> = records.iter().map(|r| r.profile_s).collect();
    settings.sort_by(f64::total_cmp);
    settings.dedup_by(|a, b| (*a - *b).abs() <= super::reference::SETTING_TOLERANCE_S);
    let mut classes: Vec<String> = trained_classes
        .iter()
        .filter(|c| records.iter().any(|r| &r.truth == *c))
        .cloned()
        .collect();
    let mut others: Vec<String> = records
        .iter()
        .map(|r| r.truth.clone())
        .filter(|t| !trained_classes.contains(t))
        .collect();
    others.sort();
    others.dedup();
    classes.extend(others);
    let setting_of = |p: f64| {
        settings
            .iter()
            .position(|s| (s - p).abs() <= super::reference::SETTING_TOLERANCE_S)
            .unwrap_or(0)
    };
    let class_of = |t: &str| classes.iter().position(|c| c == t).unwrap_or(0);
    let expected = |truth: &str| -> String {
        if trained_classes.iter().any(|c| c == truth) {
            truth.to_string()
        } else {
            "unknown".to_string()
        }
    };
    let mut per_method = Vec::new();
    for (k, m) in methods.iter().enumerate() {
        let mut hits = vec![vec![0usize; classes.len()]; settings.len()];
        let mut counts = vec![vec![0usize; classes.len()]; settings.len()];
        let mut correct = 0;
        let mut predicted: Vec<String> = trained_classes.to_vec();
        for extra in ["unknown", UNDETERMINED] {
            predicted.push(extra.to_string());
        }
        for r in records {
            if !predicted.contains(&r.predicted[k]) {
                predicted.push(r.predicted[k].clone());
            }
        }
        let mut conf = vec![vec![0usize; predicted.len()]; classes.len()];
        for r in records {
            let (si, ci) = (setting_of(r.profile_s), class_of(&r.truth));
            counts[si][ci] += 1;
            let ok = r.predicted[k] == expected(&r.truth);
            if ok {
                hits[si][ci] += 1;
                correct += 1;
            }
            let pi = predicted
                .iter()
                .position(|p| *p == r.predicted[k])
                .unwrap_or(0);
            conf[ci][pi] += 1;
        }
        let table7: Vec<Vec<Option<f64>>> = hits
            .iter()
            .zip(&counts)
            .map(|(h, n)| h.iter().zip(n).map(|(h, n)| pct(*h, *n)).collect())
            .collect();
        let average = (0..classes.len())
            .map(|c| {
                let v: Vec<f64> = table7.iter().filter_map(|row| row[c]).collect();
                (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
            })
            .collect();
        per_method.push(MethodEvaluation {
            method: m.as_str().to_string(),
            table7,
            counts,
            average,
            overall: pct(correct, records.len()).unwrap_or(0.0),
            confusion: Confusion {
                truth: classes.clone(),
                predicted,
                counts: conf,
            },
        });
    }
    let assessed = |r: &&Record| r.verdict != Verdict::Undetermined;
    let healthy: Vec<&Record> = records
        .iter()
        .filter(|r| r.truth == "normal")
        .filter(assessed)
        .collect();
    let faulty: Vec<&Record> = records
        .iter()
        .filter(|r| r.truth != "normal")
        .filter(assessed)
        .collect();
    let fa = healthy
        .iter()
        .filter(|r| r.verdict == Verdict::Fault)
        .count();
    let md = faulty
        .iter()
        .filter(|r| r.verdict == Verdict::Healthy)
        .count();
    let detection = Detection {
        healthy: healthy.len(),
        false_alarms: fa,
        faulty: faulty.len(),
        missed: md,
        undetermined: records
            .iter()
            .filter(|r| r.verdict == Verdict::Undetermined)
            .count(),
        false_alarm_rate: pct(fa, healthy.len()),
        missed_rate: pct(md, faulty.len()),
    };
    let mut t4n = vec![0usize; classes.len()];
    let mut t4s = vec![[0.0f64; 6]; classes.len()];
    for r in records {
        if let Some(p) = &r.params {
            let c = class_of(&r.truth);
            t4n[c] += 1;
            for (s, v) in t4s[c].iter_mut().zip(p.to_array()) {
                *s += v;
            }
        }
    }
    let table4 = Table4 {
        conditions: classes.clone(),
        operations: t4n.clone(),
        mean: t4s
            .iter()
            .zip(&t4n)
            .map(|(s, &n)| std::array::from_fn(|k| (n > 0).then(|| s[k] / n as f64)))
            .collect(),
    };
    Evaluation {
        operations: records.len(),
        methods: methods.iter().map(|m| m.as_str().to_string()).collect(),
        primary: primary.as_str().to_string(),
        trained_classes: trained_classes.to_vec(),
        settings,
        classes,
        per_method,
        detection,
        table4,
    }
}

impl Evaluation {
    /// The evaluation of one method.
    pub fn method(&self, name: &str) -> Option<&MethodEvaluation> {
        self.per_method.iter().find(|m| m.method == name)
    }

    /// The smallest Table 7 cell of a method over the paper's classes present.
    pub fn worst_cell(&self, name: &str) -> Option<f64> {
        let m = self.method(name)?;
        m.table7
            .iter()
            .flat_map(|row| row.iter().flatten().copied())
            .min_by(f64::total_cmp)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(id: &str, p: f64, truth: &str, verdict: Verdict, pred: &[&str]) -> Record {
        Record {
            operation_id: id.into(),
            door_id: "D".into(),
            profile_s: p,
            truth: truth.into(),
            severity: None,
            verdict,
            predicted: pred.iter().map(|s| s.to_string()).collect(),
            spe: None,
            t2: None,
            params: None,
            offsets: None,
            reason: None,
        }
    }

    #[test]
    fn tables_count_what_they_should() {
        use Verdict::*;
        let trained: Vec<String> = ["normal", "roller", "nut"].map(String::from).to_vec();
        let r = vec![
            rec("1", 2.5, "normal", Healthy, &["normal", "normal"]),
            rec("2", 2.5, "normal", Fault, &["roller", "nut"]),
            rec("3", 2.5, "roller", Fault, &["roller", "nut"]),
            rec("4", 3.0, "roller", Fault, &["roller", "roller"]),
            rec("5", 3.0, "nut", Healthy, &["normal", "normal"]),
            rec("6", 3.0, "lubrication", Fault, &["unknown", "roller"]),
            rec("7", 3.0, "nut", Undetermined, &[UNDETERMINED, UNDETERMINED]),
        ];
        let e = evaluate(
            &r,
            &[Method::Signature, Method::Paper],
            Method::Signature,
            &trained,
        );
        assert_eq!(e.settings, vec![2.5, 3.0]);
        assert_eq!(e.classes, vec!["normal", "roller", "nut", "lubrication"]);
        let s = e.method("signature").unwrap();
        assert_eq!(s.table7[0], vec![Some(50.0), Some(100.0), None, None]);
        assert_eq!(s.table7[1], vec![None, Some(100.0), Some(0.0), Some(100.0)]);
        assert_eq!(
            s.average,
            vec![Some(50.0), Some(100.0), Some(0.0), Some(100.0)]
        );
        let p = e.method("paper").unwrap();
        assert_eq!(p.table7[0][1], Some(0.0));
        assert_eq!(p.table7[1][3], Some(0.0));
        assert!((s.overall - 400.0 / 7.0).abs() < 1e-9);
        assert_eq!(e.detection.false_alarms, 1);
        assert_eq!(e.detection.healthy, 2);
        assert_eq!(e.detection.faulty, 4);
        assert_eq!(e.detection.missed, 1);
        assert_eq!(e.detection.undetermined, 1);
        let c = &s.confusion;
        let row = c.truth.iter().position(|t| t == "nut").unwrap();
        let col = c.predicted.iter().position(|t| t == UNDETERMINED).unwrap();
        assert_eq!(c.counts[row][col], 1);
        assert_eq!(e.worst_cell("signature"), Some(0.0));
    }
}
