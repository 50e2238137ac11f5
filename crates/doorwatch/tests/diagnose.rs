//! Integration tests of the diagnosis pipeline (`doorwatch::diagnose`): training on the
//! simulated rig, the model file, unknown faults, undetermined strokes, and golden values
//! of the signature spectrum and the classifier from an independent NumPy
//! implementation (`tests/fixtures/diagnose/make_golden.py`).

use doorwatch::Operation;
use doorwatch::dataset::Direction;
use doorwatch::diagnose::{
    ClassifierConfig, Diagnoser, DoorModel, Method, Scratch, SignatureConfig, TrainConfig, Verdict,
    signature::Signature, signature::SignatureScratch,
};
use doorwatch::estimate::{Diagnostics, Solver, StrokeEstimate, Window};
use doorwatch::sim::{PlanOptions, SimConfig, Simulator, door_ids, operation_seed};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Simulates a plan in parallel; operation labels set from the answers.
fn simulate(operations: usize, mix: &[(&str, f64)], seed: u64) -> Vec<Operation> {
    simulate_at(operations, mix, [0.5, 1.0], seed)
}

/// [`simulate`] with faults of severity in `severity`.
fn simulate_at(
    operations: usize,
    mix: &[(&str, f64)],
    severity: [f64; 2],
    seed: u64,
) -> Vec<Operation> {
    let sim = Simulator::new(SimConfig::default()).unwrap();
    let specs = PlanOptions {
        operations,
        mix: mix.iter().map(|(c, w)| (c.to_string(), *w)).collect(),
        severity,
        doors: door_ids("3", "T01-D").unwrap(),
        seed,
        ..PlanOptions::default()
    }
    .build()
    .unwrap();
    specs
        .par_iter()
        .enumerate()
        .map(|(k, s)| {
            let (mut op, _, ans) = sim
                .simulate_operation(s, operation_seed(seed, k as u64))
                .unwrap();
            op.label = Some(ans.label);
            op
        })
        .collect()
}

/// One model shared by the tests: 48 healthy + 8 roller + 8 nut operations.
fn model() -> &'static DoorModel {
    static M: OnceLock<DoorModel> = OnceLock::new();
    M.get_or_init(|| {
        let ops = simulate(64, &[("normal", 6.0), ("roller", 1.0), ("nut", 1.0)], 101);
        let mut cfg = TrainConfig::default();
        cfg.estimate.torque_constant = 0.2024;
        cfg.fit(&ops).expect("training")
    })
}

#[test]
fn trains_and_tells_the_conditions_apart() {
    let m = model();
    assert_eq!(m.classes(), ["normal", "roller", "nut"]);
    assert_eq!(
        m.methods(),
        vec![Method::Signature, Method::Paper, Method::Centroid]
    );
    assert_eq!(m.training().skipped.len(), 0, "{:?}", m.training().skipped);
    assert_eq!(m.reference().trained_settings(), vec![2.5, 3.0, 3.5, 4.0]);
    let test = simulate(24, &[("normal", 1.0), ("roller", 1.0), ("nut", 1.0)], 202);
    let mut s = Scratch::new();
    let mut correct = 0;
    for op in &test {
        let d = m.diagnose_with(op, &mut s);
        let truth = op.label.as_deref().unwrap();
        assert_eq!(d.method, "signature");
        assert!(d.params.is_some() && d.spe.is_some(), "{d:?}");
        if d.class == truth {
            correct += 1;
        }
        // The trait object answers the same.
        assert_eq!(Diagnoser::diagnose(m, op), d);
    }
    // 24 operations, faults at 50–100 % of Table 4: a broken stage would fail this.
    assert!(correct >= 22, "{correct} of 24 correct");
}

#[test]
fn model_file_round_trips_and_refuses_other_versions() {
    let m = model();
    let dir = std::env::temp_dir().join(format!("dw-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    m.save(&path).unwrap();
    let back = DoorModel::load(&path).unwrap();
    assert_eq!(&back, m);
    let ops = simulate(6, &[("normal", 1.0), ("roller", 1.0), ("nut", 1.0)], 303);
    let mut s = Scratch::new();
    for op in &ops {
        assert_eq!(back.diagnose_with(op, &mut s), m.diagnose_with(op, &mut s));
    }
    let text = std::fs::read_to_string(&path).unwrap();
    // The door model's own version comes first in the file (the PCA model's after).
    let v9 = text.replacen("\"format_version\": 5", "\"format_version\": 9", 1);
    assert_ne!(v9, text);
    let e = DoorModel::from_json(&v9).unwrap_err().to_string();
    assert!(
        e.contains("format version 9") && e.contains("retrain"),
        "{e}"
    );
    // Version 1 to 4 files (no fleet calibration, no trained temperature, no held-out
    // training settings, no directional test) still read.
    for v in [1, 2, 3, 4] {
        let old = text.replacen(
            "\"format_version\": 5",
            &format!("\"format_version\": {v}"),
            1,
        );
        assert_ne!(old, text);
        let old = DoorModel::from_json(&old).expect("an older version");
        assert!(old.calibration().is_none() && old.trained_temperature().is_none());
        assert_eq!(
            old.diagnose_with(&ops[0], &mut s),
            m.diagnose_with(&ops[0], &mut s)
        );
    }
    // A file older than version 4 has no held-out settings: it was trained without them,
    // and they read as off (a version 4 file without them gets the training defaults).
    assert!(m.config().held_out_reference && m.config().pca.spe_cv);
    let stripped = text
        .replacen("\"held_out_reference\": true,", "", 1)
        .replacen("\"spe_cv\": true,", "", 1);
    assert_eq!(stripped.len() + 42, text.len(), "both settings stripped");
    let v3 = DoorModel::from_json(&stripped.replacen(
        "\"format_version\": 5",
        "\"format_version\": 3",
        1,
    ))
    .expect("version 3");
    assert!(!v3.config().held_out_reference && !v3.config().pca.spe_cv);
    let v5 = DoorModel::from_json(&stripped).expect("version 5");
    assert!(v5.config().held_out_reference && v5.config().pca.spe_cv);
    // Likewise the directional test (version 5): a version 4 file has neither the setting
    // nor the test and diagnoses with SPE and T² alone.
    let t = m.directional().expect("the model has a directional test");
    assert_eq!(m.config().directional_alpha, 1e-4);
    assert_eq!(t.alpha, 1e-4);
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["config"]
        .as_object_mut()
        .unwrap()
        .remove("directional_alpha")
        .expect("the setting is in the file");
    value
        .as_object_mut()
        .unwrap()
        .remove("directional")
        .expect("the test is in the file");
    value["config"]["classifier"]
        .as_object_mut()
        .unwrap()
        .remove("offset_inflation")
        .expect("the offsets' factor is in the file");
    let v5 = DoorModel::from_json(&value.to_string()).expect("version 5 without the setting");
    assert_eq!(v5.config().directional_alpha, 1e-4);
    assert!(v5.directional().is_none());
    value["format_version"] = 4.into();
    let v4 = DoorModel::from_json(&value.to_string()).expect("version 4");
    assert_eq!(v4.config().directional_alpha, 0.0);
    assert!(v4.directional().is_none());
    // ... and one factor on the whole class scatter: the offsets take the bands' one.
    let c = &v4.config().classifier;
    assert_eq!(c.offset_inflation, c.class_inflation);
    assert_eq!(v5.config().classifier.offset_inflation, 2.0);
    // A test naming a class the model does not have is refused.
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    value["directional"]["directions"][0]["class"] = "lubrication".into();
    let e = DoorModel::from_json(&value.to_string())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("lubrication") && e.contains("directional"),
        "{e}"
    );
    let other = text.replacen("doorwatch-door-model", "doorwatch-pca", 1);
    let e = DoorModel::from_json(&other).unwrap_err().to_string();
    assert!(e.contains("not a doorwatch door model"), "{e}");
    let e = DoorModel::from_json(&text[..text.len() / 2])
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a JSON document"), "{e}");
    let broken = text.replacen("\"reference\"", "\"referense\"", 1);
    let e = DoorModel::from_json(&broken).unwrap_err().to_string();
    assert!(e.contains("referense") || e.contains("reference"), "{e}");
    let e = DoorModel::load(dir.join("missing.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.json"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn faults_never_trained_come_out_unknown() {
    let m = model();
    let ops = simulate(12, &[("lubrication", 1.0), ("motor", 1.0)], 404);
    let mut s = Scratch::new();
    let mut unknown = 0;
    for op in &ops {
        let d = m.diagnose_with(op, &mut s);
        assert_ne!(d.verdict, Verdict::Undetermined, "{d:?}");
        if d.verdict == Verdict::Fault && d.class == "unknown" {
            unknown += 1;
            assert!(
                d.rules.iter().any(|r| r.contains("no trained class")),
                "{d:?}"
            );
        }
    }
    assert!(
        unknown >= 11,
        "{unknown} of 12 unknown faults answered `unknown`"
    );
}

#[test]
fn a_stroke_that_cannot_be_estimated_is_undetermined_not_dropped() {
    let m = model();
    let mut op = simulate(1, &[("normal", 1.0)], 505).remove(0);
    let a0 = op.strokes.open.angle_rad[0];
    op.strokes.open.angle_rad.iter_mut().for_each(|a| *a = a0);
    // The angle frozen, the motor drawing its usual current: a stalled (jammed) door.
    let mut s = Scratch::new();
    let d = m.diagnose_with(&op, &mut s);
    assert_eq!(d.verdict, Verdict::Fault);
    assert_eq!(d.class, "unknown");
    assert_eq!(d.operation_id, op.operation_id);
    let r = d.reason.unwrap();
    assert!(
        r.contains("open stroke stalled") && r.contains("does not move"),
        "{r}"
    );
    // The closing stroke moved and is healthy: nothing to name the fault from.
    assert!(
        d.rules.len() == 1 && d.rules[0].contains("close stroke alone: it looks healthy"),
        "{:?}",
        d.rules
    );
    // A roller fault whose door jams closing: the opening stroke names it.
    let rollers = simulate(4, &[("roller", 1.0)], 507);
    for mut op in rollers {
        let c0 = op.strokes.close.angle_rad[0];
        op.strokes.close.angle_rad.iter_mut().for_each(|a| *a = c0);
        let d = m.diagnose_with(&op, &mut s);
        assert_eq!(d.verdict, Verdict::Fault);
        assert_eq!(d.class, "roller", "{d:?}");
        assert!(
            d.reason
                .as_deref()
                .is_some_and(|r| r.contains("close stroke stalled"))
        );
        assert!(
            d.rules[0].starts_with("open stroke alone: roller"),
            "{:?}",
            d.rules
        );
        // Evaluation (every method) gets the same answer from the signature method.
        let (e, outcomes) = m.diagnose_all_with(&op, &mut s);
        assert_eq!(e, d);
        assert!(
            outcomes
                .iter()
                .any(|o| o.method == Method::Signature && o.class == "roller")
        );
    }
    // No motion and (almost) no drive current: nothing was commanded, nothing judged.
    let kt = m.torque_constant();
    let friction = m.reference_params(op.profile_s)[5] / kt;
    for (k, i) in op.strokes.open.current_a.iter_mut().enumerate() {
        *i = if k % 2 == 0 { 0.4 } else { -0.4 } * friction;
    }
    let d = m.diagnose_with(&op, &mut s);
    assert_eq!(d.verdict, Verdict::Undetermined);
    assert_eq!(d.class, "unknown");
    let r = d.reason.unwrap();
    assert!(
        r.contains("open stroke") && r.contains("does not move") && !r.contains("stalled"),
        "{r}"
    );
    // A malformed operation (NaN current) is undetermined too, with its reason.
    let mut bad = simulate(1, &[("normal", 1.0)], 506).remove(0);
    bad.strokes.close.current_a[7] = f64::NAN;
    let d = m.diagnose_with(&bad, &mut s);
    assert_eq!(d.verdict, Verdict::Undetermined);
    assert!(d.reason.unwrap().contains("close stroke"));
}

#[test]
fn an_untrained_setting_is_interpolated_and_said() {
    let m = model();
    let mut op = simulate(1, &[("normal", 1.0)], 606).remove(0);
    op.profile_s = 3.25;
    let d = m.diagnose_with(&op, &mut Scratch::new());
    assert!(d.reason.unwrap().contains("interpolated"));
    op.profile_s = 6.0;
    let d = m.diagnose_with(&op, &mut Scratch::new());
    assert!(d.reason.unwrap().contains("outside the trained settings"));
}

#[test]
fn training_needs_healthy_operations() {
    let ops = simulate(8, &[("roller", 1.0)], 707);
    let e = TrainConfig::default().fit(&ops).unwrap_err().to_string();
    assert!(e.contains("healthy") && e.contains("at least 10"), "{e}");
    let mut unlabelled = simulate(3, &[("normal", 1.0)], 708);
    unlabelled.iter_mut().for_each(|o| o.label = None);
    let e = TrainConfig::default()
        .fit(&unlabelled)
        .unwrap_err()
        .to_string();
    assert!(e.contains("3 unlabelled"), "{e}");
}

// ---- golden values (tests/fixtures/diagnose/golden.json, make_golden.py) ----

fn golden() -> serde_json::Value {
    fixture("golden.json")
}

/// A JSON file of tests/fixtures/diagnose/.
fn fixture(name: &str) -> serde_json::Value {
    let p = format!(
        "{}/tests/fixtures/diagnose/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The classifier's decision is the golden case's: best class, d², magnitude, every
/// class's d² and score, and the answer.
fn same_decision(d: &doorwatch::diagnose::ClassDecision, case: &serde_json::Value) {
    assert_eq!(d.best as u64, case["best"].as_u64().unwrap(), "{case}");
    close(d.d2, case["d2"].as_f64().unwrap(), 1e-8, "d2");
    close(
        d.magnitude,
        case["magnitude"].as_f64().unwrap(),
        1e-8,
        "magnitude",
    );
    for (k, (d2, score)) in d.per_class.iter().enumerate() {
        let want = |key: &str| case[key][k].as_f64().unwrap();
        close(*d2, want("per_class_d2"), 1e-8, "per-class d2");
        close(*score, want("per_class_score"), 1e-8, "score");
    }
    assert_eq!(d.unknown, case["unknown"].as_bool().unwrap(), "{case}");
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

/// `a` within `rel` of `b` (or within 1e-20 of it: a zero computed two ways).
fn close(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1e-300) || (a - b).abs() <= 1e-20,
        "{what}: {a} vs golden {b} (rel {:e})",
        ((a - b) / b).abs()
    );
}

/// The synthetic stroke of `make_golden.py` (same formulas): a closing-like stroke
/// (decreasing angle) with a 13.7 cycles/stroke friction ripple and a local bump.
fn golden_stroke() -> doorwatch::Stroke {
    use std::f64::consts::PI;
    let (ts, n) = (1e-3, 3000);
    let (t0, tt, a) = (0.1, 2.7, 129.0);
    let (kt, j, al, be) = (0.165, 0.0035, 0.0025, 0.86);
    let mut st = doorwatch::Stroke::default();
    for k in 0..n {
        let t = k as f64 * ts;
        let u = ((t - t0) / tt).clamp(0.0, 1.0);
        let th = a * (u - (2.0 * PI * u).sin() / (2.0 * PI));
        let moving = t > t0 && t < t0 + tt;
        let (v, acc) = if moving {
            (
                a / tt * (1.0 - (2.0 * PI * u).cos()),
                a / (tt * tt) * 2.0 * PI * (2.0 * PI * u).sin(),
            )
        } else {
            (0.0, 0.0)
        };
        let tau = 0.05 * be * (2.0 * PI * 13.7 * th / a).sin()
            + 0.02 * be * (-((th - 40.0) / 2.0).powi(2)).exp();
        let i = (j * acc + al * v + if moving { be + tau } else { 0.0 }) / kt;
        st.time_s.push(t);
        st.angle_rad.push(5.0 - th);
        st.current_a.push(-i);
        st.voltage_v.push(0.0);
    }
    st
}

#[test]
fn signature_bands_match_numpy() {
    let g = golden();
    let s = &g["signature"];
    let stroke = golden_stroke();
    let p = &s["params"];
    let est = StrokeEstimate {
        params: doorwatch::diagnose::StrokeParams {
            j: p["J"].as_f64().unwrap(),
            alpha: p["alpha"].as_f64().unwrap(),
            beta: p["beta"].as_f64().unwrap(),
        },
        diagnostics: Diagnostics {
            solver: Solver::Ls,
            window: Window::Whole,
            lif_window: s["lif_window"].as_u64().unwrap() as usize,
            sample_period_s: s["ts"].as_f64().unwrap(),
            orientation: s["orientation"].as_f64().unwrap(),
            peak_speed: s["peak_speed"].as_f64().unwrap(),
            segments: 1,
            rows: 0,
            start_s: 0.0,
            end_s: 0.0,
            residual_rms: 0.0,
            r2: 1.0,
            condition: 1.0,
            se_j: 0.0,
            se_alpha: 0.0,
            se_beta: 0.0,
            identifiable: true,
        },
    };
    let kt = s["kt"].as_f64().unwrap();
    let sig = Signature::new(SignatureConfig::default()).unwrap();
    let mut out = vec![0.0; sig.len()];
    sig.compute_into(
        &stroke,
        &est,
        kt,
        &mut SignatureScratch::default(),
        &mut out,
    )
    .unwrap();
    let want = floats(&s["bands"]);
    for (k, (a, b)) in out.iter().zip(&want).enumerate() {
        close(*a, *b, 1e-9, &format!("band {k}"));
    }
    // The injected ripple (13.7 cycles per stroke) is the largest band.
    let top = (0..out.len())
        .max_by(|&a, &b| out[a].total_cmp(&out[b]))
        .unwrap();
    let e = sig.edges();
    assert!(
        e[top] <= 13.7 && 13.7 < e[top + 1],
        "top band {top}: {out:?}"
    );
    // Orientation does not matter: the mirrored stroke gives the same bands.
    let mut mirrored = stroke.clone();
    mirrored.angle_rad.iter_mut().for_each(|a| *a = 3.0 - *a);
    mirrored.current_a.iter_mut().for_each(|i| *i = -*i);
    let mut est2 = est;
    est2.diagnostics.orientation = -est.diagnostics.orientation;
    let mut out2 = vec![0.0; sig.len()];
    sig.compute_into(
        &mirrored,
        &est2,
        kt,
        &mut SignatureScratch::default(),
        &mut out2,
    )
    .unwrap();
    for (a, b) in out.iter().zip(&out2) {
        close(*a, *b, 1e-9, "mirrored");
    }
}

/// make_golden.py's signature classifier, fitted by doorwatch on its data.
fn golden_classifier(c: &serde_json::Value) -> doorwatch::diagnose::SignatureClassifier {
    use doorwatch::diagnose::SignatureClassifier;
    use doorwatch::diagnose::classifier::Row;
    let p = c["p"].as_u64().unwrap() as usize;
    let setting = |v: &serde_json::Value| v.as_u64().map(|q| q as usize);
    let hz: Vec<(Option<usize>, Vec<f64>)> = c["healthy"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| (setting(&h["setting"]), floats(&h["z"])))
        .collect();
    let fz: Vec<(String, Option<usize>, Vec<f64>)> = c["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["label"].as_str().unwrap().to_string(),
                setting(&f["setting"]),
                floats(&f["z"]),
            )
        })
        .collect();
    let healthy: Vec<Row<'_>> = hz.iter().map(|(q, z)| Row { setting: *q, z }).collect();
    let faults: Vec<(&str, Row<'_>)> = fz
        .iter()
        .map(|(l, q, z)| (l.as_str(), Row { setting: *q, z }))
        .collect();
    let names: Vec<String> = (0..p).map(|k| format!("x{k}")).collect();
    // make_golden.py's factors: 4 on the whole class scatter (all 5 features here
    // count as offsets; the two blocks' factors are unit-tested in classifier.rs).
    let config = ClassifierConfig {
        class_inflation: 4.0,
        offset_inflation: 4.0,
        ..ClassifierConfig::default()
    };
    SignatureClassifier::fit(&config, names, &floats(&c["settings"]), &healthy, &faults).unwrap()
}

#[test]
fn classifier_fit_and_decisions_match_numpy() {
    let g = golden();
    let c = &g["classifier"];
    let setting = |v: &serde_json::Value| v.as_u64().map(|q| q as usize);
    let model = golden_classifier(c);
    // The fitted tables.
    let fitted = serde_json::to_value(&model).unwrap();
    let cmp = |a: &serde_json::Value, b: &serde_json::Value, what: &str| {
        for (k, (x, y)) in floats(a).iter().zip(floats(b)).enumerate() {
            close(*x, y, 1e-10, &format!("{what}[{k}]"));
        }
    };
    cmp(&fitted["correlation"], &c["correlation"], "correlation");
    for (q, sp) in c["spreads"].as_array().unwrap().iter().enumerate() {
        cmp(&fitted["spreads"][q]["mean"], &sp["mean"], "spread mean");
        cmp(&fitted["spreads"][q]["sd"], &sp["sd"], "spread sd");
    }
    for (k, cl) in c["classes"].as_array().unwrap().iter().enumerate() {
        assert_eq!(fitted["classes"][k]["name"], cl["name"]);
        cmp(
            &fitted["classes"][k]["direction"],
            &cl["direction"],
            "direction",
        );
        cmp(&fitted["classes"][k]["scatter"], &cl["scatter"], "scatter");
        cmp(
            &fitted["classes"][k]["training_magnitude"],
            &cl["training_magnitude"],
            "magnitudes",
        );
    }
    close(
        model.threshold(),
        c["threshold"].as_f64().unwrap(),
        1e-9,
        "threshold",
    );
    // The decisions.
    for case in c["cases"].as_array().unwrap() {
        let z = floats(&case["z"]);
        let d = model.classify(&z, setting(&case["setting"])).unwrap();
        same_decision(&d, case);
    }
    // The golden cases exercise both answers.
    let unknowns = c["cases"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|x| x["unknown"].as_bool().unwrap())
        .count();
    assert!(unknowns >= 1 && unknowns < c["cases"].as_array().unwrap().len());
}

#[test]
fn every_method_answers_for_evaluation() {
    let m = model();
    let ops = simulate(6, &[("roller", 1.0), ("nut", 1.0)], 808);
    let mut s = Scratch::new();
    for op in &ops {
        let (d, outcomes) = m.diagnose_all_with(op, &mut s);
        assert_eq!(d.verdict, Verdict::Fault, "{d:?}");
        let methods: Vec<Method> = outcomes.iter().map(|o| o.method).collect();
        assert_eq!(methods, m.methods());
        let sig = outcomes
            .iter()
            .find(|o| o.method == Method::Signature)
            .unwrap();
        assert_eq!(sig.class, d.class);
        assert!(op.strokes.get(Direction::Open).len() > 100);
    }
}

/// The directional test's filters, held-out scale, limit and scores against numpy
/// refitting the covariance on every n − 1 rows (`tests/fixtures/diagnose/
/// make_directional.py` → `directional.json`; three cases, scales 1.07, 1.60, 2.44).
#[test]
fn directional_test_matches_numpy_refits() {
    use doorwatch::diagnose::DirectionalTest;
    let doc = fixture("directional.json");
    let six = |v: &serde_json::Value| -> [f64; 6] {
        let f = floats(v);
        std::array::from_fn(|j| f[j])
    };
    for c in doc["cases"].as_array().unwrap() {
        let rows: Vec<[f64; 6]> = c["train"].as_array().unwrap().iter().map(six).collect();
        let dirs: Vec<(String, [f64; 6])> = c["directions"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), six(v)))
            .collect();
        let label = format!("n = {}", rows.len());
        let t = DirectionalTest::fit(&rows, &dirs, c["alpha"].as_f64().unwrap()).unwrap();
        close(
            t.scale,
            c["scale"].as_f64().unwrap(),
            1e-9,
            &format!("{label} scale"),
        );
        close(
            t.limit,
            c["limit"].as_f64().unwrap(),
            1e-9,
            &format!("{label} limit"),
        );
        for d in &t.directions {
            let want = floats(&c["weights"][&d.class]);
            for (a, b) in d.weights.iter().zip(&want) {
                close(*a, *b, 1e-8, &format!("{label} weights of {}", d.class));
            }
        }
        for s in c["scores"].as_array().unwrap() {
            let got = t.score(&six(&s["z"]));
            close(
                got.t,
                s["t"].as_f64().unwrap(),
                1e-8,
                &format!("{label} score"),
            );
            assert_eq!(
                t.directions[got.direction].class,
                s["class"].as_str().unwrap()
            );
        }
    }
}

/// The directional test detects small faults along the trained directions that SPE and
/// T² let pass, says so in `reason`, and never takes an alarm away; on healthy operations
/// it adds at most one alarm in 60.
#[test]
fn the_directional_test_catches_small_trained_faults_the_pca_misses() {
    let m = model();
    let off = crate::without_directional(m);
    let mut s = Scratch::new();
    let faults = simulate_at(60, &[("roller", 1.0), ("nut", 1.0)], [0.03, 0.12], 505);
    let (mut on_faults, mut off_faults) = (0, 0);
    for op in &faults {
        let (a, b) = (m.diagnose_with(op, &mut s), off.diagnose_with(op, &mut s));
        on_faults += usize::from(a.verdict == Verdict::Fault);
        off_faults += usize::from(b.verdict == Verdict::Fault);
        if b.verdict == Verdict::Fault {
            assert_eq!(a.verdict, Verdict::Fault, "{}", op.operation_id);
        } else if a.verdict == Verdict::Fault {
            let r = a.reason.as_deref().unwrap_or("");
            assert!(r.contains("directional test along"), "{r}");
            assert!(a.spe.unwrap() <= a.limits.spe && a.t2.unwrap() <= a.limits.t2);
        }
    }
    assert!(
        on_faults > off_faults,
        "detected with the test {on_faults}, without {off_faults} of {}",
        faults.len()
    );
    let healthy = simulate_at(60, &[("normal", 1.0)], [0.5, 1.0], 606);
    let extra = healthy
        .iter()
        .filter(|op| {
            m.diagnose_with(op, &mut s).verdict == Verdict::Fault
                && off.diagnose_with(op, &mut s).verdict != Verdict::Fault
        })
        .count();
    assert!(
        extra <= 1,
        "{extra} healthy operations alarmed by the test alone"
    );
}

/// The classifier marginalised to subsets of its features (the class of a stalled
/// operation from its moving stroke) against numpy on the kept rows and columns
/// (`tests/fixtures/diagnose/make_marginal.py` → `marginal.json`: make_golden.py's
/// classifier, 6 cases × 3 subsets), and with every feature kept, the full decision.
#[test]
fn marginal_classifier_matches_numpy_and_the_full_model() {
    let g = golden();
    let model = golden_classifier(&g["classifier"]);
    let setting = |v: &serde_json::Value| v.as_u64().map(|q| q as usize);
    let doc = fixture("marginal.json");
    let mut unknown = 0;
    for case in doc["cases"].as_array().unwrap() {
        let keep: Vec<usize> = floats(&case["keep"]).iter().map(|&k| k as usize).collect();
        let (d, healthy) = model
            .classify_marginal(&floats(&case["z"]), &keep, setting(&case["setting"]))
            .expect("a decision");
        same_decision(&d, case);
        close(
            healthy,
            case["d2_healthy"].as_f64().unwrap(),
            1e-8,
            "healthy d2",
        );
        close(
            model.marginal_threshold(keep.len()).unwrap(),
            case["threshold"].as_f64().unwrap(),
            1e-9,
            "threshold",
        );
        unknown += usize::from(d.unknown);
    }
    assert!(unknown >= 1 && unknown < doc["cases"].as_array().unwrap().len());
    // Every feature kept: the full model's decision.
    for case in g["classifier"]["cases"].as_array().unwrap() {
        let z = floats(&case["z"]);
        let q = setting(&case["setting"]);
        let all: Vec<usize> = (0..z.len()).collect();
        let (m, _) = model.classify_marginal(&z, &all, q).unwrap();
        let f = model.classify(&z, q).unwrap();
        assert_eq!((m.best, m.unknown), (f.best, f.unknown));
        close(m.d2, f.d2, 1e-9, "d2");
        close(m.magnitude, f.magnitude, 1e-9, "magnitude");
    }
    // Bad subsets: none, out of range, or not matched by the values.
    let z = [0.1, 0.2];
    assert!(model.classify_marginal(&z, &[], None).is_none());
    assert!(model.classify_marginal(&z, &[0, 9], None).is_none());
    assert!(model.classify_marginal(&z, &[0], None).is_none());
}
