//! CLI tests: the diagnosis pipeline — `train`, `diagnose`, `evaluate`, `demo`.

use crate::util::{TempDir, doorwatch};
use std::sync::OnceLock;

/// A small simulated experiment shared by the tests: a training set (40 healthy, 8
/// roller, 8 nut) and a test set (3 conditions × 4 settings × 3), and a model.
struct Experiment {
    dir: TempDir,
}

impl Experiment {
    fn train(&self) -> String {
        self.dir.join("train").display().to_string()
    }
    fn test(&self) -> String {
        self.dir.join("test").display().to_string()
    }
    fn model(&self) -> String {
        self.dir.join("model.json").display().to_string()
    }
}

fn experiment() -> &'static Experiment {
    static E: OnceLock<Experiment> = OnceLock::new();
    E.get_or_init(|| {
        let dir = TempDir::new("pipeline-exp");
        let e = Experiment { dir };
        doorwatch([
            "simulate",
            "--out",
            &e.train(),
            "-n",
            "56",
            "--mix",
            "normal=5,roller=1,nut=1",
            "--severity",
            "0.5..1",
            "--doors",
            "3",
            "--seed",
            "21",
        ])
        .success();
        doorwatch([
            "simulate",
            "--out",
            &e.test(),
            "-n",
            "36",
            "--severity",
            "0.5..1",
            "--doors",
            "3",
            "--seed",
            "22",
        ])
        .success();
        doorwatch(["train", &e.train(), "--out", &e.model()])
            .success()
            .stdout_has("classes: normal, roller, nut")
            .stdout_has("leave-one-out)")
            .stdout_has("directional test along roller, nut: α = 0.0001")
            .stdout_has("wrote");
        e
    })
}

#[test]
fn simulate_train_diagnose_evaluate_reaches_its_accuracy() {
    let e = experiment();
    // diagnose: one CSV row per operation, with the documented leading columns.
    let run = doorwatch(["diagnose", &e.test(), "--model", &e.model()]).success();
    let out = run.stdout();
    let mut lines = out.lines();
    let header = lines.next().unwrap_or_default().to_string();
    assert!(
        header.starts_with("operation_id,door_id,profile_s,verdict,class,method,J_c,alpha_c,beta_c,J_o,alpha_o,beta_o"),
        "{header}"
    );
    for col in [
        "spe",
        "t2",
        "spe_limit",
        "t2_limit",
        "top_contributor",
        "rules",
        "reason",
    ] {
        assert!(header.split(',').any(|h| h == col), "missing column {col}");
    }
    let rows: Vec<&str> = lines.collect();
    let _ = run.check(rows.len() == 36, "36 rows expected");
    // evaluate --format json: the accuracy the pipeline reaches on this small set.
    let report = e.dir.join("report");
    let run = doorwatch([
        "evaluate",
        &e.test(),
        "--model",
        &e.model(),
        "--format",
        "json",
        "--report",
        &report.display().to_string(),
    ])
    .success();
    let v: serde_json::Value = serde_json::from_str(&run.stdout()).expect("evaluate JSON");
    assert_eq!(v["operations"], 36);
    assert_eq!(v["settings"], serde_json::json!([2.5, 3.0, 3.5, 4.0]));
    let sig = v["per_method"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["method"] == "signature")
        .expect("signature method");
    let overall = sig["overall"].as_f64().unwrap();
    // Faults at 50–100 % of Table 4 on the rig: a broken stage would fall far below.
    let run = run.check(
        overall >= 90.0,
        &format!("signature accuracy {overall} % < 90 %"),
    );
    assert!(
        v["per_method"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["method"] == "paper")
    );
    let fa = v["detection"]["false_alarm_rate"].as_f64().unwrap();
    let _ = run.check(fa <= 25.0, &format!("false alarms {fa} %"));
    // The report: index.html and the SVGs, self-contained.
    let html = std::fs::read_to_string(report.join("index.html")).unwrap();
    assert!(html.contains("Table 7") && html.contains("spe.svg"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "no external links"
    );
    for f in [
        "spe.svg",
        "t2.svg",
        "offsets.svg",
        "traces.svg",
        "confusion-signature.svg",
    ] {
        let s = std::fs::read_to_string(report.join(f)).unwrap();
        assert!(s.starts_with("<svg") && s.contains("</svg>"), "{f}");
    }
    // The table form prints the paper's figures beside ours.
    doorwatch(["evaluate", &e.test(), "--model", &e.model()])
        .success()
        .stdout_has("Table 7")
        .stdout_has("paper:")
        .stdout_has("93.75")
        .stdout_has("Table 4")
        .stdout_has("confusion matrix");
}

#[test]
fn an_unestimable_stroke_is_reported_undetermined_not_dropped() {
    let e = experiment();
    let dir = TempDir::new("pipeline-bad");
    let bad = dir.join("test");
    copy_dir(std::path::Path::new(&e.test()), &bad);
    // Freeze the angle of one opening stroke and take its current away: the door "does
    // not move" and was not driven (with the current it would be a stalled door: a
    // fault, tested in the library).
    let manifest = std::fs::read_to_string(bad.join("manifest.csv")).unwrap();
    let row = manifest
        .lines()
        .skip(1)
        .find(|l| l.contains(",open,"))
        .unwrap()
        .to_string();
    let id = row.split(',').next().unwrap().to_string();
    let file = row.rsplit(',').next().unwrap();
    let text = std::fs::read_to_string(bad.join(file)).unwrap();
    let mut out = String::new();
    for (k, l) in text.lines().enumerate() {
        if k == 0 {
            out.push_str(l);
        } else {
            let mut f: Vec<&str> = l.split(',').collect();
            f[1] = "0";
            f[3] = "1.5";
            out.push_str(&f.join(","));
        }
        out.push('\n');
    }
    std::fs::write(bad.join(file), out).unwrap();
    let run = doorwatch([
        "diagnose",
        &bad.display().to_string(),
        "--model",
        &e.model(),
    ])
    .success();
    let stdout = run.stdout();
    let rows: Vec<&str> = stdout.lines().skip(1).collect();
    assert_eq!(rows.len(), 36, "no operation dropped");
    let mine = rows
        .iter()
        .find(|r| r.split(',').next() == Some(id.as_str()))
        .unwrap();
    let check = mine.contains(",undetermined,unknown,") && mine.contains("does not move");
    let what = format!("row of {id}: {mine}");
    run.check(check, &what).stderr_has("undetermined unknown 1");
}

fn copy_dir(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn bad_models_and_options_give_clear_errors() {
    let e = experiment();
    let dir = TempDir::new("pipeline-errors");
    // Not a model.
    let not = dir.join("not-a-model.json");
    std::fs::write(
        &not,
        "{\"format\": \"doorwatch-pca\", \"format_version\": 1}",
    )
    .unwrap();
    doorwatch(["diagnose", &e.test(), "--model", &not.display().to_string()])
        .failure()
        .stderr_has("not a doorwatch door model");
    // An incompatible version.
    let text = std::fs::read_to_string(e.model()).unwrap();
    let v9 = dir.join("v9.json");
    std::fs::write(
        &v9,
        text.replacen("\"format_version\": 5", "\"format_version\": 9", 1),
    )
    .unwrap();
    doorwatch(["evaluate", &e.test(), "--model", &v9.display().to_string()])
        .failure()
        .stderr_has("format version 9")
        .stderr_has("retrain");
    // A missing model file names the file.
    doorwatch(["diagnose", &e.test(), "--model", "/nonexistent/model.json"])
        .failure()
        .stderr_has("/nonexistent/model.json");
    // A dataset without healthy operations cannot train.
    let faults = dir.join("faults");
    doorwatch([
        "simulate",
        "--out",
        &faults.display().to_string(),
        "-n",
        "8",
        "--mix",
        "roller=1",
    ])
    .success();
    doorwatch([
        "train",
        &faults.display().to_string(),
        "--out",
        &dir.join("m.json").display().to_string(),
    ])
    .failure()
    .stderr_has("healthy");
    // Bad option values name the option.
    doorwatch([
        "train",
        &e.train(),
        "--out",
        &dir.join("m.json").display().to_string(),
        "--alpha",
        "1.5",
    ])
    .failure()
    .stderr_has("alpha");
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--method",
        "nearest",
    ])
    .failure()
    .stderr_has("paper");
    // --print-config shows every setting.
    doorwatch(["train", "--print-config"])
        .success()
        .stdout_has("method = \"signature\"")
        .stdout_has("[pca]")
        .stdout_has("held_out_reference = true")
        .stdout_has("spe_cv = true")
        .stdout_has("directional_alpha = 0.0001")
        .stdout_has("[classifier]");
}

#[test]
fn other_methods_and_formats() {
    let e = experiment();
    let run = doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--method",
        "paper",
        "--format",
        "jsonl",
    ])
    .success();
    let lines: Vec<serde_json::Value> = run
        .stdout()
        .lines()
        .map(|l| serde_json::from_str(l).expect("jsonl"))
        .collect();
    assert_eq!(lines.len(), 36);
    assert!(lines.iter().all(|d| d["method"] == "paper"));
    assert!(
        lines
            .iter()
            .any(|d| d["verdict"] == "fault" && !d["rules"].as_array().unwrap().is_empty())
    );
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--format",
        "table",
        "--threads",
        "1",
    ])
    .success()
    .stdout_has("verdict")
    .stdout_has("healthy");
}

#[test]
fn demo_quick_runs_end_to_end() {
    let dir = TempDir::new("pipeline-demo");
    let out = dir.join("demo");
    let run = doorwatch(["demo", "--quick", "--out", &out.display().to_string()]).success();
    run.stdout_has("Table 7")
        .stdout_has("paper:")
        .stdout_has("doorwatch serve --model");
    for f in [
        "model.json",
        "summary.txt",
        "report/index.html",
        "train/manifest.csv",
        "test/manifest.csv",
        "unknown/manifest.csv",
        "fleet/manifest.csv",
        "fleet/events.csv",
        "report/fleet.html",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // The fleet part: per-door state beside the static model, whose false alarms on a
    // cold, spread fleet are far more.
    let summary = std::fs::read_to_string(out.join("summary.txt")).expect("summary");
    let line = summary
        .lines()
        .find(|l| l.starts_with("false alarms after commissioning"))
        .unwrap_or_else(|| panic!("no fleet figures in:\n{summary}"));
    let rates: Vec<f64> = line
        .split('(')
        .skip(1)
        .filter_map(|p| p.split(" %").next()?.trim().parse().ok())
        .collect();
    assert_eq!(rates.len(), 2, "{line}");
    assert!(
        rates[0] <= 2.0 && rates[1] >= 10.0 * rates[0].max(1.0),
        "{line}"
    );
    // A second run into the same folder replaces the first one's content (every part,
    // the fleet too) and prints the same tables.
    let again = doorwatch(["demo", "--quick", "--out", &out.display().to_string()]).success();
    again.stdout_has("Table 7").stdout_has("fleet figures");
    let summary2 = std::fs::read_to_string(out.join("summary.txt")).expect("summary");
    assert_eq!(summary2, summary);
    // A folder that is not a demo is never overwritten.
    let foreign = dir.join("foreign");
    std::fs::create_dir_all(&foreign).unwrap();
    std::fs::write(foreign.join("precious.txt"), "x").unwrap();
    doorwatch(["demo", "--quick", "--out", &foreign.display().to_string()])
        .failure()
        .stderr_has("not a doorwatch demo folder");
    assert!(foreign.join("precious.txt").is_file());
}

#[test]
fn diagnose_streams_archives_and_out_files_like_a_single_dataset() {
    let e = experiment();
    let tmp = TempDir::new("pipeline-fleet");
    let plain = doorwatch(["diagnose", &e.test(), "--model", &e.model()])
        .success()
        .stdout();
    assert_eq!(plain.lines().count(), 1 + 36, "{plain}");
    // --out streams through the fleet runner: the same bytes as standard output.
    let out = tmp.join("diagnoses.csv");
    let out_s = out.display().to_string();
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
    ])
    .success()
    .stderr_has("36 operation(s), 36 row(s)");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), plain);
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
    ])
    .failure()
    .stderr_has("--force");
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
        "--resume",
    ])
    .failure()
    .stderr_has("nothing to resume");
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
        "--format",
        "table",
    ])
    .failure()
    .stderr_has("--format csv or --format jsonl");
    // An archive of two datasets: a leading `dataset` column, each member's rows as the
    // member alone gives them.
    let arch = tmp.join("archive");
    copy_dir(&e.dir.join("test"), &arch.join("day-1"));
    copy_dir(&e.dir.join("test"), &arch.join("day-2"));
    let a = arch.display().to_string();
    let run = doorwatch(["diagnose", &a, "--model", &e.model()]).success();
    let text = run.stdout();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().map(String::from),
        Some(format!("dataset,{}", plain.lines().next().unwrap()))
    );
    for member in ["day-1", "day-2"] {
        let rows: Vec<&str> = text
            .lines()
            .filter_map(|l| l.strip_prefix(&format!("{member},")))
            .collect();
        let want: Vec<&str> = plain.lines().skip(1).collect();
        assert_eq!(rows, want, "member {member}");
    }
    let jl = doorwatch(["diagnose", &a, "--model", &e.model(), "--format", "jsonl"])
        .success()
        .stdout();
    assert_eq!(jl.lines().count(), 72);
    for l in jl.lines() {
        let v: serde_json::Value = serde_json::from_str(l).unwrap();
        assert!(v["dataset"].is_string() && v["verdict"].is_string(), "{l}");
    }
}

#[test]
fn an_interrupted_diagnose_resumes_to_the_uninterrupted_output() {
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};
    let e = experiment();
    let tmp = TempDir::new("pipeline-resume");
    let want = doorwatch(["diagnose", &e.test(), "--model", &e.model()])
        .success()
        .stdout();
    let out = tmp.join("d.csv");
    let out_s = out.display().to_string();
    let journal = tmp.join("d.csv.journal");
    let checkpoints = || {
        std::fs::read_to_string(&journal)
            .map(|t| t.lines().filter(|l| l.contains("\"cursor\"")).count())
            .unwrap_or(0)
    };
    // One thread, a checkpoint after every round, a pause between rounds: killed midway.
    let mut child = Command::new(crate::util::bin())
        .args(["diagnose", &e.test(), "--model", &e.model()])
        .args(["--out", &out_s, "--checkpoint", "0"])
        .env("RAYON_NUM_THREADS", "1")
        .env("DOORWATCH_FLEET_DELAY_MS", "150")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn doorwatch");
    let t0 = Instant::now();
    while checkpoints() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no checkpoints");
        assert!(
            child.try_wait().expect("wait").is_none(),
            "finished before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(!out.exists());
    // Another identification method is another output: refused.
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
        "--resume",
        "--method",
        "paper",
    ])
    .failure()
    .stderr_has("other settings");
    doorwatch([
        "diagnose",
        &e.test(),
        "--model",
        &e.model(),
        "--out",
        &out_s,
        "--resume",
    ])
    .success()
    .stderr_has("resuming")
    .stderr_has("36 operation(s), 36 row(s)");
    assert_eq!(std::fs::read_to_string(&out).unwrap(), want);
}

/// `train` with a training set that has `ambient_c` (a small fleet history added to a
/// rig set) fits the temperature law and prints it with its standard errors; the
/// simulator's law is d ln α / dT = −0.0112 and d ln β / dT = −0.00194 per °C (`simulate
/// --help`), J does not move. Without temperatures nothing is printed or stored.
#[test]
fn train_prints_the_temperature_law_of_a_training_set_with_ambient_c() {
    let e = experiment();
    let dir = TempDir::new("train-temperature");
    let fleet = dir.join("fleet").display().to_string();
    doorwatch([
        "simulate",
        "--fleet",
        "--out",
        &fleet,
        "--trains",
        "1",
        "--doors-per-train",
        "3",
        "--days",
        "15",
        "--ops-per-day",
        "6",
        "--seed",
        "3",
    ])
    .success();
    let model = dir.join("model.json").display().to_string();
    let out = doorwatch(["train", &e.train(), "--add", &fleet, "--out", &model])
        .success()
        .stdout_has("temperature (")
        .stdout_has("d ln x / dT per °C ± standard error")
        .stdout();
    let coef = |name: &str| -> (f64, f64) {
        let line = out
            .lines()
            .map(str::trim)
            .find(|l| l.split_whitespace().next() == Some(name))
            .unwrap_or_else(|| panic!("no {name} line in:\n{out}"));
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f.len(), 4, "{line}");
        let num = |s: &str| s.parse::<f64>().unwrap_or_else(|_| panic!("{line}"));
        (num(f[1]), num(f[3]))
    };
    let law = [
        ("J_c", 0.0),
        ("J_o", 0.0),
        ("alpha_c", -0.0112),
        ("alpha_o", -0.0112),
        ("beta_c", -0.00194),
        ("beta_o", -0.00194),
    ];
    for (name, want) in law {
        let (c, se) = coef(name);
        assert!(
            se > 0.0 && (c - want).abs() <= 4.0 * se + 0.15 * want.abs(),
            "{name}: {c} ± {se} against the simulator's {want}\n{out}"
        );
    }
    let text = std::fs::read_to_string(&model).expect("model");
    assert!(
        text.contains("\"temperature\""),
        "the law is kept in the model"
    );
    // The rig set alone has no ambient_c: no law printed, none in its model file.
    let experiment_model = std::fs::read_to_string(e.model()).expect("model");
    assert!(!experiment_model.contains("\"temperature\""));
    let rig_only = dir.join("rig.json").display().to_string();
    let out = doorwatch(["train", &e.train(), "--out", &rig_only])
        .success()
        .stdout();
    assert!(!out.contains("temperature ("), "{out}");
}
