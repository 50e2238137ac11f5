//! CLI tests: estimate.

use crate::util::{TempDir, doorwatch};
use std::path::Path;

/// A small simulated dataset (healthy doors, J, α, β spread ±50 %), six operations.
fn simulated(dir: &TempDir, name: &str, extra: &[&str]) -> std::path::PathBuf {
    simulated_n(dir, name, "6", extra)
}

fn simulated_n(dir: &TempDir, name: &str, ops: &str, extra: &[&str]) -> std::path::PathBuf {
    let out = dir.join(name);
    let mut args = vec![
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--operations",
        ops,
        "--faults",
        "none",
        "--spread",
        "0.5",
        "--seed",
        "3",
    ];
    args.extend_from_slice(extra);
    doorwatch(&args).success();
    out
}

fn csv_rows(text: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(String::from)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(String::from).collect())
        .collect();
    (header, rows)
}

fn col(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

#[test]
fn csv_has_one_row_per_stroke_with_parameters_and_diagnostics() {
    let tmp = TempDir::new("est-csv");
    let ds = simulated(&tmp, "rig", &[]);
    let run = doorwatch(["estimate", ds.to_str().unwrap()]).success();
    let (header, rows) = csv_rows(&run.stdout());
    for c in [
        "operation_id",
        "direction",
        "J",
        "alpha",
        "beta",
        "se_J",
        "rows",
        "residual_rms",
        "r2",
        "condition",
        "identifiable",
        "error",
    ] {
        col(&header, c);
    }
    run.check(rows.len() == 12, "6 operations, 2 strokes each");
    let (j, ident, err) = (
        col(&header, "J"),
        col(&header, "identifiable"),
        col(&header, "error"),
    );
    for r in &rows {
        let v: f64 = r[j].parse().expect("J is a number");
        assert!(v > 0.001 && v < 0.02, "J = {v}");
        assert_eq!(r[ident], "true");
        assert_eq!(r[err], "");
    }
}

#[test]
fn truth_summary_reaches_the_accuracy_and_paper_window_is_flagged() {
    let tmp = TempDir::new("est-truth");
    let ds = simulated(&tmp, "rig", &["--profiles", "3.5"]);
    let d = ds.to_str().unwrap();
    let run = doorwatch(["estimate", d, "--truth", "--summary", "--format", "csv"]).success();
    let (header, rows) = csv_rows(&run.stdout());
    let all = rows.iter().find(|r| r[0] == "all").expect("an `all` row");
    let med = |name: &str| all[col(&header, name)].parse::<f64>().unwrap();
    // Loose bounds (six operations): the figures of docs/estimation.md come from
    // bench/estimate/accuracy.sh on hundreds of strokes.
    run.check(
        med("median_err_J") < 0.02
            && med("median_err_alpha") < 0.2
            && med("median_err_beta") < 0.03,
        "whole-stroke accuracy",
    );
    assert_eq!(all[col(&header, "unidentifiable")], "0");
    // 3.5 s profile: 0.8–2.2 s is at constant speed.
    let paper = doorwatch([
        "estimate",
        d,
        "--window",
        "paper",
        "--truth",
        "--summary",
        "--format",
        "csv",
    ])
    .success();
    let (h2, r2) = csv_rows(&paper.stdout());
    let all = r2.iter().find(|r| r[0] == "all").unwrap();
    let unid: usize = all[col(&h2, "unidentifiable")].parse().unwrap();
    let failed: usize = all[col(&h2, "failed")].parse().unwrap();
    paper.check(
        unid + failed == 12,
        "every paper-window stroke is unidentifiable or fails",
    );
    // The table form names the columns people read.
    doorwatch(["estimate", d, "--truth", "--summary", "--format", "table"])
        .success()
        .stdout_has("J med")
        .stdout_has("unid");
}

#[test]
fn truth_rows_carry_errors_and_the_table_goes_to_stderr() {
    let tmp = TempDir::new("est-truth-rows");
    let ds = simulated(&tmp, "rig", &[]);
    let run = doorwatch(["estimate", ds.to_str().unwrap(), "--truth"])
        .success()
        .stderr_has("accuracy vs truth.csv");
    let (header, rows) = csv_rows(&run.stdout());
    let e = col(&header, "err_J");
    for r in &rows {
        let v: f64 = r[e].parse().unwrap();
        assert!(v.abs() < 0.05, "err_J {v}");
    }
}

#[test]
fn json_and_jsonl_parse_and_print_config_shows_the_torque_constant() {
    let tmp = TempDir::new("est-json");
    let ds = simulated(&tmp, "rig", &[]);
    let d = ds.to_str().unwrap();
    let run = doorwatch(["estimate", d, "--format", "json", "--solver", "iv"]).success();
    let v: serde_json::Value = serde_json::from_str(&run.stdout()).expect("JSON");
    let strokes = v["strokes"].as_array().unwrap();
    assert_eq!(strokes.len(), 12);
    assert_eq!(strokes[0]["solver"], "iv");
    assert!(strokes[0]["J"].as_f64().unwrap() > 0.0);
    let run = doorwatch(["estimate", d, "--format", "jsonl", "--direction", "open"]).success();
    let lines: Vec<serde_json::Value> = run
        .stdout()
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(lines.len(), 6);
    assert!(lines.iter().all(|l| l["direction"] == "open"));
    // dataset.toml's torque constant is used unless overridden.
    doorwatch(["estimate", d, "--print-config"])
        .success()
        .stdout_has("torque_constant = 0.2024")
        .stdout_has("solver = \"ls\"");
    doorwatch([
        "estimate",
        d,
        "--print-config",
        "--torque-constant",
        "0.5",
        "--lif-window",
        "40",
    ])
    .success()
    .stdout_has("torque_constant = 0.5")
    .stdout_has("lif_window = 40");
    // Kt scales J, alpha, beta together.
    let a = doorwatch(["estimate", d, "--format", "jsonl", "--torque-constant", "1"]).success();
    let b = doorwatch(["estimate", d, "--format", "jsonl", "--torque-constant", "2"]).success();
    let ja: serde_json::Value = serde_json::from_str(a.stdout().lines().next().unwrap()).unwrap();
    let jb: serde_json::Value = serde_json::from_str(b.stdout().lines().next().unwrap()).unwrap();
    let ratio = jb["J"].as_f64().unwrap() / ja["J"].as_f64().unwrap();
    assert!((ratio - 2.0).abs() < 1e-12, "J ratio {ratio}");
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_stroke_that_cannot_be_estimated_is_reported_not_dropped() {
    let tmp = TempDir::new("est-bad");
    let ds = tmp.join("bad");
    write(
        &ds.join("manifest.csv"),
        "operation_id,door_id,direction,profile_s,label,file\n\
         1,D1,open,3,,strokes/o.csv\n1,D1,close,3,,strokes/c.csv\n",
    );
    let mut still = String::from("time_s,current_a,voltage_v,angle_rad\n");
    let mut moving = still.clone();
    for k in 0..400 {
        let t = k as f64 * 1e-3;
        still.push_str(&format!("{t},0.1,0,2.5\n"));
        moving.push_str(&format!("{t},1,0,{}\n", 3.0 * t * t));
    }
    write(&ds.join("strokes/o.csv"), &still);
    write(&ds.join("strokes/c.csv"), &moving);
    let run = doorwatch(["estimate", ds.to_str().unwrap()])
        .success()
        .stderr_has("could not be estimated");
    let (header, rows) = csv_rows(&run.stdout());
    run.check(rows.len() == 2, "both strokes are listed");
    let e = col(&header, "error");
    let open = rows.iter().find(|r| r[3] == "open").unwrap();
    assert!(open[e].contains("does not move"), "{:?}", open[e]);
    doorwatch(["estimate", ds.to_str().unwrap(), "--format", "table"])
        .success()
        .stdout_has("error: the door does not move");
    // No truth.csv.
    doorwatch(["estimate", ds.to_str().unwrap(), "--truth"])
        .failure()
        .stderr_has("truth.csv");
}

#[test]
fn bad_options_say_what_was_expected() {
    let tmp = TempDir::new("est-opts");
    let ds = simulated_n(&tmp, "rig", "1", &[]);
    let d = ds.to_str().unwrap();
    doorwatch(["estimate", d, "--window", "3..1"])
        .failure()
        .stderr_has("0 ≤ A < B");
    doorwatch(["estimate", d, "--window", "middle"])
        .failure()
        .stderr_has("`whole`, `paper` or `A..B`");
    doorwatch(["estimate", d, "--solver", "qr"])
        .failure()
        .stderr_has("`ls`, `rls` or `iv`");
    doorwatch(["estimate", d, "--forgetting", "1.5"])
        .failure()
        .stderr_has("forgetting");
    doorwatch(["estimate", d, "--lif-window", "1"])
        .failure()
        .stderr_has("lif_window");
    doorwatch(["estimate", d, "--summary"])
        .failure()
        .stderr_has("--truth");
    doorwatch(["estimate", tmp.join("nowhere").to_str().unwrap()]).failure();
    let cfg = tmp.join("est.toml");
    std::fs::write(&cfg, "solver = \"ls\"\nlif_windoe = 3\n").unwrap();
    doorwatch(["estimate", d, "--config", cfg.to_str().unwrap()])
        .failure()
        .stderr_has("lif_windoe");
    std::fs::write(&cfg, "solver = \"rls\"\nforgetting = 0.999\n").unwrap();
    doorwatch([
        "estimate",
        d,
        "--config",
        cfg.to_str().unwrap(),
        "--print-config",
    ])
    .success()
    .stdout_has("forgetting = 0.999")
    .stdout_has("torque_constant = 0.2024");
    // A torque constant in the file wins over dataset.toml; the option wins over both.
    std::fs::write(&cfg, "torque_constant = 1.0\n").unwrap();
    let c = cfg.to_str().unwrap();
    doorwatch(["estimate", d, "--config", c, "--print-config"])
        .success()
        .stdout_has("torque_constant = 1.0");
    doorwatch([
        "estimate",
        d,
        "--config",
        c,
        "--torque-constant",
        "0.3",
        "--print-config",
    ])
    .success()
    .stdout_has("torque_constant = 0.3");
}
