//! CLI tests: simulate.

use crate::util::{TempDir, doorwatch};
use std::path::{Path, PathBuf};

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// Every file of a dataset folder, relative path → bytes.
fn folder_bytes(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn simulate_help_teaches() {
    doorwatch(["simulate", "--help"])
        .success()
        .stdout_has("--operations")
        .stdout_has("--spread")
        .stdout_has("--mix")
        .stdout_has("--severity")
        .stdout_has("--sample-period")
        .stdout_has("--print-config")
        .stdout_has("truth.csv")
        .stdout_has("Examples");
}

#[test]
fn print_config_is_docs_door_toml() {
    let run = doorwatch(["simulate", "--print-config"]).success();
    let docs = read(&repo_root().join("docs/door.toml"));
    let ok = run.stdout() == docs;
    run.check(
        ok,
        "docs/door.toml differs from --print-config (regenerate it)",
    );
}

#[test]
fn writes_the_dataset_and_a_summary() {
    let tmp = TempDir::new("sim-writes");
    let out = tmp.join("d");
    doorwatch([
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--operations",
        "6",
        "--seed",
        "5",
        "--doors",
        "2",
    ])
    .success()
    .stdout_has("wrote 6 operations (12 strokes")
    .stdout_has("labels:   normal 2, nut 2, roller 2")
    .stdout_has("torque_constant 0.2024");
    let manifest = read(&out.join("manifest.csv"));
    let mut lines = manifest.lines();
    assert_eq!(
        lines.next(),
        Some("operation_id,door_id,direction,profile_s,label,file")
    );
    assert_eq!(lines.count(), 12);
    let truth = read(&out.join("truth.csv"));
    assert!(truth.starts_with("operation_id,direction,J,alpha,beta,Ke\n"));
    assert_eq!(truth.lines().count(), 13);
    let answers = read(&out.join("answers.csv"));
    assert!(answers.starts_with("operation_id,label,severity\n"));
    assert_eq!(answers.lines().count(), 7);
    let info = read(&out.join("dataset.toml"));
    assert!(info.contains("torque_constant = 0.2024"), "{info}");
    for line in manifest.lines().skip(1) {
        let file = line.rsplit(',').next().unwrap();
        let text = read(&out.join(file));
        assert!(text.starts_with("time_s,current_a,voltage_v,angle_rad\n"));
        assert!(text.lines().count() > 2500, "{file}");
    }
    // A second run into the same folder is refused, nothing overwritten.
    doorwatch([
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "--operations",
        "2",
    ])
    .failure()
    .stderr_has("already holds a dataset");
}

#[test]
fn same_seed_same_bytes_serial_or_parallel() {
    let tmp = TempDir::new("sim-determinism");
    let run = |name: &str, seed: &str, threads: &str| {
        let out = tmp.join(name);
        doorwatch([
            "simulate",
            "--out",
            out.to_str().unwrap(),
            "--operations",
            "5",
            "--seed",
            seed,
            "--threads",
            threads,
            "--severity",
            "0.3..1",
            "--mix",
            "normal=1,roller=1,nut=1,lubrication=1,obstruction=1",
        ])
        .success();
        folder_bytes(&out)
    };
    let serial = run("a", "7", "1");
    let parallel = run("b", "7", "2");
    assert_eq!(serial.len(), 5 * 2 + 4);
    assert!(serial == parallel, "serial and parallel runs differ");
    let other = run("c", "8", "2");
    assert!(serial != other, "another seed gives the same data");
}

#[test]
fn bad_options_get_clear_messages() {
    let tmp = TempDir::new("sim-bad");
    let out = tmp.join("x");
    let o = out.to_str().unwrap();
    doorwatch(["simulate", "--out", o, "--severity", "2"])
        .failure()
        .stderr_has("--severity: severity 2 is outside [0, 1]");
    doorwatch(["simulate", "--out", o, "--mix", "normal=1,wheel=1"])
        .failure()
        .stderr_has("unknown class `wheel`")
        .stderr_has("roller");
    doorwatch(["simulate", "--out", o, "--faults", "wheel"])
        .failure()
        .stderr_has("unknown fault `wheel`");
    doorwatch(["simulate", "--out", o, "--sample-period", "fast"])
        .failure()
        .stderr_has("expected e.g. 1ms, 256us");
    doorwatch(["simulate", "--out", o, "--profiles", "3,5"])
        .failure()
        .stderr_has("outside the EDCU's range [2.5, 4]");
    doorwatch(["simulate", "--out", o, "--operations", "0"])
        .failure()
        .stderr_has("at least 1");
    doorwatch(["simulate", "--out", o, "--spread", "1.5"])
        .failure()
        .stderr_has("variation.spread");
    doorwatch([
        "simulate", "--out", o, "--mix", "normal=1", "--faults", "nut",
    ])
    .failure()
    .stderr_has("cannot be used with");
    doorwatch(["simulate", "--operations", "3"])
        .failure()
        .stderr_has("--out");
    let cfg = tmp.join("bad.toml");
    std::fs::write(&cfg, "[door]\nleaf_mass = 40.0\n").unwrap();
    doorwatch(["simulate", "--out", o, "--config", cfg.to_str().unwrap()])
        .failure()
        .stderr_has("bad.toml")
        .stderr_has("line 2")
        .stderr_has("leaf_mass");
    doorwatch(["simulate", "--out", o, "--config", "/no/such/door.toml"])
        .failure()
        .stderr_has("cannot read /no/such/door.toml");
    assert!(!out.exists(), "a failed run must not leave a folder behind");
}

#[test]
fn options_reach_the_output() {
    let tmp = TempDir::new("sim-options");
    let out = tmp.join("d");
    doorwatch([
        "simulate",
        "--out",
        out.to_str().unwrap(),
        "-n",
        "2",
        "--sample-period",
        "256us",
        "--encoder-lines",
        "250",
        "--no-noise",
        "--mix",
        "normal=1",
        "--profiles",
        "3",
        "--doors",
        "T7-A,T7-B",
    ])
    .success()
    .stdout_has("256 µs, 250 encoder lines, current noise 0 A");
    let manifest = read(&out.join("manifest.csv"));
    assert!(manifest.contains(",T7-A,open,3.0,normal,"), "{manifest}");
    assert!(manifest.contains(",T7-B,close,3.0,normal,"), "{manifest}");
    let first = manifest.lines().nth(1).unwrap().rsplit(',').next().unwrap();
    let text = read(&out.join(first));
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    assert!((rows[1][0] - 256e-6).abs() < 1e-12);
    // 250 lines: angle steps are multiples of 2π/1000.
    let step = std::f64::consts::TAU / 1000.0;
    for r in &rows {
        let k = r[3] / step;
        assert!(
            (k - k.round()).abs() < 1e-6,
            "angle {} is not on the count grid",
            r[3]
        );
    }
}

/// Runs tools/check_truth.py (numpy/scipy, not doorwatch's code) on a dataset.
fn check_truth(dir: &Path) -> serde_json::Value {
    let python = std::env::var("DOORWATCH_PYTHON").unwrap_or_else(|_| {
        panic!(
            "DOORWATCH_PYTHON is not set: it must name a Python with numpy and scipy \
             (e.g. export DOORWATCH_PYTHON=$PWD/.venv/bin/python; .ci/run sets it)"
        )
    });
    let script = repo_root().join("tools/check_truth.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .arg(dir)
        .arg("--json")
        .output()
        .unwrap_or_else(|e| panic!("cannot run DOORWATCH_PYTHON={python}: {e}"));
    assert!(
        out.status.success(),
        "check_truth.py failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("check_truth.py prints JSON")
}

fn median_err(v: &serde_json::Value, p: &str) -> f64 {
    v["summary"][p]["median_abs_rel_err"].as_f64().unwrap()
}

#[test]
fn simulate_output_matches_truth_independently() {
    let tmp = TempDir::new("sim-truth");
    // 1. The pure model: no ripple, no variation, no current/voltage noise (the encoder
    // is still quantized). Tolerances: measured medians ≈ 0.07 % (J), 0.05 % (α),
    // 0.01 % (β); J's max ≈ 1.1 % comes from the encoder quantization beat at 4 s.
    let cfg = tmp.join("pure.toml");
    std::fs::write(
        &cfg,
        "[variation]\nripple_fraction = 0.0\nj_sigma = 0.0\nalpha_sigma = 0.0\nbeta_sigma = 0.0\n",
    )
    .unwrap();
    let pure = tmp.join("pure");
    doorwatch([
        "simulate",
        "--out",
        pure.to_str().unwrap(),
        "-n",
        "4",
        "--mix",
        "normal=1",
        "--doors",
        "4",
        "--no-noise",
        "--config",
        cfg.to_str().unwrap(),
    ])
    .success();
    let v = check_truth(&pure);
    assert!(median_err(&v, "J") < 0.005, "J {v}", v = v["summary"]);
    assert!(median_err(&v, "alpha") < 0.01, "alpha {}", v["summary"]);
    assert!(median_err(&v, "beta") < 0.001, "beta {}", v["summary"]);
    assert!(v["summary"]["J"]["max_abs_rel_err"].as_f64().unwrap() < 0.02);
    // The armature equation is consistent too: Ra = 0.5 Ω, Ke_emf = N k_m = 0.22 V s/rad.
    let ra = v["summary"]["Ra"]["median"].as_f64().unwrap();
    let kemf = v["summary"]["Ke_emf"]["median"].as_f64().unwrap();
    assert!((ra - 0.5).abs() < 0.005, "Ra {ra}");
    assert!((kemf - 0.22).abs() < 0.0011, "Ke_emf {kemf}");

    // 2. Defaults (healthy ripple, variation, sensor noise), at the paper's 256 µs.
    // Measured medians ≈ 0.4 % (J), 2.4 % (α: the friction ripple, 1 % of β, is not in
    // the model and α ω is only ~15 % of the torque), 0.3 % (β).
    let dflt = tmp.join("default");
    doorwatch([
        "simulate",
        "--out",
        dflt.to_str().unwrap(),
        "-n",
        "4",
        "--mix",
        "normal=1",
        "--doors",
        "4",
        "--sample-period",
        "256us",
    ])
    .success();
    let v = check_truth(&dflt);
    assert!(median_err(&v, "J") < 0.015, "{}", v["summary"]);
    assert!(median_err(&v, "alpha") < 0.06, "{}", v["summary"]);
    assert!(median_err(&v, "beta") < 0.01, "{}", v["summary"]);
}

#[test]
fn a_small_fleet_is_simulated_summarised_and_inspected() {
    let tmp = TempDir::new("sim-fleet");
    let config = tmp.join("fleet.toml");
    std::fs::write(
        &config,
        "[fleet]\nonset_after_ops = 1\ngrowth_ops = [2, 2]\nmaintenance_after_ops = 1\nfaulty_fraction = 0.5\n",
    )
    .unwrap();
    let run = |name: &str, threads: &str| {
        let out = tmp.join(name);
        let r = doorwatch([
            "simulate",
            "--fleet",
            "--out",
            out.to_str().unwrap(),
            "--config",
            config.to_str().unwrap(),
            "--trains",
            "1",
            "--doors-per-train",
            "2",
            "--days",
            "2",
            "--ops-per-day",
            "3",
            "--threads",
            threads,
        ])
        .success()
        .stdout_has("wrote 12 operations (24 strokes")
        .stdout_has("doors:    2 (1 trains x 2, T01-D1 .. T01-D2), 6 operations each")
        .stdout_has("faulty:   1 doors")
        .stdout_has("growth 2 operations")
        .stdout_has("events:   1 repairs, 0 routine maintenance");
        (r.stdout(), folder_bytes(&out))
    };
    let (stdout, serial) = run("a", "1");
    let (_, parallel) = run("b", "2");
    assert!(serial == parallel, "serial and parallel fleet runs differ");
    assert!(stdout.contains("ambient:"), "{stdout}");
    let answers = read(&tmp.join("a/answers.csv"));
    let faulty: Vec<&str> = answers
        .lines()
        .filter(|l| !l.contains(",normal,"))
        .collect();
    // The header and one door's 0.5, 1 (growth 2), 1 (one more); then repaired.
    assert_eq!(faulty.len(), 1 + 3, "{answers}");
    doorwatch(["inspect", tmp.join("a").to_str().unwrap()])
        .success()
        .stdout_has("12");
    doorwatch([
        "simulate",
        "--out",
        tmp.join("c").to_str().unwrap(),
        "--trains",
        "2",
    ])
    .failure()
    .stderr_has("--fleet");
}
