//! CLI tests: the fleet runner (archives, Parquet, `--out`, interruption and `--resume`).

use crate::util::{TempDir, bin, doorwatch};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// Simulates `n` operations at 1 ms into `out` (seed `seed`).
fn simulate(out: &Path, n: usize, seed: u64) {
    doorwatch([
        "simulate",
        "--out",
        s(out),
        "-n",
        &n.to_string(),
        "--seed",
        &seed.to_string(),
        "--sample-period",
        "1ms",
    ])
    .success();
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The rows of member `name` in an archive output, without the `dataset` field.
fn member_rows(text: &str, name: &str) -> Vec<String> {
    text.lines()
        .filter_map(|l| l.strip_prefix(&format!("{name},")))
        .map(String::from)
        .collect()
}

#[test]
fn an_archive_streams_every_member_with_a_dataset_column() {
    let tmp = TempDir::new("fleet-archive");
    let arch = tmp.join("archive");
    simulate(&arch.join("2025-03-01/T01"), 6, 1);
    simulate(&arch.join("2025-03-02"), 4, 2);
    doorwatch([
        "convert",
        s(&arch.join("2025-03-02")),
        "--to",
        s(&arch.join("more.jsonl")),
    ])
    .success();
    std::fs::write(arch.join("notes.txt"), "not data").expect("write");
    // The JSON Lines member has no dataset.toml: the archive's own says Kt for it.
    doorwatch(["estimate", s(&arch)])
        .failure()
        .stderr_has("(no torque_constant) differ");
    std::fs::write(arch.join("dataset.toml"), "torque_constant = 0.2024\n").expect("write");
    let run = doorwatch(["estimate", s(&arch)])
        .success()
        .stderr_has("notes.txt")
        .stderr_has("14 operation(s), 28 row(s)");
    let out = run.stdout();
    assert!(out.starts_with("dataset,operation_id,"), "{out}");
    assert_eq!(out.lines().count(), 1 + 28);
    // Each member's rows equal `estimate` on the member alone, in the archive's order.
    for (name, path) in [
        ("2025-03-01/T01", arch.join("2025-03-01/T01")),
        ("2025-03-02", arch.join("2025-03-02")),
        ("more.jsonl", arch.join("more.jsonl")),
    ] {
        let alone = doorwatch(["estimate", s(&path), "--torque-constant", "0.2024"])
            .success()
            .stdout();
        let want: Vec<String> = alone.lines().skip(1).map(String::from).collect();
        assert_eq!(member_rows(&out, name), want, "member {name}");
    }
    let names: Vec<&str> = out
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').next())
        .collect();
    assert_eq!(names.first(), Some(&"2025-03-01/T01"));
    assert_eq!(names.last(), Some(&"more.jsonl"));
    // JSON Lines output carries the member too.
    let jl = doorwatch(["estimate", s(&arch), "--format", "jsonl"])
        .success()
        .stdout();
    let first: serde_json::Value =
        serde_json::from_str(jl.lines().next().expect("a line")).expect("json");
    assert_eq!(first["dataset"], "2025-03-01/T01");
    // Formats that need every row in memory are refused, with the alternative.
    doorwatch(["estimate", s(&arch), "--format", "table"])
        .failure()
        .stderr_has("--format csv");
    doorwatch(["estimate", s(&arch), "--truth"])
        .failure()
        .stderr_has("--truth");
}

/// The number of checkpoint lines in a journal.
fn checkpoints(journal: &Path) -> usize {
    std::fs::read_to_string(journal)
        .map(|t| t.lines().filter(|l| l.contains("\"cursor\"")).count())
        .unwrap_or(0)
}

#[test]
fn a_killed_run_resumes_to_exactly_the_uninterrupted_output() {
    let tmp = TempDir::new("fleet-resume");
    let ds = tmp.join("rig");
    simulate(&ds, 48, 5);
    let reference = tmp.join("reference.csv");
    doorwatch(["estimate", s(&ds), "--out", s(&reference)]).success();
    let want = read(&reference);
    assert_eq!(want.lines().count(), 1 + 96);

    let out = tmp.join("params.csv");
    let partial = tmp.join("params.csv.partial");
    let journal = tmp.join("params.csv.journal");
    // One thread, a checkpoint after every round (8 operations), a pause between rounds:
    // the run is killed somewhere in the middle.
    let mut child = Command::new(bin())
        .args(["estimate", s(&ds), "--out", s(&out), "--checkpoint", "0"])
        .env("RAYON_NUM_THREADS", "1")
        .env("DOORWATCH_FLEET_DELAY_MS", "150")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn doorwatch");
    let t0 = Instant::now();
    while checkpoints(&journal) < 3 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no checkpoints after 60 s: {:?}",
            std::fs::read_to_string(&journal)
        );
        assert!(
            child.try_wait().expect("wait").is_none(),
            "finished before it was killed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("kill");
    let _ = child.wait();
    assert!(
        !out.exists(),
        "the output appears only when the run completes"
    );
    let done = read(&partial);
    assert!(
        done.lines().count() > 1 && done.lines().count() < 97,
        "{done}"
    );
    // A torn write after the last checkpoint, in both files.
    let mut torn = std::fs::OpenOptions::new()
        .append(true)
        .open(&partial)
        .expect("open");
    std::io::Write::write_all(&mut torn, b"op-x,T01-D1,3,open,half a ro").expect("write");
    let mut torn = std::fs::OpenOptions::new()
        .append(true)
        .open(&journal)
        .expect("open");
    std::io::Write::write_all(&mut torn, b"{\"seq\": 99, \"cursor\": {\"pa").expect("write");

    // Other settings are refused, with both fingerprints shown.
    doorwatch([
        "estimate",
        s(&ds),
        "--out",
        s(&out),
        "--resume",
        "--lif-window",
        "40",
    ])
    .failure()
    .stderr_has("other settings");
    // Starting again without --resume or --force is refused.
    doorwatch(["estimate", s(&ds), "--out", s(&out)])
        .failure()
        .stderr_has("--resume");
    doorwatch(["estimate", s(&ds), "--out", s(&out), "--resume"])
        .success()
        .stderr_has("resuming")
        .stderr_has("48 operation(s), 96 row(s)");
    assert_eq!(
        read(&out),
        want,
        "resumed output differs from the uninterrupted one"
    );
    assert!(!journal.exists() && !partial.exists());
    doorwatch(["estimate", s(&ds), "--out", s(&out), "--resume"])
        .failure()
        .stderr_has("nothing to resume");
    doorwatch(["estimate", s(&ds), "--out", s(&out)])
        .failure()
        .stderr_has("--force");
    doorwatch([
        "estimate",
        s(&ds),
        "--out",
        s(&out),
        "--force",
        "--format",
        "jsonl",
    ])
    .success();
    assert_eq!(read(&out).lines().count(), 96);
}

/// The stroke file of operation `id`'s opening stroke.
fn stroke_file(ds: &Path, id: &str) -> PathBuf {
    let manifest = read(&ds.join("manifest.csv"));
    let line = manifest
        .lines()
        .find(|l| l.starts_with(&format!("{id},")) && l.contains(",open,"))
        .unwrap_or_else(|| panic!("no operation {id}"));
    ds.join(line.rsplit(',').next().expect("file"))
}

#[test]
fn a_bad_operation_stops_the_run_and_resume_goes_on_once_it_is_fixed() {
    let tmp = TempDir::new("fleet-fix");
    let ds = tmp.join("rig");
    simulate(&ds, 20, 9);
    let reference = tmp.join("reference.csv");
    doorwatch(["estimate", s(&ds), "--out", s(&reference)]).success();
    let ids: Vec<String> = read(&ds.join("manifest.csv"))
        .lines()
        .skip(1)
        .step_by(2)
        .map(|l| l.split(',').next().unwrap_or("").to_string())
        .collect();
    let bad = stroke_file(&ds, &ids[13]);
    let good = read(&bad);
    let mut lines: Vec<&str> = good.lines().collect();
    lines[5] = "0.004,1.5,oops,0.1";
    std::fs::write(&bad, lines.join("\n") + "\n").expect("write");

    let out = tmp.join("p.csv");
    doorwatch(["estimate", s(&ds), "--out", s(&out), "--checkpoint", "0"])
        .failure()
        .stderr_has(":6:3:")
        .stderr_has("--resume");
    let kept = read(&tmp.join("p.csv.partial"));
    assert_eq!(
        kept.lines().count(),
        1 + 2 * 13,
        "the operations before the bad one are kept"
    );
    // With --skip-bad the run would go on, but the settings differ: refused.
    doorwatch([
        "estimate",
        s(&ds),
        "--out",
        s(&out),
        "--resume",
        "--skip-bad",
    ])
    .failure()
    .stderr_has("other settings");
    std::fs::write(&bad, &good).expect("write");
    doorwatch(["estimate", s(&ds), "--out", s(&out), "--resume"]).success();
    assert_eq!(read(&out), read(&reference));

    // In skip mode the bad operation is left out, reported, and listed again at the end.
    std::fs::write(&bad, lines.join("\n") + "\n").expect("write");
    let out2 = tmp.join("q.csv");
    doorwatch(["estimate", s(&ds), "--out", s(&out2), "--skip-bad"])
        .success()
        .stderr_has("skipped 1 operation(s):")
        .stderr_has(&format!("operation {}", ids[13]));
    assert_eq!(read(&out2).lines().count(), 1 + 2 * 19);
}

#[cfg(feature = "parquet")]
#[test]
fn a_parquet_archive_gives_the_rows_of_its_dataset() {
    let tmp = TempDir::new("fleet-parquet");
    let ds = tmp.join("rig");
    simulate(&ds, 40, 4);
    let pq = tmp.join("rig.parquet");
    doorwatch(["convert", s(&ds), "--to", s(&pq)])
        .success()
        .stdout_has("Parquet");
    let want = doorwatch(["estimate", s(&ds)]).success().stdout();
    let got = doorwatch(["estimate", s(&pq)]).success().stdout();
    assert_eq!(
        got, want,
        "the torque constant travels in the file metadata too"
    );
    // Parquet → folder → Parquet: the same operations.
    let back = tmp.join("back");
    doorwatch(["convert", s(&pq), "--to", s(&back)]).success();
    let again = doorwatch(["estimate", s(&back)]).success().stdout();
    assert_eq!(again, want);
    // Resumable by row group (16 operations each here).
    let out = tmp.join("p.jsonl");
    doorwatch(["estimate", s(&pq), "--out", s(&out), "--format", "jsonl"]).success();
    assert_eq!(read(&out).lines().count(), 80);
}
