//! Integration tests: `identify` (features, discretization, rough sets) and the spline.
//!
//! Golden values come from scripts committed beside the fixtures:
//! `fixtures/roughset/bruteforce.py` (Table 5 by brute force over all attribute subsets),
//! `fixtures/spline/golden.py` (scipy `CubicSpline`), `fixtures/features/golden.py`
//! (numpy `polyfit` + scipy `CubicSpline`). `fixtures/roughset/table6.csv` is the paper's
//! Table 6 typed in.

use doorwatch::dataset::Stroke;
use doorwatch::identify::features::RateForm;
use doorwatch::identify::roughset::{ReductLimits, minimal_transversals};
use doorwatch::identify::{
    DecisionTable, DiscretizeMethod, DiscretizerConfig, FeatureScratch, IdentifierConfig,
    PowerRate, PowerRateConfig, RuleClassifier,
};
use doorwatch::signal::spline::NaturalCubicSpline;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::PathBuf;

fn fixture(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(path)
}

fn read(path: &str) -> String {
    std::fs::read_to_string(fixture(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn json(path: &str) -> Value {
    serde_json::from_str(&read(path)).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn table5() -> DecisionTable {
    DecisionTable::from_csv(&read("roughset/table5.csv"), "Fault", Some("Sample")).unwrap()
}

fn names(t: &DecisionTable, sets: &[Vec<usize>]) -> Vec<Vec<String>> {
    sets.iter().map(|s| t.names(s)).collect()
}

fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

/// A rule as comparable data: (sorted conditions, decision, support, matches).
type RuleKey = (BTreeMap<String, String>, String, usize, usize);

fn rule_keys_json(v: &Value) -> Vec<(RuleKey, f64, f64)> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let cond = r["conditions"]
                .as_object()
                .unwrap()
                .iter()
                .map(|(k, v)| (k.clone(), v.as_str().unwrap().to_string()))
                .collect();
            (
                (
                    cond,
                    r["decision"].as_str().unwrap().to_string(),
                    r["support"].as_u64().unwrap() as usize,
                    r["matches"].as_u64().unwrap() as usize,
                ),
                r["accuracy"].as_f64().unwrap(),
                r["coverage"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn rule_keys(t: &DecisionTable, rules: &[doorwatch::identify::Rule]) -> Vec<(RuleKey, f64, f64)> {
    rules
        .iter()
        .map(|r| rule_keys_json(&Value::Array(vec![t.rule_json(r)])).remove(0))
        .collect()
}

fn check_against_bruteforce(t: &DecisionTable, e: &Value) {
    let lim = ReductLimits::default();
    let all = t.all_attrs();
    assert_eq!(t.is_consistent(), e["consistent"].as_bool().unwrap());
    assert!((t.gamma(&all).unwrap() - e["gamma"].as_f64().unwrap()).abs() < 1e-15);
    let pos: Vec<String> = t
        .positive_region(&all)
        .unwrap()
        .iter()
        .map(|&x| t.objects()[x].clone())
        .collect();
    assert_eq!(pos, strings(&e["positive_region"]));
    assert_eq!(t.names(&t.core().unwrap()), strings(&e["core"]));
    let reducts = t.reducts(&lim).unwrap();
    let expected: Vec<Vec<String>> = e["reducts"]
        .as_array()
        .unwrap()
        .iter()
        .map(strings)
        .collect();
    assert_eq!(names(t, &reducts), expected);
    let greedy = t.greedy_reduct(&lim).unwrap();
    assert!(
        reducts.contains(&greedy),
        "greedy {greedy:?} not among {reducts:?}"
    );
    // Reduct-projection rules: same rules, same order within each reduct.
    let mut got = Vec::new();
    for r in &reducts {
        got.extend(rule_keys(t, &t.reduct_rules(r).unwrap()));
    }
    let want = rule_keys_json(&e["reduct_rules"]);
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g.0, w.0);
        assert!((g.1 - w.1).abs() < 1e-15 && (g.2 - w.2).abs() < 1e-15);
    }
    // Minimal rules: the same set.
    let got: BTreeSet<RuleKey> = rule_keys(t, &t.minimal_rules(&lim).unwrap())
        .into_iter()
        .map(|r| r.0)
        .collect();
    let want: BTreeSet<RuleKey> = rule_keys_json(&e["minimal_rules"])
        .into_iter()
        .map(|r| r.0)
        .collect();
    assert_eq!(got, want);
}

#[test]
fn table5_all_objects_match_bruteforce() {
    let t = table5();
    assert_eq!(t.len(), 9);
    assert_eq!(t.attributes().len(), 10);
    let e = json("roughset/expected.json");
    check_against_bruteforce(&t, &e["all"]);
    // NOTES.md: consistent, core {A2}.
    assert!(t.is_consistent());
    assert_eq!(t.names(&t.core().unwrap()), vec!["A2"]);
}

#[test]
fn table5_fault_objects_give_the_papers_reducts_and_table6() {
    let t = table5().select(&[3, 4, 5, 6, 7, 8]).unwrap();
    let e = json("roughset/expected.json");
    check_against_bruteforce(&t, &e["faults"]);
    let lim = ReductLimits::default();
    let got: BTreeSet<BTreeSet<String>> = names(&t, &t.reducts(&lim).unwrap())
        .into_iter()
        .map(|r| r.into_iter().collect())
        .collect();
    let paper: BTreeSet<BTreeSet<String>> = [
        &["A0", "A2"][..],
        &["A2", "A4", "A7"],
        &["A2", "A3", "A6", "A7"],
        &["A1", "A2", "A3", "A7"],
    ]
    .iter()
    .map(|r| r.iter().map(|s| s.to_string()).collect())
    .collect();
    assert_eq!(got, paper);
    // The 18 rules of Table 6, as typed from the paper.
    let mut table6 = BTreeSet::new();
    for line in read("roughset/table6.csv").lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let cond: BTreeMap<String, String> = f[1]
            .split(';')
            .map(|c| {
                let (a, v) = c.split_once('=').unwrap();
                (a.to_string(), v.to_string())
            })
            .collect();
        table6.insert((cond, f[2].to_string()));
    }
    assert_eq!(table6.len(), 18);
    let mut ours = BTreeSet::new();
    let mut all_rules = Vec::new();
    for r in t.reducts(&lim).unwrap() {
        for rule in t.reduct_rules(&r).unwrap() {
            assert_eq!(rule.accuracy, 1.0);
            let k = rule_keys(&t, std::slice::from_ref(&rule)).remove(0).0;
            ours.insert((k.0, k.1));
            all_rules.push(rule);
        }
    }
    assert_eq!(all_rules.len(), 18);
    assert_eq!(ours, table6);
    // The classifier reproduces the training labels and refuses to guess.
    let c = RuleClassifier::new(&t, all_rules);
    for x in 0..t.len() {
        let codes: Vec<Option<u32>> = (0..10).map(|a| Some(t.code(x, a))).collect();
        let p = c.predict_codes(&codes);
        assert_eq!(
            p.class,
            Some(t.decision_code(x)),
            "object {}",
            t.objects()[x]
        );
    }
    let p = c
        .predict(&["3", "3", "3", "3", "3", "3", "3", "3", "3", "3"])
        .unwrap();
    assert_eq!(p.label, "unknown");
    assert!(p.matched.is_empty());
    // Serialisable model: a JSON round trip predicts the same.
    let back: RuleClassifier = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
}

/// Independent brute force over all attribute subsets, from the definitions only.
fn brute_reducts(rows: &[Vec<u32>], d: &[u32]) -> Vec<Vec<usize>> {
    let m = rows[0].len();
    // Keys pack the selected values, 3 bits each (levels ≤ 4).
    let key = |r: &Vec<u32>, mask: u32| -> u64 {
        (0..m)
            .filter(|a| mask >> a & 1 == 1)
            .fold(0u64, |k, a| k << 3 | r[a] as u64)
    };
    let pos = |mask: u32| -> Vec<bool> {
        let mut dec: HashMap<u64, Option<u32>> = HashMap::new();
        for (r, &dd) in rows.iter().zip(d) {
            let e = dec.entry(key(r, mask)).or_insert(Some(dd));
            if *e != Some(dd) {
                *e = None;
            }
        }
        rows.iter().map(|r| dec[&key(r, mask)].is_some()).collect()
    };
    let full = pos((1 << m) - 1);
    let keeps: Vec<bool> = (0..1u32 << m).map(|s| pos(s) == full).collect();
    let mut out: Vec<Vec<usize>> = (0..1u32 << m)
        .filter(|&s| {
            keeps[s as usize] && (0..m).all(|a| s >> a & 1 == 0 || !keeps[(s & !(1 << a)) as usize])
        })
        .map(|s| (0..m).filter(|a| s >> a & 1 == 1).collect())
        .collect();
    out.sort_by(|a, b| a.len().cmp(&b.len()).then_with(|| a.cmp(b)));
    out
}

fn random_table(
    rng: &mut ChaCha8Rng,
    n: usize,
    m: usize,
    inconsistent: bool,
) -> (Vec<Vec<u32>>, Vec<u32>) {
    let levels: Vec<u32> = (0..m).map(|_| rng.random_range(2..=4)).collect();
    let mut rows: Vec<Vec<u32>> = (0..n)
        .map(|_| levels.iter().map(|&l| rng.random_range(1..=l)).collect())
        .collect();
    // Decisions depend on a few attributes plus noise, so reducts are non-trivial.
    let mut d: Vec<u32> = rows
        .iter()
        .map(|r| (r[0] + r[1 % m] * 2 + rng.random_range(0..2)) % 3)
        .collect();
    if inconsistent {
        for _ in 0..n / 8 {
            let x = rng.random_range(0..n);
            let y = rng.random_range(0..n);
            rows[y] = rows[x].clone();
            d[y] = (d[x] + 1) % 3;
        }
    }
    (rows, d)
}

#[test]
fn random_tables_exact_reducts_equal_bruteforce_and_greedy_is_a_reduct() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let lim = ReductLimits::default();
    let mut inconsistent_seen = 0;
    for case in 0..40 {
        let n = rng.random_range(20..=60);
        let m = rng.random_range(6..=10);
        let (rows, d) = random_table(&mut rng, n, m, case % 2 == 1);
        let t = DecisionTable::from_levels(
            (0..m).map(|a| format!("a{a}")).collect(),
            "d".into(),
            &rows,
            &d.iter().map(u32::to_string).collect::<Vec<_>>(),
        )
        .unwrap();
        if !t.is_consistent() {
            inconsistent_seen += 1;
        }
        let exact = t.reducts(&lim).unwrap();
        assert_eq!(exact, brute_reducts(&rows, &d), "case {case}");
        let greedy = t.greedy_reduct(&lim).unwrap();
        assert!(
            t.is_reduct(&greedy).unwrap(),
            "case {case}: greedy {greedy:?}"
        );
        assert!(exact.contains(&greedy));
        let core: BTreeSet<usize> = t.core().unwrap().into_iter().collect();
        let inter = exact
            .iter()
            .map(|r| r.iter().copied().collect::<BTreeSet<_>>())
            .reduce(|a, b| a.intersection(&b).copied().collect())
            .unwrap_or_default();
        assert_eq!(core, inter, "case {case}");
        // Minimal rules are certain, and each is minimal: dropping any condition lets
        // in an object of another decision.
        let pos = t.positive_region(&t.all_attrs()).unwrap();
        for rule in t.minimal_rules(&lim).unwrap() {
            let matching: Vec<usize> = (0..n)
                .filter(|&x| rule.conditions.iter().all(|&(a, v)| t.code(x, a) == v))
                .collect();
            if rule.accuracy < 1.0 {
                assert!(matching.iter().any(|x| !pos.contains(x)));
                continue;
            }
            assert_eq!(rule.support, matching.len());
            for k in 0..rule.conditions.len() {
                let fewer: Vec<_> = rule
                    .conditions
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != k)
                    .map(|(_, c)| *c)
                    .collect();
                let clash = (0..n).any(|x| {
                    fewer.iter().all(|&(a, v)| t.code(x, a) == v)
                        && t.decision_code(x) != rule.decision
                });
                assert!(clash, "case {case}: rule {rule:?} is not minimal");
            }
        }
    }
    assert!(inconsistent_seen >= 10, "{inconsistent_seen}");
}

#[test]
fn size_guard_gives_a_clear_error() {
    // 2^k minimal transversals of k disjoint pairs.
    let family: Vec<u64> = (0..12).map(|k| 0b11u64 << (2 * k)).collect();
    let e = minimal_transversals(&family, 1000).unwrap_err();
    assert!(e.to_string().contains("exceeds the limit of 1000"), "{e}");
    assert_eq!(minimal_transversals(&family, 5000).unwrap().len(), 4096);
}

#[test]
fn spline_matches_scipy() {
    for case in json("spline/golden.json").as_array().unwrap() {
        let f = |k: &str| -> Vec<f64> {
            case[k]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        let (x, y) = (f("x"), f("y"));
        let s = NaturalCubicSpline::fit(&x, &y).unwrap();
        // Tolerance: 1e-12 of the largest magnitude of the compared quantity.
        let tol = |k: &str| 1e-12 * f(k).iter().fold(1e-300f64, |a, v| a.max(v.abs()));
        let close = |a: f64, b: f64, tol: f64, what: &str| {
            assert!(
                (a - b).abs() <= tol,
                "{}: {what}: {a} vs scipy {b}",
                case["name"]
            );
        };
        let mut d1 = vec![0.0; x.len()];
        s.knot_first_derivatives(&mut d1);
        for (j, (a, b)) in d1.iter().zip(f("knot_d1")).enumerate() {
            close(*a, b, tol("knot_d1"), &format!("S'(x_{j})"));
        }
        for (j, (a, b)) in s
            .knot_second_derivatives()
            .iter()
            .zip(f("knot_d2"))
            .enumerate()
        {
            close(*a, b, tol("knot_d2").max(1e-12), &format!("S''(x_{j})"));
        }
        for (k, q) in f("q").into_iter().enumerate() {
            let (v, v1, v2) = s.eval_all(q);
            close(v, f("q_v")[k], tol("q_v"), "S(q)");
            close(v1, f("q_d1")[k], tol("q_d1"), "S'(q)");
            close(v2, f("q_d2")[k], tol("q_d2").max(1e-12), "S''(q)");
        }
    }
}

#[test]
fn features_match_numpy_scipy() {
    let g = json("features/golden.json");
    let col = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let time_s = col(&g["time_s"]);
    let stroke = Stroke {
        voltage_v: vec![0.0; time_s.len()],
        current_a: col(&g["current_a"]),
        angle_rad: col(&g["angle_rad"]),
        time_s,
    };
    let mut scratch = FeatureScratch::default();
    for case in g["cases"].as_array().unwrap() {
        let c = &case["config"];
        let seg = col(&c["seg"]);
        let cfg = PowerRateConfig {
            inductance_h: c["la"].as_f64().unwrap(),
            torque_constant: c["ke"].as_f64().unwrap(),
            discrete_degree: c["D"].as_u64().unwrap() as usize,
            segment: [seg[0], seg[1]],
            speed_window_s: c["wspeed"].as_f64().unwrap(),
            current_window_s: c["wcur"].as_f64().unwrap(),
            normalise: true,
            rate: if c["paper"].as_bool().unwrap() {
                RateForm::Paper
            } else {
                RateForm::Full
            },
        };
        let pr = PowerRate::new(cfg).unwrap();
        let mut out = vec![0.0; pr.len()];
        pr.compute_into(&stroke, &mut scratch, &mut out).unwrap();
        let range = col(&case["range"]);
        assert_eq!(scratch.segment(), range[0] as usize..range[1] as usize);
        let want = col(&case["rate"]);
        let peak = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (k, (a, b)) in scratch.rate().iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-9 * peak,
                "{}: rate[{k}] {a} vs {b}",
                case["name"]
            );
        }
        // Histogram shares: equal, up to samples whose angle sits on a bin edge.
        let shares = col(&case["shares"]);
        let n = scratch.rate().len() as f64;
        let moved: f64 = out
            .iter()
            .zip(&shares)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            * n;
        assert!(
            moved <= 2.0 + 1e-9,
            "{}: {out:?} vs {shares:?}",
            case["name"]
        );
        assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn features_discretize_and_rules_end_to_end() {
    // Two synthetic fault classes that differ in a friction bump: features → Ward cuts
    // fitted on training strokes → rules; new strokes of each class are classified by
    // the frozen cuts and rules.
    let make = |seed: u64, bump: f64| -> Stroke {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = 600;
        let dt = 0.004;
        let time_s: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
        let mut angle = 0.0;
        let mut angle_rad = Vec::new();
        let mut current_a = Vec::new();
        for &t in &time_s {
            let w = 40.0 * (std::f64::consts::PI * t / time_s[n - 1]).sin();
            angle += w * dt;
            angle_rad.push((angle * 650.0).round() / 650.0);
            let b = bump * (-((t - 1.2) / 0.1).powi(2)).exp();
            current_a.push(1.0 + 0.01 * w + b + 0.01 * (rng.random::<f64>() - 0.5));
        }
        Stroke {
            voltage_v: vec![0.0; n],
            time_s,
            current_a,
            angle_rad,
        }
    };
    let pr = PowerRate::new(PowerRateConfig::default()).unwrap();
    let mut scratch = FeatureScratch::default();
    let mut feats = |s: &Stroke| {
        let mut out = vec![0.0; pr.len()];
        pr.compute_into(s, &mut scratch, &mut out).unwrap();
        out
    };
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    for k in 0..8 {
        rows.push(feats(&make(k, 0.0)));
        labels.push("roller".to_string());
        rows.push(feats(&make(100 + k, 0.8)));
        labels.push("nut".to_string());
    }
    let columns: Vec<Vec<f64>> = (0..pr.len())
        .map(|a| rows.iter().map(|r| r[a]).collect())
        .collect();
    let cfg = DiscretizerConfig {
        method: DiscretizeMethod::Hierarchical,
        dynamic: true,
        ..Default::default()
    };
    let cuts = cfg.fit_with_decisions(&columns, &labels).unwrap();
    let level_rows: Vec<Vec<u32>> = rows
        .iter()
        .map(|r| {
            let mut o = vec![0; r.len()];
            cuts.apply_row(r, &mut o).unwrap();
            o
        })
        .collect();
    let t = DecisionTable::from_levels(
        PowerRateConfig::default().attribute_names(),
        "class".into(),
        &level_rows,
        &labels,
    )
    .unwrap();
    let reduct = t.greedy_reduct(&ReductLimits::default()).unwrap();
    let clf = RuleClassifier::new(&t, t.reduct_rules(&reduct).unwrap());
    let id = IdentifierConfig {
        discretizer: cfg.clone(),
        ..Default::default()
    }
    .fit(
        &PowerRateConfig::default().attribute_names(),
        &rows,
        &labels,
    )
    .unwrap();
    let mut correct = 0;
    let mut correct_id = 0;
    let tests = 6;
    for k in 0..tests {
        for (seed, bump, label) in [(500 + k, 0.0, "roller"), (600 + k, 0.8, "nut")] {
            let f = feats(&make(seed, bump));
            if id.predict(&f).unwrap().label == label {
                correct_id += 1;
            }
            let mut o = vec![0; f.len()];
            cuts.apply_row(&f, &mut o).unwrap();
            let codes: Vec<Option<u32>> = o
                .iter()
                .enumerate()
                .map(|(a, &l)| {
                    t.attribute_values(a)
                        .iter()
                        .position(|v| *v == l.to_string())
                        .map(|p| p as u32)
                })
                .collect();
            let p = clf.predict_codes(&codes);
            if p.label == label {
                correct += 1;
            }
        }
    }
    assert!(correct >= 10, "{correct} of {} correct", 2 * tests);
    assert!(
        correct_id >= 10,
        "Identifier: {correct_id} of {} correct",
        2 * tests
    );
}
