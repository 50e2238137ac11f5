//! The evaluation of a model on a dataset with known answers, shared by `doorwatch
//! evaluate` and `doorwatch demo`: every operation diagnosed with every method (the
//! library's batch driver), the records and one sample operation per true class, and
//! the tables as text.

use crate::cmd::common::{describe_skip, read_answers, report_skipped};
use anyhow::bail;
use doorwatch::Operation;
use doorwatch::batch::{Event, Job, Sink};
use doorwatch::dataset::{Answer, ReadOptions, Source, Work};
use doorwatch::diagnose::evaluate::{
    Evaluation, PAPER_CLASSES, PAPER_TABLE4, PAPER_TABLE7, PAPER_TABLE7_AVERAGE, Record, evaluate,
};
use doorwatch::diagnose::{Diagnosis, DoorModel, Method, MethodOutcome, OperationParams, Scratch};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;

/// The records of a dataset and one sample operation per true class.
pub(crate) struct Evaluated {
    pub records: Vec<Record>,
    pub samples: BTreeMap<String, Operation>,
    pub evaluation: Evaluation,
}

/// One operation diagnosed with every method.
struct Diagnosed {
    diagnosis: Diagnosis,
    outcomes: Vec<MethodOutcome>,
    /// The true label (answers, else the manifest's or JSON label).
    truth: Option<String>,
    severity: Option<f64>,
    /// A copy of the operation when it may be the first of its true class (sources
    /// other than folders, which can load it again).
    op: Option<Operation>,
}

/// The job of an evaluation: every method's answer and the true label.
struct EvaluateJob<'a> {
    model: &'a DoorModel,
    answers: Option<&'a HashMap<String, Answer>>,
    /// Copy the operations of a class not yet sampled.
    keep: bool,
    /// The classes sampled so far by the sink: an operation of one of them comes after
    /// the sample in input order and need not be copied.
    sampled: &'a Mutex<HashSet<String>>,
}

impl Job for EvaluateJob<'_> {
    type Scratch = Scratch;
    type Output = Diagnosed;

    fn scratch(&self) -> Scratch {
        Scratch::new()
    }

    fn process(&self, op: &Operation, s: &mut Scratch) -> Diagnosed {
        let (diagnosis, outcomes) = self.model.diagnose_all_with(op, s);
        let (truth, severity) = match self.answers.and_then(|a| a.get(&op.operation_id)) {
            Some(a) => (Some(a.label.clone()), Some(a.severity)),
            None => (op.label.clone().filter(|l| !l.is_empty()), None),
        };
        let op = match &truth {
            Some(t)
                if self.keep
                    && !self
                        .sampled
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .contains(t) =>
            {
                Some(op.clone())
            }
            _ => None,
        };
        Diagnosed {
            diagnosis,
            outcomes,
            truth,
            severity,
            op,
        }
    }
}

/// Collects the records and the first operation of every true class.
struct Collect<'a> {
    methods: &'a [Method],
    records: Vec<Record>,
    samples: BTreeMap<String, Operation>,
    sample_ids: BTreeMap<String, String>,
    sampled: &'a Mutex<HashSet<String>>,
    unlabelled: usize,
    problems: Vec<String>,
}

impl Sink<Work, Diagnosed> for Collect<'_> {
    type Error = anyhow::Error;

    fn unit(&mut self, _: &Work, events: Vec<Event<Diagnosed>>) -> anyhow::Result<()> {
        for e in events {
            let x = match e {
                Event::Output(x) => x,
                Event::Skipped(s) => {
                    self.problems.push(describe_skip(None, &s));
                    continue;
                }
            };
            let Some(truth) = x.truth else {
                self.unlabelled += 1;
                continue;
            };
            let d = &x.diagnosis;
            if !self.sample_ids.contains_key(&truth) {
                self.sample_ids
                    .insert(truth.clone(), d.operation_id.clone());
                if let Some(op) = x.op {
                    self.samples.insert(truth.clone(), op);
                }
                self.sampled
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .insert(truth.clone());
            }
            self.records.push(Record::new(
                d,
                &x.outcomes,
                self.methods,
                &truth,
                x.severity,
            ));
        }
        Ok(())
    }
}

/// Diagnoses and evaluates a whole dataset.
pub(crate) fn evaluate_source(
    model: &DoorModel,
    source: &Source,
    opts: &ReadOptions,
    answers: Option<&Path>,
) -> anyhow::Result<Evaluated> {
    let answers = read_answers(source, answers)?;
    let methods = {
        let mut m = model.methods();
        m.sort_by_key(|x| *x != model.method());
        m
    };
    let sampled = Mutex::new(HashSet::new());
    let job = EvaluateJob {
        model,
        answers: answers.as_ref(),
        keep: source.as_folder().is_none(),
        sampled: &sampled,
    };
    let mut c = Collect {
        methods: &methods,
        records: Vec::new(),
        samples: BTreeMap::new(),
        sample_ids: BTreeMap::new(),
        sampled: &sampled,
        unlabelled: 0,
        problems: Vec::new(),
    };
    crate::fleet::run_plain(source, opts, &job, &mut c, "evaluate")?;
    let Collect {
        records,
        mut samples,
        sample_ids,
        unlabelled,
        problems,
        ..
    } = c;
    report_skipped(opts, &problems);
    // Folders reuse their buffers: read the one sample operation per class again.
    if let Some(ds) = source.as_folder() {
        let mut rs = doorwatch::dataset::ReadScratch::default();
        for (class, id) in &sample_ids {
            if samples.contains_key(class) {
                continue;
            }
            if let Some(e) = ds.entries().iter().find(|e| &e.operation_id == id)
                && let Ok(op) = ds.load(e, &mut rs)
            {
                samples.insert(class.clone(), op);
            }
        }
    }
    if unlabelled > 0 {
        eprintln!(
            "{unlabelled} operation(s) without a true label were diagnosed but not evaluated"
        );
    }
    if records.is_empty() {
        bail!(
            "no operation has a true label: give --answers FILE, or a dataset with answers.csv \
             or manifest labels"
        );
    }
    let evaluation = evaluate(&records, &methods, model.method(), model.classes());
    Ok(Evaluated {
        records,
        samples,
        evaluation,
    })
}

fn cell(v: Option<f64>) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.1}"))
}

/// The Table 7 of one method beside the paper's, as text.
pub(crate) fn table7_text(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return String::new();
    };
    let mut s = String::new();
    let w = e.classes.iter().map(|c| c.len()).max().unwrap_or(6).max(7);
    let _ = write!(s, "{:<9}", "O/C time");
    for c in &e.classes {
        let _ = write!(s, " {c:>w$}");
    }
    let _ = write!(s, "   │ paper:");
    for c in PAPER_CLASSES {
        let _ = write!(s, " {c:>7}");
    }
    s.push('\n');
    let paper_row = |p: f64| PAPER_TABLE7.iter().find(|r| (r.0 - p).abs() < 1e-9);
    for (i, p) in e.settings.iter().enumerate() {
        let _ = write!(s, "{:<9}", format!("{p} s"));
        for v in &m.table7[i] {
            let _ = write!(s, " {:>w$}", cell(*v));
        }
        let _ = write!(s, "   │       ");
        match paper_row(*p) {
            Some(r) => {
                for v in r.1 {
                    let _ = write!(s, " {v:>7.1}");
                }
            }
            None => {
                let _ = write!(s, " {:>7}", "-");
            }
        }
        s.push('\n');
    }
    let _ = write!(s, "{:<9}", "Average");
    for v in &m.average {
        let _ = write!(s, " {:>w$}", cell(*v));
    }
    let _ = write!(s, "   │       ");
    for v in PAPER_TABLE7_AVERAGE {
        let _ = write!(s, " {v:>7.2}");
    }
    s.push('\n');
    let ns: Vec<usize> = m
        .counts
        .iter()
        .flatten()
        .copied()
        .filter(|&n| n > 0)
        .collect();
    let (lo, hi) = (
        ns.iter().copied().min().unwrap_or(0),
        ns.iter().copied().max().unwrap_or(0),
    );
    if lo == hi {
        let _ = writeln!(s, "({lo} operations per cell)");
    } else {
        let _ = writeln!(s, "({lo}–{hi} operations per cell)");
    }
    s
}

/// The confusion matrix of one method as text.
pub(crate) fn confusion_text(e: &Evaluation, method: &str) -> String {
    let Some(m) = e.method(method) else {
        return String::new();
    };
    let c = &m.confusion;
    let used: Vec<usize> = (0..c.predicted.len())
        .filter(|&j| c.counts.iter().any(|r| r[j] > 0) || j < e.trained_classes.len())
        .collect();
    let w = c
        .predicted
        .iter()
        .chain(&c.truth)
        .map(|s| s.len())
        .max()
        .unwrap_or(6)
        .max(6);
    let mut s = format!("{:<w$} │", "true \\ answer");
    for &j in &used {
        let _ = write!(s, " {:>w$}", c.predicted[j]);
    }
    s.push('\n');
    for (i, t) in c.truth.iter().enumerate() {
        let _ = write!(s, "{t:<w$} │");
        for &j in &used {
            let _ = write!(s, " {:>w$}", c.counts[i][j]);
        }
        s.push('\n');
    }
    s
}

/// The Table 4 layout as text.
pub(crate) fn table4_text(e: &Evaluation, kt: f64) -> String {
    let t = &e.table4;
    let mut s = String::new();
    let _ = write!(s, "{:<8}", "");
    for c in &t.conditions {
        let _ = write!(s, " {c:>11}");
    }
    let _ = write!(s, "  │ paper:");
    for c in PAPER_CLASSES {
        let _ = write!(s, " {c:>8}");
    }
    s.push('\n');
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        let _ = write!(s, "{name:<8}");
        for row in &t.mean {
            let _ = write!(
                s,
                " {:>11}",
                row[k].map_or("-".to_string(), |v| format!("{v:.5}"))
            );
        }
        let _ = write!(s, "  │       ");
        for v in PAPER_TABLE4[k] {
            let _ = write!(s, " {v:>8}");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "{:<8} {}  (J kg m², α N m s/rad, β N m at Kt = {kt} N m/A; the paper's are at its spindle)",
        "n",
        t.operations
            .iter()
            .map(|n| format!("{n:>11}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    s
}

/// The detection figures as one line.
pub(crate) fn detection_text(e: &Evaluation) -> String {
    let d = &e.detection;
    let rate = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{x:.2} %"));
    format!(
        "detection: false alarms {} of {} healthy ({}), missed detections {} of {} faulty ({}), \
         undetermined {}",
        d.false_alarms,
        d.healthy,
        rate(d.false_alarm_rate),
        d.missed,
        d.faulty,
        rate(d.missed_rate),
        d.undetermined
    )
}

/// The whole evaluation as text.
pub(crate) fn evaluation_text(e: &Evaluation, kt: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "{}\n", detection_text(e));
    for m in &e.methods {
        let own = if *m == e.primary {
            " — the model's method"
        } else {
            ""
        };
        let me = e.method(m);
        let _ = writeln!(
            s,
            "Table 7 — accuracy (%) with `{m}`{own}; {:.2} % of all operations correct",
            me.map_or(0.0, |x| x.overall)
        );
        s.push_str(&table7_text(e, m));
        let _ = writeln!(s, "\nconfusion matrix (`{m}`):");
        s.push_str(&confusion_text(e, m));
        s.push('\n');
    }
    let _ = writeln!(s, "Table 4 — mean estimated parameters per condition:");
    s.push_str(&table4_text(e, kt));
    s
}
