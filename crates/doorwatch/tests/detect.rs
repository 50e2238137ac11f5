//! Integration tests: `detect` — golden values from numpy/scipy
//! (`tests/fixtures/pca/make_golden.py`), properties, edge cases.

use doorwatch::detect::{
    self, AlarmRule, Components, DetectError, PcaConfig, PcaModel, Persistence, SpeLimit,
    Statistic, T2Limit, ZeroVariance, limits,
};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::path::PathBuf;
use std::sync::OnceLock;

const TOL: f64 = 1e-9;

fn fixture_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pca")
}

fn golden() -> &'static Value {
    static G: OnceLock<Value> = OnceLock::new();
    G.get_or_init(|| {
        let text =
            std::fs::read_to_string(fixture_dir().join("golden.json")).expect("read golden.json");
        serde_json::from_str(&text).expect("parse golden.json")
    })
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn fv(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

fn matrix(v: &Value) -> (Vec<f64>, usize) {
    let rows = v.as_array().expect("rows");
    let m = rows[0].as_array().expect("row").len();
    (rows.iter().flat_map(fv).collect(), m)
}

/// Relative error `|a − b| / |b|` (absolute when `b == 0`).
fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        a.abs()
    } else {
        (a - b).abs() / b.abs()
    }
}

static WORST: std::sync::Mutex<(f64, String)> = std::sync::Mutex::new((0.0, String::new()));

fn track(what: &str, a: f64, b: f64) {
    let r = rel(a, b);
    let mut w = WORST.lock().unwrap_or_else(|e| e.into_inner());
    if r > w.0 {
        *w = (r, what.to_string());
    }
}

#[track_caller]
fn close(what: &str, a: f64, b: f64) {
    assert!(a.is_finite(), "{what}: got {a}");
    track(what, a, b);
    assert!(
        rel(a, b) <= TOL,
        "{what}: got {a}, golden {b}, relative error {:e}",
        rel(a, b)
    );
}

/// Per-entry relative error ≤ 1e-9; only entries below 1e-14 of the vector's largest
/// (round-off zeros, e.g. the contribution of a variable that cannot move the index) are
/// held to an absolute error of 1e-12 × the largest entry instead.
#[track_caller]
fn close_vec(what: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{what}: length");
    let big = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (i, (&x, &y)) in a.iter().zip(b).enumerate() {
        assert!(x.is_finite(), "{what}[{i}]: got {x}");
        if y.abs() < 1e-14 * big {
            assert!(
                (x - y).abs() <= 1e-12 * big,
                "{what}[{i}]: got {x}, golden {y} (tiny entry)"
            );
        } else {
            track(what, x, y);
            assert!(
                rel(x, y) <= TOL,
                "{what}[{i}]: got {x}, golden {y}, relative error {:e}",
                rel(x, y)
            );
        }
    }
}

fn data_set(name: &str) -> (Vec<String>, Vec<f64>, Vec<f64>) {
    let d = &golden()["data"][name];
    let names = d["names"]
        .as_array()
        .expect("names")
        .iter()
        .map(|s| s.as_str().expect("name").to_string())
        .collect();
    (names, matrix(&d["train"]).0, matrix(&d["test"]).0)
}

fn case_config(c: &Value) -> PcaConfig {
    serde_json::from_value(c["config"].clone()).expect("golden config parses as PcaConfig")
}

#[test]
fn golden_cases_agree_with_numpy_scipy() {
    let cases = golden()["cases"].as_array().expect("cases");
    assert!(cases.len() >= 10);
    for c in cases {
        let name = c["name"].as_str().expect("name");
        let cfg = case_config(c);
        let label = format!("{name} {}", cfg.components);
        let (names, train, test) = data_set(name);
        let model = cfg
            .fit(&train, &names)
            .unwrap_or_else(|e| panic!("{label}: {e}"));
        let m = names.len();

        assert_eq!(
            model.components(),
            c["components"].as_u64().expect("l") as usize,
            "{label}: l"
        );
        close_vec(
            &format!("{label} eigenvalues"),
            model.eigenvalues(),
            &fv(&c["eigenvalues"]),
        );
        close_vec(&format!("{label} mean"), model.mean(), &fv(&c["mean"]));
        close_vec(&format!("{label} std"), model.std(), &fv(&c["std"]));
        for (k, g) in c["loadings"]
            .as_array()
            .expect("loadings")
            .iter()
            .enumerate()
        {
            let g = fv(g);
            assert_eq!(g.len(), m);
            for (i, (a, b)) in model.loadings()[k].iter().zip(&g).enumerate() {
                assert!(
                    (a - b).abs() <= TOL,
                    "{label} loading {k},{i}: {a} vs {b} (sign convention?)"
                );
            }
        }
        let gv = c["vre"].as_array().expect("vre");
        assert_eq!(model.vre().len(), gv.len());
        for (a, b) in model.vre().iter().zip(gv) {
            match (a, b.as_f64()) {
                (Some(a), Some(b)) => close(&format!("{label} vre"), *a, b),
                (None, None) => {}
                other => panic!("{label} vre: {other:?}"),
            }
        }

        // SPE limits: both methods on the model's residual eigenvalues, and the one in force.
        let alpha = cfg.alpha;
        let l = model.components();
        let residual = &model.eigenvalues()[l..];
        let gs = &c["spe"];
        let det = model.limit_details();
        for (i, t) in det.spe.theta.iter().enumerate() {
            close(&format!("{label} theta{}", i + 1), *t, f(&gs["theta"][i]));
        }
        close(&format!("{label} h0"), det.spe.h0, f(&gs["h0"]));
        close(
            &format!("{label} c_alpha"),
            det.spe.c_alpha,
            f(&gs["c_alpha"]),
        );
        close(&format!("{label} box g"), det.spe.box_g, f(&gs["box_g"]));
        close(&format!("{label} box h"), det.spe.box_h, f(&gs["box_h"]));
        close(
            &format!("{label} box limit"),
            limits::spe_limit_box(residual, alpha).expect("box"),
            f(&gs["box"]),
        );
        match gs["jm"].as_f64() {
            Some(jm) => close(
                &format!("{label} jm limit"),
                limits::spe_limit_jm(residual, alpha).expect("jm"),
                jm,
            ),
            None => assert!(
                limits::spe_limit_jm(residual, alpha).is_err(),
                "{label}: jm should be undefined"
            ),
        }
        assert_eq!(
            det.spe.method.as_str(),
            c["spe_limit_method"].as_str().expect("method"),
            "{label}"
        );
        assert_eq!(
            det.spe.fallback,
            cfg.spe_limit == SpeLimit::Jm && det.spe.method == SpeLimit::Box
        );
        for method in T2Limit::ALL {
            let v = limits::t2_limit(l, model.n_train(), alpha, *method).expect("t2");
            close(
                &format!("{label} t2 {method}"),
                v,
                f(&c["t2"][method.as_str()]),
            );
        }
        let lim = model.limits();
        close(
            &format!("{label} limit spe"),
            lim.spe,
            f(&c["limits"]["spe"]),
        );
        close(&format!("{label} limit t2"), lim.t2, f(&c["limits"]["t2"]));
        close(
            &format!("{label} limit phi"),
            lim.phi,
            f(&c["limits"]["phi"]),
        );
        close(&format!("{label} phi g"), det.phi.g, f(&c["phi_g"]));
        close(&format!("{label} phi h"), det.phi.h, f(&c["phi_h"]));

        // Per-row statistics and contributions.
        let scores = model.score_batch_full(&test).expect("score");
        let rows = c["rows"].as_array().expect("rows");
        assert_eq!(scores.len(), rows.len());
        for (r, (s, g)) in scores.iter().zip(rows).enumerate() {
            let lr = format!("{label} row {r}");
            close(&format!("{lr} spe"), s.stats.spe, f(&g["spe"]));
            close(&format!("{lr} t2"), s.stats.t2, f(&g["t2"]));
            close(&format!("{lr} phi"), s.stats.phi, f(&g["phi"]));
            assert_eq!(
                s.stats.fault,
                g["fault"].as_bool().expect("fault"),
                "{lr} fault"
            );
            close_vec(
                &format!("{lr} spe contributions"),
                &s.contributions.spe,
                &fv(&g["spe_contributions"]),
            );
            close_vec(
                &format!("{lr} spe rbc"),
                &s.contributions.spe_rbc,
                &fv(&g["spe_rbc"]),
            );
            close_vec(
                &format!("{lr} t2 rbc"),
                &s.contributions.t2_rbc,
                &fv(&g["t2_rbc"]),
            );
            close_vec(
                &format!("{lr} phi rbc"),
                &s.contributions.phi_rbc,
                &fv(&g["phi_rbc"]),
            );
            assert_eq!(
                s.contributions.basis.as_str(),
                g["basis"].as_str().expect("basis"),
                "{lr} basis"
            );
            // The top contributor: the golden one, or one whose RBC ties with it to 1e-9
            // (with one residual direction every SPE RBC is the same number).
            let v = s.contributions.basis_rbc();
            let gtop = names
                .iter()
                .position(|n| n == g["top_contributor"].as_str().expect("top"))
                .expect("name");
            assert!(
                s.top_contributor == names[gtop] || rel(v[s.contributions.top], v[gtop]) <= TOL,
                "{lr} top contributor {} vs golden {}",
                s.top_contributor,
                names[gtop]
            );
        }
    }
    let w = WORST.lock().unwrap_or_else(|e| e.into_inner());
    eprintln!(
        "worst relative error against numpy/scipy: {:e} ({})",
        w.0, w.1
    );
}

#[test]
fn golden_limit_functions_agree_with_scipy() {
    for c in golden()["spe_limit_cases"].as_array().expect("spe cases") {
        let res = fv(&c["residual"]);
        let alpha = f(&c["alpha"]);
        let t = limits::thetas(&res);
        close("h0", limits::h0(t), f(&c["h0"]));
        close(
            "c_alpha",
            limits::c_alpha(alpha).expect("c"),
            f(&c["c_alpha"]),
        );
        close(
            "box",
            limits::spe_limit_box(&res, alpha).expect("box"),
            f(&c["box"]),
        );
        let auto = limits::spe_limit(&res, alpha, SpeLimit::Jm).expect("spe limit");
        match c["jm"].as_f64() {
            Some(jm) => {
                close("jm", limits::spe_limit_jm(&res, alpha).expect("jm"), jm);
                assert!(!auto.fallback);
                close("jm (auto)", auto.limit, jm);
            }
            None => {
                assert!(limits::spe_limit_jm(&res, alpha).is_err());
                assert!(auto.fallback && auto.method == SpeLimit::Box);
                close("box (fallback)", auto.limit, f(&c["box"]));
            }
        }
    }
    for c in golden()["t2_limit_cases"].as_array().expect("t2 cases") {
        let (l, n) = (
            c["l"].as_u64().expect("l") as usize,
            c["n"].as_u64().expect("n") as usize,
        );
        let alpha = f(&c["alpha"]);
        for method in T2Limit::ALL {
            let v = limits::t2_limit(l, n, alpha, *method).expect("t2");
            close(
                &format!("t2 {method} l={l} n={n}"),
                v,
                f(&c[method.as_str()]),
            );
        }
    }
}

/// The committed fixture is what the committed script writes.
/// A row's top contributor is an argmax: where contributions tie (every T² RBC is T² when
/// all components are kept) the last bits, which differ between CPUs' BLAS kernels, pick
/// the name. Where the script's fresh run names another variable than the golden file
/// and the two contributions tie to 1e-12 in the fresh row, the golden name is put in
/// its place; any other difference is left for the comparison to report.
fn accept_tied_tops(golden: &Value, fresh: &mut Value) {
    let Some(cases) = fresh["cases"].as_array_mut() else {
        return;
    };
    for (c, case) in cases.iter_mut().enumerate() {
        let g = &golden["cases"][c];
        let names: Vec<&str> = golden["data"][g["name"].as_str().unwrap_or("")]["names"]
            .as_array()
            .map(|a| a.iter().filter_map(Value::as_str).collect())
            .unwrap_or_default();
        let Some(rows) = case["rows"].as_array_mut() else {
            continue;
        };
        for (r, row) in rows.iter_mut().enumerate() {
            let (gt, ft) = (&g["rows"][r]["top_contributor"], &row["top_contributor"]);
            if gt == ft {
                continue;
            }
            let basis = row["basis"].as_str().unwrap_or("");
            let v = fv(&row[format!("{basis}_rbc").as_str()]);
            let at = |t: &Value| names.iter().position(|n| Some(*n) == t.as_str());
            if let (Some(i), Some(j)) = (at(gt), at(ft))
                && rel(v[i], v[j]) <= 1e-12
            {
                row["top_contributor"] = gt.clone();
            }
        }
    }
}

#[test]
fn golden_fixture_is_reproduced_by_its_script() {
    let py = std::env::var("DOORWATCH_PYTHON").unwrap_or_else(|_| {
        panic!("DOORWATCH_PYTHON is not set: point it at a Python with tools/requirements.txt (e.g. .venv/bin/python)")
    });
    assert!(
        std::path::Path::new(&py).exists(),
        "DOORWATCH_PYTHON={py} does not exist"
    );
    let out =
        std::env::temp_dir().join(format!("doorwatch-pca-golden-{}.json", std::process::id()));
    let status = std::process::Command::new(&py)
        .arg(fixture_dir().join("make_golden.py"))
        .arg(&out)
        .status()
        .expect("run make_golden.py");
    assert!(status.success(), "make_golden.py failed");
    let mut fresh: Value =
        serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("parse");
    let _ = std::fs::remove_file(&out);
    accept_tied_tops(golden(), &mut fresh);
    fn same(a: &Value, b: &Value, path: &str) {
        match (a, b) {
            (Value::Number(x), Value::Number(y)) => {
                let (x, y) = (x.as_f64().expect("x"), y.as_f64().expect("y"));
                // 1e-10: the near-degenerate case's VRE moves by 2e-12 between CPUs
                // (BLAS kernels); the implementation is held to TOL = 1e-9 of it.
                assert!(
                    rel(x, y) <= 1e-10 || (x - y).abs() <= 1e-15,
                    "{path}: {x} vs {y}"
                );
            }
            (Value::Array(x), Value::Array(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (i, (p, q)) in x.iter().zip(y).enumerate() {
                    same(p, q, &format!("{path}[{i}]"));
                }
            }
            (Value::Object(x), Value::Object(y)) => {
                assert_eq!(x.len(), y.len(), "{path}");
                for (k, p) in x {
                    if k != "generator" {
                        same(p, &y[k], &format!("{path}.{k}"));
                    }
                }
            }
            _ => assert_eq!(a, b, "{path}"),
        }
    }
    same(golden(), &fresh, "golden");
}

// ---------------------------------------------------------------- properties

/// `n × m` correlated data from a seed: two latent factors plus noise, per-column scale
/// and offset.
fn random_data(seed: u64, n: usize, m: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let w: Vec<f64> = (0..2 * m).map(|_| rng.random_range(-1.0..1.0)).collect();
    let scale: Vec<f64> = (0..m)
        .map(|_| 10f64.powf(rng.random_range(-3.0..2.0)))
        .collect();
    let offset: Vec<f64> = (0..m).map(|_| rng.random_range(-5.0..5.0)).collect();
    let mut out = Vec::with_capacity(n * m);
    for _ in 0..n {
        let f1: f64 = rng.random_range(-1.7..1.7);
        let f2: f64 = rng.random_range(-1.7..1.7);
        for j in 0..m {
            let noise: f64 = rng.random_range(-0.5..0.5);
            out.push(offset[j] + scale[j] * (w[2 * j] * f1 + w[2 * j + 1] * f2 + noise));
        }
    }
    out
}

fn names(m: usize) -> Vec<String> {
    (0..m).map(|i| format!("x{i}")).collect()
}

fn z_of(model: &PcaModel, x: &[f64]) -> Vec<f64> {
    x.iter()
        .zip(model.mean())
        .zip(model.std())
        .map(|((v, mu), s)| (v - mu) / s)
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// Σ T² over the training rows = l (N − 1); SPE + ‖Pᵀz‖² = ‖z‖²; Σ e_i² = SPE.
    #[test]
    fn training_t2_sums_to_l_n_minus_1_and_energy_splits(
        seed in any::<u64>(), n in 12usize..80, m in 3usize..9, l in 1usize..3,
    ) {
        let data = random_data(seed, n, m);
        let cfg = PcaConfig { components: Components::Fixed(l), ..PcaConfig::default() };
        let model = cfg.fit(&data, &names(m)).expect("fit");
        let scores = model.score_batch_full(&data).expect("score");
        let sum_t2: f64 = scores.iter().map(|s| s.stats.t2).sum();
        let want = (l * (n - 1)) as f64;
        prop_assert!((sum_t2 - want).abs() <= 1e-9 * want, "Σ T² = {sum_t2}, l(N−1) = {want}");
        let sum_z2: f64 = data.chunks(m).map(|x| z_of(&model, x).iter().map(|z| z * z).sum::<f64>()).sum();
        let want_z2 = (m * (n - 1)) as f64;
        prop_assert!((sum_z2 - want_z2).abs() <= 1e-9 * want_z2);
        for (x, s) in data.chunks(m).zip(&scores) {
            let z = z_of(&model, x);
            let z2: f64 = z.iter().map(|v| v * v).sum();
            let pc: f64 = (0..l)
                .map(|k| z.iter().zip(&model.loadings()[k]).map(|(a, b)| a * b).sum::<f64>().powi(2))
                .sum();
            prop_assert!((s.stats.spe + pc - z2).abs() <= 1e-10 * z2.max(1.0), "SPE {} + {pc} ≠ {z2}", s.stats.spe);
            let sc: f64 = s.contributions.spe.iter().sum();
            prop_assert!((sc - s.stats.spe).abs() <= 1e-12 * s.stats.spe.max(1e-300) + 1e-300);
            prop_assert!(s.stats.spe >= 0.0 && s.stats.t2 >= 0.0 && s.stats.phi.is_finite());
        }
    }

    /// Standardization makes the statistics invariant to positive per-column scaling and
    /// shifts of the data (training and scored alike).
    #[test]
    fn statistics_are_invariant_to_column_units(seed in any::<u64>(), k in 0.001f64..1000.0, shift in -100.0f64..100.0) {
        let (n, m) = (40, 5);
        let data = random_data(seed, n, m);
        let test = random_data(seed ^ 0x5eed, 6, m);
        let rescale = |d: &[f64]| -> Vec<f64> {
            d.iter().enumerate().map(|(i, v)| if i % m == 1 { v * k + shift } else { *v }).collect()
        };
        let cfg = PcaConfig { components: Components::Fixed(2), ..PcaConfig::default() };
        let a = cfg.fit(&data, &names(m)).expect("fit").score_batch(&test).expect("score");
        let b = cfg.fit(&rescale(&data), &names(m)).expect("fit").score_batch(&rescale(&test)).expect("score");
        for (x, y) in a.iter().zip(&b) {
            prop_assert!(rel(y.spe, x.spe) <= 1e-8 && rel(y.t2, x.t2) <= 1e-8, "{x:?} vs {y:?}");
        }
    }
}

#[test]
fn sorted_eigenvalues_signed_loadings_and_trace() {
    let data = random_data(7, 50, 6);
    let model = PcaConfig::default().fit(&data, &names(6)).expect("fit");
    let ev = model.eigenvalues();
    assert!(ev.windows(2).all(|w| w[0] >= w[1]), "{ev:?}");
    let trace: f64 = ev.iter().sum();
    assert!(
        (trace - 6.0).abs() < 1e-12,
        "trace of a correlation matrix is m: {trace}"
    );
    for v in model.loadings() {
        let big = v
            .iter()
            .copied()
            .fold(0.0f64, |a, x| if x.abs() > a.abs() { x } else { a });
        assert!(big > 0.0, "largest entry positive: {v:?}");
    }
    let cum = model.cumulative_variance();
    let l = model.components();
    assert!(
        cum[l - 1] >= 0.9 && (l == 1 || cum[l - 2] < 0.9),
        "cpv:0.9 picks the smallest l: {cum:?} l={l}"
    );
}

#[test]
fn scoring_is_allocation_free_api_consistent_and_deterministic() {
    let data = random_data(11, 60, 6);
    let model = PcaConfig::default().fit(&data, &names(6)).expect("fit");
    let again = PcaConfig::default().fit(&data, &names(6)).expect("fit");
    assert_eq!(model.to_json(), again.to_json(), "same data, same bytes");
    let mut scratch = model.scratch();
    let mut contrib = model.contributions_buffer();
    let batch = model.score_batch(&data).expect("batch");
    for (x, b) in data.chunks(6).zip(&batch) {
        let s = model.score_into(x, &mut scratch).expect("score");
        assert_eq!(&s, b);
        let s2 = model
            .score_with_contributions_into(x, &mut scratch, &mut contrib)
            .expect("score");
        assert_eq!(&s2, b);
        let full = model.score(x).expect("score");
        assert_eq!(full.contributions, contrib);
        assert_eq!(full.top_contributor, model.variables()[contrib.top]);
    }
}

#[test]
fn model_json_round_trips_and_is_validated() {
    let data = random_data(3, 40, 4);
    let model = PcaConfig {
        components: Components::Fixed(2),
        ..PcaConfig::default()
    }
    .fit(&data, &names(4))
    .expect("fit");
    let json = model.to_json();
    let back = PcaModel::from_json(&json).expect("reload");
    assert_eq!(back, model);
    let v: Value = serde_json::from_str(&json).expect("json");
    assert_eq!(v["format"], detect::FORMAT);
    assert_eq!(v["format_version"], detect::FORMAT_VERSION);
    assert_eq!(v["components"], 2);
    for key in ["spe", "t2", "phi"] {
        assert!(v["limits"][key].as_f64().expect("limit") > 0.0);
    }

    let edit = |f: &dyn Fn(&mut Value)| {
        let mut v: Value = serde_json::from_str(&json).expect("json");
        f(&mut v);
        PcaModel::from_json(&v.to_string())
    };
    let err = edit(&|v| v["format_version"] = 99.into()).expect_err("future version");
    assert!(err.to_string().contains("format_version"), "{err}");
    assert!(err.to_string().contains("versions 1 to 2"), "{err}");
    // A version-1 file (before the leave-one-out SPE scale) still reads.
    let v1 = edit(&|v| v["format_version"] = 1.into()).expect("version 1 reads");
    assert_eq!(v1.limits(), model.limits());
    let err = edit(&|v| v["format_version"] = 0.into()).expect_err("version 0");
    assert!(err.to_string().contains("format_version` 0"), "{err}");
    let err = edit(&|v| v["components"] = 4.into()).expect_err("l = m");
    assert!(err.to_string().contains("components"), "{err}");
    let err = edit(&|v| v["mean"] = serde_json::json!([0.0, 1.0])).expect_err("short mean");
    assert!(err.to_string().contains("mean"), "{err}");
    let err = edit(&|v| v["loadings"][0][0] = 5.0.into()).expect_err("not orthonormal");
    assert!(err.to_string().contains("orthonormal"), "{err}");
    let err = edit(&|v| v["limits"]["spe"] = (-1.0).into()).expect_err("negative limit");
    assert!(err.to_string().contains("limits"), "{err}");
    assert!(PcaModel::from_json("{}").is_err());
    assert!(PcaModel::from_json("not json").is_err());
}

#[test]
fn a_model_never_reestimates_limits_on_scored_data() {
    let model = PcaConfig::default()
        .fit(&random_data(5, 50, 5), &names(5))
        .expect("fit");
    let before = model.limits();
    let shifted: Vec<f64> = random_data(6, 200, 5)
        .iter()
        .map(|v| v * 3.0 + 1.0)
        .collect();
    let s = model.score_batch(&shifted).expect("score");
    assert_eq!(model.limits(), before);
    assert!(
        s.iter().filter(|s| s.fault).count() > 100,
        "a shifted process is flagged"
    );
}

#[test]
fn alarm_rules_follow_their_definitions() {
    let data = random_data(21, 60, 6);
    let test = random_data(22, 300, 6)
        .iter()
        .map(|v| v * 1.6)
        .collect::<Vec<_>>();
    for rule in AlarmRule::ALL {
        let model = PcaConfig {
            rule: *rule,
            ..PcaConfig::default()
        }
        .fit(&data, &names(6))
        .expect("fit");
        let lim = model.limits();
        for s in model.score_batch(&test).expect("score") {
            assert_eq!(s.spe_exceeded, s.spe > lim.spe);
            assert_eq!(s.t2_exceeded, s.t2 > lim.t2);
            assert_eq!(s.phi_exceeded, s.phi > lim.phi);
            let want = match rule {
                AlarmRule::Spe => s.spe_exceeded,
                AlarmRule::SpeOrT2 => s.spe_exceeded || s.t2_exceeded,
                AlarmRule::Phi => s.phi_exceeded,
            };
            assert_eq!(s.fault, want, "{rule}");
        }
    }
}

/// On healthy data from the training distribution, the false-alarm rate of each statistic
/// is near 1 − α (a loose statistical check with a fixed seed).
#[test]
fn false_alarm_rates_are_near_one_minus_alpha() {
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let m = 5;
    let mix = [
        [1.0, 0.5, 0.0, 0.2, 0.7],
        [0.0, 1.0, 0.8, -0.3, 0.1],
        [0.3, 0.0, 0.2, 1.0, -0.6],
    ];
    let mut draw = |n: usize| -> Vec<f64> {
        let mut out = Vec::with_capacity(n * m);
        for _ in 0..n {
            let g: Vec<f64> = (0..3 + m)
                .map(|_| rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng))
                .collect();
            for j in 0..m {
                out.push((0..3).map(|k| mix[k][j] * g[k]).sum::<f64>() + 0.3 * g[3 + j]);
            }
        }
        out
    };
    let train = draw(2000);
    let test = draw(20000);
    let model = PcaConfig {
        components: Components::Fixed(3),
        alpha: 0.95,
        ..PcaConfig::default()
    }
    .fit(&train, &names(m))
    .expect("fit");
    let s = model.score_batch(&test).expect("score");
    let rate = |f: &dyn Fn(&detect::Stats) -> bool| {
        s.iter().filter(|x| f(x)).count() as f64 / s.len() as f64
    };
    for (what, r) in [
        ("SPE", rate(&|x| x.spe_exceeded)),
        ("T²", rate(&|x| x.t2_exceeded)),
        ("φ", rate(&|x| x.phi_exceeded)),
    ] {
        assert!(
            (0.03..0.07).contains(&r),
            "{what} false-alarm rate {r} at α = 0.95"
        );
    }
}

#[test]
fn contributions_point_at_the_faulty_variable() {
    let m = 6;
    let data = random_data(31, 80, m);
    let model = PcaConfig {
        components: Components::Fixed(2),
        rule: AlarmRule::Spe,
        ..PcaConfig::default()
    }
    .fit(&data, &names(m))
    .expect("fit");
    let x = model.mean().to_vec();
    for j in 0..m {
        let mut y = x.clone();
        y[j] += 8.0 * model.std()[j];
        let s = model.score(&y).expect("score");
        assert!(s.stats.fault, "an 8σ sensor bias on x{j} is detected");
        assert_eq!(s.contributions.basis, Statistic::Spe);
        assert_eq!(
            s.top_contributor,
            format!("x{j}"),
            "RBC isolates a single-sensor bias: {:?}",
            s.contributions.spe_rbc
        );
    }
    let s = model.score(&x).expect("score");
    assert_eq!(s.stats.spe, 0.0);
    assert_eq!(s.stats.t2, 0.0);
}

// ---------------------------------------------------------------- edge cases

#[test]
fn too_few_rows_is_an_error() {
    let data = random_data(1, 4, 5);
    let err = PcaConfig {
        components: Components::Fixed(3),
        ..PcaConfig::default()
    }
    .fit(&data, &names(5))
    .expect_err("N = l + 1");
    assert!(
        matches!(
            err,
            DetectError::TooFewRows {
                rows: 4,
                components: 3
            }
        ),
        "{err}"
    );
    assert!(err.to_string().contains("at least 5 rows"), "{err}");
    let err = PcaConfig::default()
        .fit(&data[..5], &names(5))
        .expect_err("one row");
    assert!(
        matches!(err, DetectError::TooFewRows { rows: 1, .. }),
        "{err}"
    );
    // N = l + 2 is the smallest that works.
    PcaConfig {
        components: Components::Fixed(2),
        ..PcaConfig::default()
    }
    .fit(&data, &names(5))
    .expect("N = l + 2 fits");
}

#[test]
fn zero_variance_columns_error_or_are_dropped_with_a_warning() {
    let mut data = random_data(2, 30, 5);
    for r in 0..30 {
        data[r * 5 + 2] = 4.25;
    }
    let err = PcaConfig::default()
        .fit(&data, &names(5))
        .expect_err("constant column");
    assert!(
        matches!(&err, DetectError::ZeroVariance { variables } if variables == &["x2"]),
        "{err}"
    );
    assert!(
        err.to_string().contains("x2") && err.to_string().contains("drop"),
        "{err}"
    );

    let cfg = PcaConfig {
        zero_variance: ZeroVariance::Drop,
        components: Components::Fixed(2),
        ..PcaConfig::default()
    };
    let model = cfg.fit(&data, &names(5)).expect("drop");
    assert_eq!(model.variables(), ["x0", "x1", "x3", "x4"]);
    assert_eq!(model.input_variables().len(), 5);
    assert_eq!(model.dropped()[0].name, "x2");
    assert_eq!(model.dropped()[0].value, 4.25);
    assert!(
        model.warnings().iter().any(|w| w.contains("x2")),
        "{:?}",
        model.warnings()
    );
    // Same as fitting without the column.
    let reduced: Vec<f64> = data
        .chunks(5)
        .flat_map(|r| [r[0], r[1], r[3], r[4]])
        .collect();
    let other = cfg.fit(&reduced, &["x0", "x1", "x3", "x4"]).expect("fit");
    let a = model.score_batch(&data).expect("score");
    let b = other.score_batch(&reduced).expect("score");
    assert_eq!(a, b);
    // Scoring still takes full-width rows; the dropped column is ignored.
    assert_eq!(
        model
            .score_into(&data[..5], &mut model.scratch())
            .expect("score"),
        a[0]
    );
    assert!(PcaModel::from_json(&model.to_json()).expect("reload") == model);
}

#[test]
fn all_components_is_an_error_because_spe_needs_a_residual() {
    let data = random_data(4, 30, 4);
    let err = PcaConfig {
        components: Components::Fixed(4),
        ..PcaConfig::default()
    }
    .fit(&data, &names(4))
    .expect_err("l = m");
    assert!(
        matches!(err, DetectError::Components { .. }) && err.to_string().contains("l ≤ m − 1"),
        "{err}"
    );
    // Uncorrelated variables: cpv:0.9 would need all of them.
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let white: Vec<f64> = (0..400 * 4).map(|_| rng.random_range(-1.0..1.0)).collect();
    let err = PcaConfig::default()
        .fit(&white, &names(4))
        .expect_err("cpv needs m");
    assert!(err.to_string().contains("uncorrelated"), "{err}");
    // Kaiser and VRE never pick m.
    for c in [Components::Kaiser, Components::Vre] {
        let model = PcaConfig {
            components: c,
            ..PcaConfig::default()
        }
        .fit(&white, &names(4))
        .expect("fit");
        assert!((1..4).contains(&model.components()));
    }
}

#[test]
fn exact_collinearity_in_the_residual_is_an_error() {
    let mut data = random_data(9, 30, 4);
    for r in 0..30 {
        data[r * 4 + 3] = 2.0 * data[r * 4] - data[r * 4 + 1];
    }
    // Rank 3 data, keep 3 components: the residual has no variance.
    let err = PcaConfig {
        components: Components::Fixed(3),
        ..PcaConfig::default()
    }
    .fit(&data, &names(4))
    .expect_err("empty residual");
    assert!(
        matches!(err, DetectError::Degenerate { .. }) && err.to_string().contains("residual"),
        "{err}"
    );
    // Keep 2: fine, and an observation breaking the relation is an SPE fault.
    let model = PcaConfig {
        components: Components::Fixed(2),
        rule: AlarmRule::Spe,
        ..PcaConfig::default()
    }
    .fit(&data, &names(4))
    .expect("fit");
    let mut x = data[..4].to_vec();
    x[3] += 5.0 * model.std()[3];
    assert!(model.score(&x).expect("score").stats.fault);
}

#[test]
fn non_finite_values_and_wrong_widths_are_errors() {
    let mut data = random_data(12, 20, 3);
    data[7] = f64::NAN; // row 3, x1
    let err = PcaConfig::default().fit(&data, &names(3)).expect_err("NaN");
    assert!(
        matches!(&err, DetectError::NonFinite { row: Some(3), variable, .. } if variable == "x1"),
        "{err}"
    );
    data[7] = 0.5;
    let model = PcaConfig {
        components: Components::Fixed(1),
        ..PcaConfig::default()
    }
    .fit(&data, &names(3))
    .expect("fit");
    let mut s = model.scratch();
    let err = model
        .score_into(&[1.0, f64::INFINITY, 0.0], &mut s)
        .expect_err("inf");
    assert!(
        matches!(err, DetectError::NonFinite { row: None, .. }),
        "{err}"
    );
    let err = model.score_into(&[1.0, 2.0], &mut s).expect_err("width");
    assert!(
        matches!(err, DetectError::Dimension { .. }) && err.to_string().contains("expects 3"),
        "{err}"
    );
    let err = model
        .score_batch(&[1.0, 2.0, 3.0, 4.0])
        .expect_err("ragged");
    assert!(matches!(err, DetectError::Dimension { .. }), "{err}");
    let err = model
        .score_batch(&[1.0, 2.0, 3.0, 1.0, f64::NAN, 3.0])
        .expect_err("NaN row 2");
    assert!(
        matches!(err, DetectError::NonFinite { row: Some(2), .. }),
        "{err}"
    );
    let err = model
        .score_into(&[1e300, -1e300, 1e300], &mut s)
        .expect_err("overflow");
    assert!(err.to_string().contains("overflow"), "{err}");
    assert!(
        PcaConfig::default().fit(&data[..59], &names(3)).is_err(),
        "ragged training data"
    );
    assert!(
        PcaConfig::default().fit(&data, &["a", "a", "b"]).is_err(),
        "duplicate names"
    );
    assert!(
        PcaConfig::default().fit(&data, &["a", "", "b"]).is_err(),
        "empty name"
    );
}

#[test]
fn config_is_checked_and_parses_from_text() {
    for bad in [0.5, 1.0, 1.5, f64::NAN, -0.2] {
        let cfg = PcaConfig {
            alpha: bad,
            ..PcaConfig::default()
        };
        assert!(
            matches!(cfg.check(), Err(DetectError::Config { ref field, .. }) if field == "alpha"),
            "{bad}"
        );
    }
    assert!(
        PcaConfig {
            components: Components::Cpv(1.0),
            ..PcaConfig::default()
        }
        .check()
        .is_err()
    );
    assert!(
        PcaConfig {
            components: Components::Fixed(0),
            ..PcaConfig::default()
        }
        .check()
        .is_err()
    );
    assert!(
        PcaConfig {
            persistence: Persistence { k: 3, n: 2 },
            ..PcaConfig::default()
        }
        .check()
        .is_err()
    );
    PcaConfig::default().check().expect("defaults are valid");

    assert_eq!("cpv:0.85".parse::<Components>(), Ok(Components::Cpv(0.85)));
    assert_eq!("fixed:3".parse::<Components>(), Ok(Components::Fixed(3)));
    assert_eq!("vre".parse::<Components>(), Ok(Components::Vre));
    assert_eq!("kaiser".parse::<Components>(), Ok(Components::Kaiser));
    for bad in ["cpv:1.2", "cpv:x", "fixed:0", "fixed:-1", "pca", "cpv"] {
        assert!(bad.parse::<Components>().is_err(), "{bad}");
    }
    assert_eq!("2/3".parse::<Persistence>(), Ok(Persistence { k: 2, n: 3 }));
    assert!("3/2".parse::<Persistence>().is_err());
    assert_eq!("spe-or-t2".parse::<AlarmRule>(), Ok(AlarmRule::SpeOrT2));
    assert!("t2".parse::<AlarmRule>().unwrap_err().contains("`spe`"));

    let cfg: PcaConfig = serde_json::from_str(
        r#"{"components":"fixed:2","alpha":0.95,"spe_limit":"box","t2_limit":"beta","rule":"phi","persistence":"2/3"}"#,
    )
    .expect("json config");
    assert_eq!(cfg.components, Components::Fixed(2));
    assert_eq!(cfg.persistence, Persistence { k: 2, n: 3 });
    assert_eq!(
        cfg.zero_variance,
        ZeroVariance::Error,
        "missing fields take defaults"
    );
    let back: PcaConfig =
        serde_json::from_str(&serde_json::to_string(&cfg).expect("ser")).expect("de");
    assert_eq!(back, cfg);
    assert!(serde_json::from_str::<PcaConfig>(r#"{"components":"cpv:2"}"#).is_err());
    assert!(
        serde_json::from_str::<PcaConfig>(r#"{"colour":"red"}"#).is_err(),
        "unknown fields rejected"
    );
    let d = PcaConfig::default();
    assert_eq!(
        (d.components, d.alpha, d.spe_limit, d.t2_limit, d.rule),
        (
            Components::Cpv(0.9),
            0.99,
            SpeLimit::Jm,
            T2Limit::F,
            AlarmRule::SpeOrT2
        )
    );
}

#[test]
fn box_fallback_is_recorded() {
    let (names, train, _) = data_set("fallback");
    let model = PcaConfig {
        components: Components::Fixed(1),
        ..PcaConfig::default()
    }
    .fit(&train, &names)
    .expect("fit");
    let d = model.limit_details();
    assert!(d.spe.h0 < detect::JM_H0_MIN, "h0 = {}", d.spe.h0);
    assert!(d.spe.fallback && d.spe.method == SpeLimit::Box);
    assert!(
        model.warnings().iter().any(|w| w.contains("Box")),
        "{:?}",
        model.warnings()
    );
}

#[test]
fn persistence_filter_from_the_model() {
    let model = PcaConfig {
        persistence: Persistence { k: 2, n: 4 },
        components: Components::Fixed(2),
        ..PcaConfig::default()
    }
    .fit(&random_data(1, 30, 4), &names(4))
    .expect("fit");
    let mut door_a = model.persistence_filter();
    let mut door_b = model.persistence_filter();
    assert!(!door_a.push(true));
    assert!(!door_b.push(true));
    assert!(!door_a.push(false));
    assert!(door_a.push(true), "2 of the last 3 ≤ 4");
    assert!(!door_b.push(false), "doors are independent");
    let json = serde_json::to_string(&door_a).expect("ser");
    let mut restored: detect::PersistenceFilter = serde_json::from_str(&json).expect("de");
    assert_eq!(restored, door_a);
    assert!(
        restored.push(false) && !restored.push(false),
        "window of 4, oldest first: T F T F → 2 faults, then F T F F → 1"
    );
}

/// The leave-one-out scale of the SPE limit (`spe_cv`) against numpy refitting the PCA on
/// every N − 1 rows (`tests/fixtures/pca/make_spe_cv.py` → `spe_cv.json`), and the limit
/// it scales; without `spe_cv` the limit is the in-sample one and no scale is recorded.
#[test]
fn spe_cv_scale_matches_numpy_refits() {
    let text = std::fs::read_to_string(fixture_dir().join("spe_cv.json")).expect("spe_cv.json");
    let doc: Value = serde_json::from_str(&text).expect("parse spe_cv.json");
    let names: Vec<String> = (0..6).map(|k| format!("x{k}")).collect();
    for c in doc["cases"].as_array().expect("cases") {
        let (train, m) = matrix(&c["train"]);
        assert_eq!(m, 6);
        let l = c["components"].as_u64().expect("components") as usize;
        let cfg = PcaConfig {
            components: Components::Fixed(l),
            alpha: f(&c["alpha"]),
            spe_cv: true,
            ..PcaConfig::default()
        };
        let label = format!("n = {}, l = {l}", c["n"]);
        let model = cfg.fit(&train, &names).expect("fit");
        let scale = model.limit_details().spe_cv_scale.expect("scale recorded");
        close(&format!("{label} scale"), scale, f(&c["scale"]));
        close(
            &format!("{label} SPE limit"),
            model.limits().spe,
            f(&c["spe_limit"]),
        );
        let plain = PcaConfig {
            spe_cv: false,
            ..cfg
        }
        .fit(&train, &names)
        .expect("fit");
        assert_eq!(plain.limit_details().spe_cv_scale, None);
        close(
            &format!("{label} in-sample SPE limit"),
            plain.limits().spe,
            f(&c["spe_limit_in_sample"]),
        );
        assert!(scale > 1.0, "{label}: {scale}");
    }
}
