//! CLI tests: `doorwatch pca fit|score|show`.

use crate::util::{TempDir, doorwatch};
use serde_json::Value;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn golden() -> Value {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../doorwatch/tests/fixtures/pca/golden.json");
    serde_json::from_str(&std::fs::read_to_string(&p).expect("read golden.json"))
        .expect("parse golden.json")
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number"))
                .collect()
        })
        .collect()
}

fn write_csv(path: &Path, names: &[&str], data: &[Vec<f64>]) {
    let mut s = names.join(",") + "\n";
    for r in data {
        let cells: Vec<String> = r.iter().map(|v| format!("{v}")).collect();
        writeln!(s, "{}", cells.join(",")).expect("fmt");
    }
    std::fs::write(path, s).expect("write csv");
}

/// The golden "door" data set as train.csv / test.csv in `dir`; returns the golden doc.
fn door_csvs(dir: &TempDir) -> Value {
    let g = golden();
    let d = &g["data"]["door"];
    let names: Vec<&str> = d["names"]
        .as_array()
        .expect("names")
        .iter()
        .map(|n| n.as_str().expect("name"))
        .collect();
    write_csv(&dir.join("train.csv"), &names, &rows(&d["train"]));
    write_csv(&dir.join("test.csv"), &names, &rows(&d["test"]));
    g
}

fn p(path: PathBuf) -> String {
    path.to_string_lossy().into_owned()
}

fn rel(a: f64, b: f64) -> f64 {
    if b == 0.0 {
        a.abs()
    } else {
        (a - b).abs() / b.abs()
    }
}

#[test]
fn fit_and_score_json_match_numpy_scipy_golden_values() {
    let dir = TempDir::new("pca-golden");
    let g = door_csvs(&dir);
    let case = g["cases"]
        .as_array()
        .expect("cases")
        .iter()
        .find(|c| c["name"] == "door" && c["config"]["components"] == "fixed:2")
        .expect("door fixed:2 case")
        .clone();
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &p(dir.join("m.json")),
        "--components",
        "fixed:2",
    ])
    .success()
    .stdout_has("l = 2 of 6")
    .stdout_has("wrote");
    let run = doorwatch([
        "pca",
        "score",
        &p(dir.join("m.json")),
        &p(dir.join("test.csv")),
        "--format",
        "json",
    ])
    .success();
    let out: Value = serde_json::from_str(&run.stdout()).expect("score json");
    assert_eq!(out["components"], 2);
    let ev = out["eigenvalues"].as_array().expect("eigenvalues");
    for (a, b) in ev
        .iter()
        .zip(case["eigenvalues"].as_array().expect("golden"))
    {
        assert!(rel(a.as_f64().expect("ev"), b.as_f64().expect("ev")) <= 1e-9);
    }
    assert!(
        ev.windows(2).all(|w| w[0].as_f64() >= w[1].as_f64()),
        "descending"
    );
    for k in ["spe", "t2", "phi"] {
        let (a, b) = (
            out["limits"][k].as_f64().expect("limit"),
            case["limits"][k].as_f64().expect("golden"),
        );
        assert!(rel(a, b) <= 1e-9, "limit {k}: {a} vs {b}");
    }
    let names: Vec<String> = out["variables"]
        .as_array()
        .expect("variables")
        .iter()
        .map(|v| v.as_str().expect("v").to_string())
        .collect();
    let got = out["rows"].as_array().expect("rows");
    let want = case["rows"].as_array().expect("golden rows");
    assert_eq!(got.len(), want.len());
    for (r, (a, b)) in got.iter().zip(want).enumerate() {
        assert_eq!(a["row"], r + 1);
        for k in ["spe", "t2", "phi"] {
            let (x, y) = (a[k].as_f64().expect("stat"), b[k].as_f64().expect("golden"));
            assert!(rel(x, y) <= 1e-9, "row {r} {k}: {x} vs {y}");
        }
        assert_eq!(a["fault"], b["fault"], "row {r}");
        assert_eq!(a["top_contributor"], b["top_contributor"], "row {r}");
        for (key, gkey) in [
            ("spe", "spe_contributions"),
            ("spe_rbc", "spe_rbc"),
            ("t2_rbc", "t2_rbc"),
            ("phi_rbc", "phi_rbc"),
        ] {
            for (i, name) in names.iter().enumerate() {
                let x = a["contributions"][key][name]
                    .as_f64()
                    .expect("contribution");
                let y = b[gkey][i].as_f64().expect("golden contribution");
                assert!(rel(x, y) <= 1e-9, "row {r} {key} {name}: {x} vs {y}");
            }
        }
    }
    assert_eq!(out["summary"]["rows"], 12);
    assert_eq!(
        out["summary"]["faults"].as_u64(),
        Some(want.iter().filter(|r| r["fault"] == true).count() as u64)
    );
}

#[test]
fn defaults_of_the_cli_are_the_library_defaults() {
    let dir = TempDir::new("pca-defaults");
    door_csvs(&dir);
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &p(dir.join("m.json")),
    ])
    .success();
    let model: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m.json")).expect("model"))
            .expect("json");
    let defaults = serde_json::to_value(doorwatch::detect::PcaConfig::default()).expect("defaults");
    assert_eq!(model["config"], defaults);
    assert_eq!(model["format"], "doorwatch-pca");
    assert_eq!(model["format_version"], 2);
}

#[test]
fn csv_table_and_jsonl_formats_agree() {
    let dir = TempDir::new("pca-formats");
    door_csvs(&dir);
    let m = p(dir.join("m.json"));
    let t = p(dir.join("test.csv"));
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &m,
        "--components",
        "fixed:2",
    ])
    .success();
    let json: Value = serde_json::from_str(
        &doorwatch(["pca", "score", &m, &t, "--format", "json"])
            .success()
            .stdout(),
    )
    .expect("json");
    let jsonl = doorwatch(["pca", "score", &m, &t, "--format", "jsonl"])
        .success()
        .stdout();
    let lines: Vec<Value> = jsonl
        .lines()
        .map(|l| serde_json::from_str(l).expect("jsonl line"))
        .collect();
    assert_eq!(&lines, json["rows"].as_array().expect("rows"));

    let csv = doorwatch(["pca", "score", &m, &t, "--format", "csv"])
        .success()
        .stdout();
    let mut it = csv.lines();
    let head: Vec<&str> = it.next().expect("header").split(',').collect();
    assert_eq!(
        &head[..6],
        ["row", "line", "spe", "t2", "phi", "spe_exceeded"]
    );
    assert!(
        head.contains(&"spe_rbc_beta_c") && head.contains(&"phi_rbc_J_o"),
        "{head:?}"
    );
    let col = |n: &str| head.iter().position(|h| *h == n).expect("column");
    let body: Vec<Vec<&str>> = it.map(|l| l.split(',').collect()).collect();
    assert_eq!(body.len(), 12);
    for (r, cells) in body.iter().enumerate() {
        assert_eq!(cells.len(), head.len());
        let j = &lines[r];
        let spe: f64 = cells[col("spe")].parse().expect("spe");
        assert_eq!(
            spe,
            j["spe"].as_f64().expect("spe"),
            "CSV and JSON carry the same shortest round-trip numbers"
        );
        assert_eq!(cells[col("fault")], j["fault"].to_string());
        assert_eq!(
            cells[col("top_contributor")],
            j["top_contributor"].as_str().expect("top")
        );
        let rbc: f64 = cells[col("t2_rbc_alpha_o")].parse().expect("rbc");
        assert_eq!(
            rbc,
            j["contributions"]["t2_rbc"]["alpha_o"]
                .as_f64()
                .expect("rbc")
        );
    }

    let table = doorwatch(["pca", "score", &m, &t])
        .success()
        .stdout_has("limits: SPE")
        .stdout_has("top contributor");
    let faults = lines.iter().filter(|r| r["fault"] == true).count();
    assert!(faults > 0);
    let table = table.stdout_has(&format!("12 rows: {faults} faults"));
    assert_eq!(table.stdout().matches("FAULT").count(), faults);

    let only = doorwatch(["pca", "score", &m, &t, "--format", "jsonl", "--faults-only"])
        .success()
        .stdout();
    assert_eq!(only.lines().count(), faults);
}

#[test]
fn bad_cells_are_reported_with_line_and_column() {
    let dir = TempDir::new("pca-bad");
    let out = p(dir.join("m.json"));
    let cases: [(&str, &str, &[&str]); 9] = [
        (
            "a,b,c\n1,2,3\n4,x,6\n7,8,9\n",
            "bad.csv:3:2",
            &["`b`", "expected a finite number", "`x`"],
        ),
        (
            "a,b,c\n1,2,3\n4,,6\n7,8,9\n",
            "bad.csv:3:2",
            &["empty cell"],
        ),
        (
            "a,b,c\n1,2,3\n4,5,NaN\n7,8,9\n",
            "bad.csv:3:3",
            &["finite number", "`NaN`"],
        ),
        (
            "a,b,c\n1,2,3\n4,5,inf\n7,8,9\n",
            "bad.csv:3:3",
            &["finite number"],
        ),
        (
            "a,b,c\n1,2,3\n4,5\n7,8,9\n",
            "bad.csv:3:3",
            &["2 fields, the header has 3"],
        ),
        (
            "a,b,c\n1,2,3\n4,5,6,7\n7,8,9\n",
            "bad.csv:3:4",
            &["4 fields"],
        ),
        ("a,b,c\n1,2,3\n\n7,8,9\n", "bad.csv:3:1", &["empty line"]),
        ("a,b,a\n1,2,3\n", "bad.csv:1:3", &["repeats column 1"]),
        ("", "bad.csv:1:1", &["header"]),
    ];
    for (text, at, what) in cases {
        std::fs::write(dir.join("bad.csv"), text).expect("write");
        let mut run = doorwatch(["pca", "fit", &p(dir.join("bad.csv")), "--out", &out])
            .failure()
            .stderr_has(at);
        for w in what {
            run = run.stderr_has(w);
        }
    }
    assert!(
        !dir.join("m.json").exists(),
        "no model written on bad input"
    );
    std::fs::write(dir.join("bad.csv"), "a,b,c\n").expect("write");
    doorwatch(["pca", "fit", &p(dir.join("bad.csv")), "--out", &out])
        .failure()
        .stderr_has("no data rows");
    doorwatch(["pca", "fit", &p(dir.join("none.csv")), "--out", &out])
        .failure()
        .stderr_has("cannot read");
}

#[test]
fn fitting_errors_are_clear() {
    let dir = TempDir::new("pca-fit-errors");
    let out = p(dir.join("m.json"));
    // A constant column.
    std::fs::write(
        dir.join("c.csv"),
        "a,b,k\n1,2,5\n2,1,5\n3,5,5\n4,3,5\n5,4,5\n6,7,5\n",
    )
    .expect("write");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("c.csv")),
        "--out",
        &out,
        "--components",
        "fixed:1",
    ])
    .failure()
    .stderr_has("zero variance")
    .stderr_has("k")
    .stderr_has("--zero-variance drop");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("c.csv")),
        "--out",
        &out,
        "--components",
        "fixed:1",
        "--zero-variance",
        "drop",
    ])
    .success()
    .stderr_has("warning: dropped zero-variance column(s): k")
    .stdout_has("dropped (zero variance): k = 5");
    // Too few rows for l.
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("c.csv")),
        "--out",
        &out,
        "--components",
        "fixed:2",
        "--columns",
        "a,b",
    ])
    .failure()
    .stderr_has("l ≤ m − 1");
    std::fs::write(dir.join("few.csv"), "a,b,c\n1,2,3\n2,1,5\n3,5,1\n").expect("write");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("few.csv")),
        "--out",
        &out,
        "--components",
        "fixed:2",
    ])
    .failure()
    .stderr_has("too few training rows");
    // Bad option values.
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("few.csv")),
        "--out",
        &out,
        "--components",
        "cpv:1.5",
    ])
    .failure()
    .stderr_has("0 < F < 1");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("few.csv")),
        "--out",
        &out,
        "--alpha",
        "1.2",
    ])
    .failure()
    .stderr_has("0.5 < α < 1");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("few.csv")),
        "--out",
        &out,
        "--rule",
        "t2",
    ])
    .failure()
    .stderr_has("possible values");
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("few.csv")),
        "--out",
        &out,
        "--columns",
        "a,zz",
    ])
    .failure()
    .stderr_has("no column `zz`");
}

#[test]
fn score_matches_columns_by_name_and_checks_the_model() {
    let dir = TempDir::new("pca-score-cols");
    door_csvs(&dir);
    let m = p(dir.join("m.json"));
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &m,
        "--components",
        "fixed:2",
    ])
    .success();
    let base: Value = serde_json::from_str(
        &doorwatch([
            "pca",
            "score",
            &m,
            &p(dir.join("test.csv")),
            "--format",
            "json",
        ])
        .success()
        .stdout(),
    )
    .expect("json");
    // Reorder the columns and add text columns: same numbers.
    let text = std::fs::read_to_string(dir.join("test.csv")).expect("read");
    let mut shuffled = String::new();
    for (i, line) in text.lines().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let (door, id) = if i == 0 {
            ("door".to_string(), "op".to_string())
        } else {
            (format!("D{}", i % 2), format!("op{i}"))
        };
        writeln!(
            shuffled,
            "{id},{},{},{},{},{},{},{door}",
            f[5], f[3], f[1], f[0], f[2], f[4]
        )
        .expect("fmt");
    }
    std::fs::write(dir.join("shuffled.csv"), shuffled).expect("write");
    let run = doorwatch([
        "pca",
        "score",
        &m,
        &p(dir.join("shuffled.csv")),
        "--format",
        "json",
        "--id-column",
        "op",
    ])
    .success()
    .stderr_has("ignoring column(s) door");
    let out: Value = serde_json::from_str(&run.stdout()).expect("json");
    for (a, b) in out["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .zip(base["rows"].as_array().expect("rows"))
    {
        assert_eq!(a["spe"], b["spe"]);
        assert_eq!(a["t2"], b["t2"]);
        assert_eq!(a["contributions"], b["contributions"]);
        assert!(a["id"].as_str().expect("id").starts_with("op"));
    }
    // A missing variable.
    std::fs::write(dir.join("short.csv"), "J_c,alpha_c\n1,2\n").expect("write");
    doorwatch(["pca", "score", &m, &p(dir.join("short.csv"))])
        .failure()
        .stderr_has("missing column(s) beta_c, J_o, alpha_o, beta_o");
    // Not a model.
    std::fs::write(dir.join("bad.json"), "{\"format\": \"something\"}").expect("write");
    doorwatch([
        "pca",
        "score",
        &p(dir.join("bad.json")),
        &p(dir.join("test.csv")),
    ])
    .failure()
    .stderr_has("not a doorwatch PCA model");
    doorwatch([
        "pca",
        "score",
        &m,
        &p(dir.join("test.csv")),
        "--door-column",
        "nope",
    ])
    .failure()
    .stderr_has("--door-column: no column `nope`");
}

#[test]
fn persistence_runs_per_door() {
    let dir = TempDir::new("pca-persist");
    door_csvs(&dir);
    let m = p(dir.join("m.json"));
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &m,
        "--components",
        "fixed:2",
        "--persistence",
        "2/3",
    ])
    .success()
    .stdout_has("persistence: 2/3");
    // Door A gets the 4 faulty test rows (9–12) interleaved with door B's healthy rows.
    let text = std::fs::read_to_string(dir.join("test.csv")).expect("read");
    let lines: Vec<&str> = text.lines().collect();
    let mut ops = format!("door,{}\n", lines[0]);
    for k in 0..4 {
        writeln!(ops, "A,{}", lines[9 + k]).expect("fmt");
        writeln!(ops, "B,{}", lines[1 + k]).expect("fmt");
    }
    std::fs::write(dir.join("ops.csv"), ops).expect("write");
    let out: Value = serde_json::from_str(
        &doorwatch([
            "pca",
            "score",
            &m,
            &p(dir.join("ops.csv")),
            "--format",
            "json",
            "--door-column",
            "door",
        ])
        .success()
        .stdout(),
    )
    .expect("json");
    let rows = out["rows"].as_array().expect("rows");
    let a: Vec<(bool, bool)> = rows
        .iter()
        .filter(|r| r["door"] == "A")
        .map(|r| {
            (
                r["fault"].as_bool().expect("f"),
                r["alarm"].as_bool().expect("a"),
            )
        })
        .collect();
    assert!(
        a.iter().all(|(f, _)| *f),
        "door A rows are the faulty golden rows: {a:?}"
    );
    assert_eq!(
        a.iter().map(|x| x.1).collect::<Vec<_>>(),
        [false, true, true, true],
        "2 of 3 per door"
    );
    assert!(
        rows.iter()
            .filter(|r| r["door"] == "B")
            .all(|r| r["alarm"] == false)
    );
    assert_eq!(out["persistence"], "2/3");
}

#[test]
fn show_prints_the_model_and_help_teaches() {
    let dir = TempDir::new("pca-show");
    door_csvs(&dir);
    let m = p(dir.join("m.json"));
    doorwatch([
        "pca",
        "fit",
        &p(dir.join("train.csv")),
        "--out",
        &m,
        "--components",
        "vre",
        "--spe-limit",
        "box",
    ])
    .success();
    doorwatch(["pca", "show", &m])
        .success()
        .stdout_has("eigenvalue")
        .stdout_has("← l")
        .stdout_has("Box")
        .stdout_has("limits at α = 0.99");
    let json: Value = serde_json::from_str(
        &doorwatch(["pca", "show", &m, "--format", "json"])
            .success()
            .stdout(),
    )
    .expect("json");
    assert_eq!(json["config"]["components"], "vre");
    doorwatch(["pca", "fit", "--help"])
        .success()
        .stdout_has("cpv:F")
        .stdout_has("Jackson–Mudholkar")
        .stdout_has("[default: spe-or-t2]")
        .stdout_has("[default: 0.99]");
    doorwatch(["pca", "score", "--help"])
        .success()
        .stdout_has("--door-column")
        .stdout_has("jsonl");
}

/// `--spe-cv` scales the SPE limit by the training rows' leave-one-out SPE (> 1 with 60
/// rows), records the scale in the model file, and leaves the T² limit alone.
#[test]
fn spe_cv_raises_the_spe_limit_and_is_recorded() {
    let dir = TempDir::new("pca-spe-cv");
    door_csvs(&dir);
    let fit = |out: &str, extra: &[&str]| {
        let mut args = vec![
            "pca".to_string(),
            "fit".into(),
            p(dir.join("train.csv")),
            "--out".into(),
            p(dir.join(out)),
            "--components".into(),
            "fixed:2".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        doorwatch(args).success();
        let text = std::fs::read_to_string(dir.join(out)).expect("model");
        serde_json::from_str::<Value>(&text).expect("model json")
    };
    let plain = fit("plain.json", &[]);
    let cv = fit("cv.json", &["--spe-cv"]);
    let scale = cv["limit_details"]["spe_cv_scale"]
        .as_f64()
        .expect("scale recorded");
    assert!(plain["limit_details"].get("spe_cv_scale").is_none());
    assert!(scale > 1.0, "{scale}");
    let (a, b) = (
        cv["limits"]["spe"].as_f64().expect("spe"),
        plain["limits"]["spe"].as_f64().expect("spe"),
    );
    assert!(a > b, "SPE limit {a} with --spe-cv, {b} without");
    assert_eq!(cv["limits"]["t2"], plain["limits"]["t2"]);
}
