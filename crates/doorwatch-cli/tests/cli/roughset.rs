//! CLI tests: `doorwatch roughset` on the paper's Table 5 fixture.

use crate::util::{TempDir, doorwatch};
use std::collections::BTreeSet;
use std::path::PathBuf;

fn table5() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../doorwatch/tests/fixtures/roughset/table5.csv")
}

fn set(v: &serde_json::Value) -> BTreeSet<String> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap().to_string())
        .collect()
}

#[test]
fn table5_fault_rows_print_core_reducts_and_the_18_rules() {
    let t = table5();
    let run = doorwatch([
        "roughset",
        t.to_str().unwrap(),
        "--decision",
        "Fault",
        "--id",
        "Sample",
        "--rows",
        "4..9",
    ])
    .success()
    .stdout_has("consistent: yes")
    .stdout_has("core: {A2}")
    .stdout_has("reducts (4):")
    .stdout_has("{A0, A2}")
    .stdout_has("{A2, A4, A7}")
    .stdout_has("{A2, A3, A6, A7}")
    .stdout_has("{A1, A2, A3, A7}")
    .stdout_has("IF A0 = 1 AND A2 = 1 THEN Fault = 1")
    .stdout_has("IF A1 = 2 AND A2 = 2 AND A3 = 2 AND A7 = 2 THEN Fault = 2");
    let rules = run
        .stdout()
        .lines()
        .filter(|l| l.trim_start().starts_with("Rule"))
        .count();
    run.check(rules == 18, "expected 18 rules");
}

#[test]
fn table5_json_has_the_documented_fields() {
    let t = table5();
    let run = doorwatch([
        "roughset",
        t.to_str().unwrap(),
        "--decision",
        "Fault",
        "--id",
        "Sample",
        "--format",
        "json",
    ])
    .success();
    let v: serde_json::Value = serde_json::from_str(&run.stdout()).expect("JSON on stdout");
    assert_eq!(v["consistent"], true);
    assert_eq!(v["gamma"], 1.0);
    assert_eq!(set(&v["core"]), ["A2".to_string()].into());
    let reducts = v["reducts"].as_array().unwrap();
    // All 9 objects: 8 reducts (brute force, fixtures/roughset/expected.json), each with A2.
    assert_eq!(reducts.len(), 8);
    assert!(reducts.iter().all(|r| set(r).contains("A2")));
    let rules = v["rules"].as_array().unwrap();
    assert!(!rules.is_empty());
    for r in rules {
        assert!(r["conditions"].is_object());
        assert!(r["decision"].is_string());
        assert!(r["support"].as_u64().unwrap() >= 1);
        assert_eq!(r["accuracy"], 1.0);
    }
    // Same answer for the fault rows through --drop-decision.
    let run = doorwatch([
        "roughset",
        t.to_str().unwrap(),
        "-d",
        "Fault",
        "--id",
        "Sample",
        "--drop-decision",
        "0",
        "--rules",
        "minimal",
        "--format",
        "json",
    ])
    .success();
    let v: serde_json::Value = serde_json::from_str(&run.stdout()).unwrap();
    assert_eq!(v["reducts"].as_array().unwrap().len(), 4);
    assert_eq!(v["rule_kind"], "minimal");
    assert_eq!(v["rules"].as_array().unwrap().len(), 20);
}

#[test]
fn bad_input_gets_clear_errors() {
    let dir = TempDir::new("roughset-bad");
    let p = dir.join("bad.csv");
    std::fs::write(&p, "a,b,d\n1,2,x\n1,2\n").unwrap();
    doorwatch(["roughset", p.to_str().unwrap(), "--decision", "d"])
        .failure()
        .stderr_has("bad.csv")
        .stderr_has("line 3");
    doorwatch(["roughset", p.to_str().unwrap(), "--decision", "nope"])
        .failure()
        .stderr_has("no decision column `nope`");
    let t = table5();
    doorwatch([
        "roughset",
        t.to_str().unwrap(),
        "-d",
        "Fault",
        "--rows",
        "4..12",
    ])
    .failure()
    .stderr_has("row 12 does not exist");
    doorwatch(["roughset", "/nonexistent/t.csv", "-d", "Fault"])
        .failure()
        .stderr_has("cannot read /nonexistent/t.csv");
}

#[test]
fn a_key_column_is_warned_about_and_id_keeps_it_out() {
    let t = table5();
    let t = t.to_str().unwrap();
    doorwatch(["roughset", t, "--decision", "Fault"])
        .success()
        .stderr_has("column `Sample` has a different value in each of the 9 objects")
        .stderr_has("--id Sample")
        .stdout_has("R1  {Sample}");
    let run = doorwatch(["roughset", t, "--decision", "Fault", "--id", "Sample"])
        .success()
        .stdout_has("core: {A2}");
    let warned = run.stderr().contains("warning");
    run.check(!warned, "no warning with --id");
}
