//! CLI tests: `serve` and `replay` — help, clear errors, a replay with its report, and
//! the kill -9 durability test (every acknowledged operation survives, complete).

use crate::util::{TempDir, bin, doorwatch};
use doorwatch::{Operation, Stroke, Strokes};
use std::collections::BTreeSet;
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn stroke(n: usize, sign: f64, beta: f64) -> Stroke {
    let mut s = Stroke::default();
    for k in 0..n {
        let t = 3.0 * k as f64 / (n - 1) as f64;
        let x = t / 3.0;
        let w = 2.0 * std::f64::consts::PI;
        s.time_s.push(t);
        s.angle_rad.push(sign * 8.0 * (x - (w * x).sin() / w));
        s.current_a
            .push(sign * (0.3 * 8.0 * (1.0 - (w * x).cos()) / 3.0 + beta + 0.001 * (k % 7) as f64));
        s.voltage_v.push(24.0 * sign);
    }
    s
}

fn op(door: &str, id: &str, n: usize, beta: f64) -> Operation {
    Operation {
        operation_id: id.into(),
        door_id: door.into(),
        profile_s: 3.0,
        label: None,
        started_at: None,
        ambient_c: None,
        strokes: Strokes {
            open: stroke(n, 1.0, beta),
            close: stroke(n, -1.0, 0.8),
        },
    }
}

/// Writes a JSON Lines dataset of `count` operations over 12 doors of 3 trains.
pub(crate) fn dataset(path: &Path, count: usize, n: usize) {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).expect("create dataset"));
    for k in 0..count {
        let door = format!("T0{}-D{}", 1 + k % 3, 1 + k % 4);
        let beta = if k % 10 == 9 { 2.5 } else { 0.8 };
        serde_json::to_writer(&mut f, &op(&door, &format!("{k}"), n, beta)).expect("write");
        f.write_all(b"\n").expect("write");
    }
}

/// A `doorwatch serve` child process; its stderr goes to a file printed on failure.
pub(crate) struct Serve {
    child: Child,
    pub(crate) url: String,
    log: std::path::PathBuf,
    _stdout: BufReader<std::process::ChildStdout>,
}

impl Serve {
    pub(crate) fn start(db: &Path, log: &Path, extra: &[&str]) -> Serve {
        Serve::start_with(&["--fake-diagnoser"], db, log, extra)
    }
    /// Starts `serve` on loopback without authentication (`--no-auth`): the tests of
    /// the data path; `tokens_guard_serve_and_replay` tests authentication.
    fn start_with(model: &[&str], db: &Path, log: &Path, extra: &[&str]) -> Serve {
        let mut args = vec!["--no-auth"];
        args.extend_from_slice(extra);
        Serve::start_secured(model, db, log, &args)
    }
    /// Starts `serve` with `model` (`--fake-diagnoser` or `--model PATH`).
    fn start_secured(model: &[&str], db: &Path, log: &Path, extra: &[&str]) -> Serve {
        let mut cmd = Command::new(bin());
        cmd.arg("serve")
            .args(model)
            .args(["--listen", "127.0.0.1:0", "--db"])
            .arg(db)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(log).expect("log"));
        let mut child = cmd.spawn().expect("spawn doorwatch serve");
        let stdout = child.stdout.take().expect("stdout");
        let mut first = String::new();
        let mut stdout = BufReader::new(stdout);
        stdout.read_line(&mut first).expect("read first line");
        let url = first
            .trim()
            .strip_prefix("doorwatch serve: listening on ")
            .unwrap_or_else(|| {
                panic!(
                    "unexpected first line {first:?}; stderr:\n{}",
                    std::fs::read_to_string(log).unwrap_or_default()
                )
            })
            .to_string();
        Serve {
            child,
            url,
            log: log.to_path_buf(),
            _stdout: stdout,
        }
    }
    pub(crate) fn stderr(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `token` and `export` take the PostgreSQL password from `--db-password-file` as `serve` does: the
/// file is read (and bounded) before any connection, and its problems are named.
#[test]
fn token_reads_the_database_password_file() {
    let dir = TempDir::new("token-pw");
    let url = "postgres://doorwatch@127.0.0.1:1/doorwatch";
    let missing = dir.join("missing.txt");
    doorwatch([
        "token",
        "list",
        "--db",
        url,
        "--db-password-file",
        missing.to_str().expect("p"),
    ])
    .failure()
    .stderr_has("password file")
    .stderr_has("missing.txt");
    let long = dir.join("long.txt");
    std::fs::write(&long, "x".repeat(100_000)).expect("write");
    doorwatch([
        "token",
        "revoke",
        "--db",
        url,
        "--db-password-file",
        long.to_str().expect("p"),
        "t",
    ])
    .failure()
    .stderr_has("longer than");
    // `export` takes a PostgreSQL history the same way.
    doorwatch([
        "export",
        "--db",
        url,
        "--db-password-file",
        missing.to_str().expect("p"),
        "--out",
        dir.join("x.jsonl").to_str().expect("p"),
    ])
    .failure()
    .stderr_has("missing.txt");
    // A readable password gets as far as connecting (nothing listens on port 1).
    let ok = dir.join("pw.txt");
    std::fs::write(&ok, "secret\n").expect("write");
    let out = doorwatch([
        "token",
        "create",
        "--db",
        url,
        "--db-password-file",
        ok.to_str().expect("p"),
        "--name",
        "n",
        "--scope",
        "read",
    ])
    .failure();
    assert!(!out.stderr().contains("password file"), "{}", out.stderr());
    assert!(!out.stderr().contains("secret"), "{}", out.stderr());
}

/// `token create` prints a token once; `serve` then refuses requests without it,
/// `replay --token-file` writes with it, `token list` shows it without its secret, and
/// `token revoke` stops it; `serve --no-auth` is refused off loopback.
#[test]
fn tokens_guard_serve_and_replay() {
    let dir = TempDir::new("tokens");
    let db = dir.join("h.sqlite");
    let dbs = db.to_str().expect("path");
    let created = doorwatch([
        "token", "create", "--db", dbs, "--name", "train-01", "--scope", "ingest", "--doors", "T0*",
    ])
    .success();
    let token = created.stdout().trim().to_string();
    assert!(token.starts_with("dw_") && token.len() == 84, "{token:?}");
    let file = dir.join("token.txt");
    std::fs::write(&file, format!("{token}\n")).expect("write token");
    doorwatch([
        "token", "create", "--db", dbs, "--name", "x", "--scope", "writer",
    ])
    .failure()
    .stderr_has("unknown scope `writer`");
    doorwatch([
        "token", "create", "--db", dbs, "--name", "r", "--scope", "read", "--doors", "T01-*",
    ])
    .failure()
    .stderr_has("needs the ingest scope");
    let listed = doorwatch(["token", "list", "--db", dbs, "--json"]).success();
    assert!(listed.stdout().contains("train-01") && !listed.stdout().contains(&token[20..]));
    let serve = Serve::start_secured(
        &["--fake-diagnoser"],
        &db,
        &dir.join("s.log"),
        &["--log", "info"],
    );
    let data = dir.join("ops.jsonl");
    dataset(&data, 6, 60);
    // Without the token: every operation refused (exit 1).
    doorwatch(["replay", data.to_str().expect("p"), "--to", &serve.url])
        .failure()
        .stdout_has("HTTP 401");
    let fdata = file.to_str().expect("p");
    doorwatch([
        "replay",
        data.to_str().expect("p"),
        "--to",
        &serve.url,
        "--token-file",
        fdata,
    ])
    .success()
    .stdout_has("replayed 6 operations");
    assert!(
        serve.stderr().contains("train-01"),
        "uses are logged by name"
    );
    doorwatch(["token", "revoke", "--db", dbs, "train-01"])
        .success()
        .stdout_has("revoked token `train-01`");
    std::thread::sleep(Duration::from_millis(2_200));
    let more = dir.join("more.jsonl");
    let mut f = std::fs::File::create(&more).expect("create");
    serde_json::to_writer(&mut f, &op("T01-D1", "late", 60, 0.8)).expect("write");
    doorwatch([
        "replay",
        more.to_str().expect("p"),
        "--to",
        &serve.url,
        "--token-file",
        fdata,
    ])
    .failure();
    drop(serve);
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--no-auth",
        "--listen",
        "0.0.0.0:0",
        "--db",
        dbs,
    ])
    .failure()
    .stderr_has("loopback");
}

fn lines(path: &Path) -> Vec<String> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| !l.is_empty())
        .map(str::to_string)
        .collect()
}

#[test]
fn serve_help_teaches_the_options() {
    let run = doorwatch(["serve", "--help"]).success();
    for s in [
        "--model",
        "--db",
        "--listen",
        "--mqtt",
        "--mqtt-share",
        "--keep-samples",
        "synchronous=FULL",
        "openapi.json",
    ] {
        assert!(
            run.stdout().contains(s),
            "serve --help lacks {s}:\n{}",
            run.stdout()
        );
    }
    let run = doorwatch(["replay", "--help"]).success();
    for s in [
        "--to",
        "--rate",
        "--concurrency",
        "--ack-log",
        "--mqtt",
        "--cbor",
        "percentiles",
        "Examples",
    ] {
        assert!(
            run.stdout().contains(s),
            "replay --help lacks {s}:\n{}",
            run.stdout()
        );
    }
}

#[test]
fn serve_refuses_a_missing_model_and_a_busy_port_clearly() {
    let dir = TempDir::new("serve-errors");
    doorwatch(["serve", "--model"]).failure();
    doorwatch([
        "serve",
        "--model",
        dir.join("nope.json").to_str().expect("utf8"),
    ])
    .failure()
    .stderr_has("no such model file");
    let busy = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let addr = busy.local_addr().expect("addr").to_string();
    let db = dir.join("d.sqlite");
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--listen",
        &addr,
        "--db",
        db.to_str().expect("utf8"),
    ])
    .failure()
    .stderr_has(&format!("cannot listen on {addr}"));
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--listen",
        "localhost",
        "--db",
        db.to_str().expect("utf8"),
    ])
    .failure()
    .stderr_has("is not IP:PORT");
    doorwatch(["serve", "--fake-diagnoser", "--max-body", "lots"])
        .failure()
        .stderr_has("expected a number of bytes");
    // MQTT security: no password on the command line; a missing password file, a
    // filter without a door level and TLS files on plain MQTT are clear errors.
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--mqtt",
        "mqtt://127.0.0.1:1",
        "--mqtt-user",
        "u",
        "--mqtt-password",
        "secret",
    ])
    .failure()
    .stderr_has("--mqtt-password");
    let missing = dir.join("no-password-file");
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--mqtt",
        "mqtts://127.0.0.1:1",
        "--mqtt-user",
        "u",
        "--mqtt-password-file",
        missing.to_str().expect("utf8"),
    ])
    .failure()
    .stderr_has("MQTT password file");
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--mqtt",
        "mqtt://127.0.0.1:1",
        "--mqtt-topic",
        "doorwatch/operations",
    ])
    .failure()
    .stderr_has("exactly one `+` level");
    doorwatch([
        "serve",
        "--fake-diagnoser",
        "--mqtt",
        "mqtt://127.0.0.1:1",
        "--mqtt-ca",
        "ca.pem",
    ])
    .failure()
    .stderr_has("need an mqtts:// broker URL");
}

#[test]
fn replay_reports_counts_throughput_and_latency() {
    let dir = TempDir::new("replay-report");
    let ds = dir.join("ops.jsonl");
    dataset(&ds, 30, 100);
    let serve = Serve::start(&dir.join("h.sqlite"), &dir.join("serve.log"), &[]);
    let run = doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve.url,
        "--concurrency",
        "3",
    ])
    .success();
    let out = run.stdout();
    assert!(out.contains("replayed 30 operations"), "{out}");
    assert!(
        out.contains("acknowledged 30 (30 new, 0 already stored), refused 0, failed 0"),
        "{out}"
    );
    assert!(out.contains("p50") && out.contains("p99"), "{out}");
    // Again, as CBOR: all idempotent duplicates (the same content as the JSON bodies).
    let run = doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve.url,
        "--json",
        "--cbor",
    ])
    .success();
    let r: serde_json::Value = serde_json::from_str(&run.stdout()).expect("json report");
    assert_eq!(
        (r["accepted"].as_u64(), r["duplicates"].as_u64()),
        (Some(0), Some(30)),
        "{r}"
    );
    // Copies of a repeat are new operations the service accepts (ids in its alphabet).
    doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve.url,
        "--repeat",
        "2",
    ])
    .success()
    .stdout_has("acknowledged 60 (30 new, 30 already stored), refused 0, failed 0");
    // Nowhere to send: not acknowledged, exit status 1, the reason printed.
    drop(serve);
    doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        "http://127.0.0.1:9",
        "--timeout",
        "5",
    ])
    .failure()
    .stderr_has("30 of 30 operations were not acknowledged");
}

/// kill -9 of the server in the middle of a replay loses no acknowledged operation and
/// leaves no partial row.
#[test]
fn kill_9_during_a_replay_loses_no_acknowledged_operation() {
    let dir = TempDir::new("kill9");
    let ds = dir.join("ops.jsonl");
    let total = 600;
    dataset(&ds, total, 200);
    let db = dir.join("history.sqlite");
    let acks = dir.join("acked.tsv");
    let mut serve = Serve::start(&db, &dir.join("serve1.log"), &["--keep-samples"]);
    let replay = Command::new(bin())
        .args([
            "replay",
            ds.to_str().expect("utf8"),
            "--to",
            &serve.url,
            "--rate",
            "300",
            "--concurrency",
            "8",
            "--timeout",
            "5",
            "--ack-log",
        ])
        .arg(&acks)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn replay");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines(&acks).len() < 100 {
        assert!(
            Instant::now() < deadline,
            "replay made no progress; serve stderr:\n{}",
            serve.stderr()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    serve.child.kill().expect("kill -9"); // SIGKILL
    serve.child.wait().expect("reap");
    let out = replay.wait_with_output().expect("replay output");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        !out.status.success(),
        "the replay should have lost its server:\n{stdout}"
    );
    let acked: BTreeSet<String> = lines(&acks).into_iter().collect();
    assert!(
        acked.len() >= 100 && acked.len() < total,
        "acked {} of {total}:\n{stdout}",
        acked.len()
    );

    // Restart on the same database: recovery, then every acknowledged operation is there.
    let serve2 = Serve::start(&db, &dir.join("serve2.log"), &["--keep-samples"]);
    let c = rusqlite::Connection::open(&db).expect("open db");
    let ok: String = c
        .query_row("PRAGMA integrity_check", [], |r| r.get(0))
        .expect("integrity");
    assert_eq!(ok, "ok");
    let stored: BTreeSet<String> = {
        let mut st = c
            .prepare("SELECT door_id || char(9) || operation_id FROM operations")
            .expect("sql");
        st.query_map([], |r| r.get(0))
            .expect("query")
            .map(|r| r.expect("row"))
            .collect()
    };
    let lost: Vec<&String> = acked.difference(&stored).collect();
    assert!(
        lost.is_empty(),
        "{} acknowledged operations lost, e.g. {:?}",
        lost.len(),
        &lost[..lost.len().min(5)]
    );
    // No partial rows: every operation has its samples, complete (each blob decodes to
    // 200 + 200 samples); the door counts add up.
    let (ops, with_samples, door_total): (i64, i64, i64) = c
        .query_row(
            "SELECT (SELECT count(*) FROM operations),
                    (SELECT count(*) FROM operations o JOIN samples s ON s.seq = o.seq),
                    (SELECT sum(operations) FROM doors)",
            [],
            |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)),
        )
        .expect("counts");
    let complete = {
        let mut st = c
            .prepare("SELECT open_n, close_n, data, codec FROM samples")
            .expect("sql");
        st.query_map([], |r| {
            Ok(doorwatch_server::store::StoredSamples::from_columns(
                r.get(0)?,
                r.get(1)?,
                r.get(2)?,
                r.get(3)?,
            ))
        })
        .expect("query")
        .map(|r| r.expect("row").expect("samples columns"))
        .filter(|s| {
            s.strokes()
                .is_ok_and(|st| st.open.len() == 200 && st.close.len() == 200)
        })
        .count() as i64
    };
    assert_eq!(
        (with_samples, complete, door_total),
        (ops, ops, ops),
        "partial rows"
    );
    drop(c);
    // Each acknowledged operation is served in full by the restarted service.
    for line in acked.iter().take(20) {
        let (door, id) = line.split_once('\t').expect("tab");
        let mut r = ureq::get(&format!("{}/api/v1/operations/{door}/{id}", serve2.url))
            .call()
            .expect("detail");
        let v: serde_json::Value = serde_json::from_str(
            &r.body_mut()
                .with_config()
                .limit(1 << 26)
                .read_to_string()
                .expect("body"),
        )
        .expect("json");
        assert_eq!(
            v["samples"]["open"]["time_s"].as_array().map(Vec::len),
            Some(200),
            "{line}"
        );
        assert!(v["diagnosis"]["verdict"].is_string(), "{line}");
    }
    // Finishing the replay stores the rest exactly once.
    doorwatch([
        "replay",
        ds.to_str().expect("utf8"),
        "--to",
        &serve2.url,
        "--concurrency",
        "4",
    ])
    .success();
    let c = rusqlite::Connection::open(&db).expect("open db");
    let n: i64 = c
        .query_row("SELECT count(*) FROM operations", [], |r| r.get(0))
        .expect("count");
    assert_eq!(n, total as i64, "serve stderr:\n{}", serve2.stderr());
}

/// GET `url` and parse its JSON body.
fn get_json(url: &str) -> serde_json::Value {
    let mut r = ureq::get(url)
        .call()
        .unwrap_or_else(|e| panic!("GET {url}: {e}"));
    let body = r
        .body_mut()
        .with_config()
        .limit(1 << 26)
        .read_to_string()
        .expect("body");
    serde_json::from_str(&body).unwrap_or_else(|e| panic!("GET {url}: {e}: {body}"))
}

/// The service with a trained model gives, for every replayed operation, the same
/// verdict and class as `doorwatch diagnose` on the same dataset.
#[test]
fn serve_with_a_trained_model_agrees_with_diagnose() {
    let dir = TempDir::new("serve-model");
    let train = dir.join("train").display().to_string();
    let test = dir.join("test").display().to_string();
    let model = dir.join("model.json").display().to_string();
    doorwatch([
        "simulate",
        "--out",
        &train,
        "-n",
        "56",
        "--mix",
        "normal=5,roller=1,nut=1",
        "--severity",
        "0.5..1",
        "--doors",
        "3",
        "--seed",
        "31",
    ])
    .success();
    doorwatch([
        "simulate",
        "--out",
        &test,
        "-n",
        "18",
        "--severity",
        "0.5..1",
        "--doors",
        "3",
        "--seed",
        "32",
    ])
    .success();
    doorwatch(["train", &train, "--out", &model]).success();
    let csv = doorwatch(["diagnose", &test, "--model", &model, "--format", "csv"]).success();
    let out = csv.stdout();
    let mut lines = out.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).expect(name);
    let (id, door, verdict, class) = (
        col("operation_id"),
        col("door_id"),
        col("verdict"),
        col("class"),
    );
    let expected: BTreeSet<(String, String, String, String)> = lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (
                f[door].into(),
                f[id].into(),
                f[verdict].into(),
                f[class].into(),
            )
        })
        .collect();
    assert_eq!(expected.len(), 18, "{out}");
    assert!(expected.iter().any(|e| e.2 == "fault"), "{out}");
    assert!(expected.iter().any(|e| e.2 == "healthy"), "{out}");

    let serve = Serve::start_with(
        &["--model", &model],
        &dir.join("m.sqlite"),
        &dir.join("serve.log"),
        &[],
    );
    let health: serde_json::Value = get_json(&format!("{}/api/v1/health", serve.url));
    assert!(
        health["model"]
            .as_str()
            .unwrap_or("")
            .contains("model.json"),
        "{health}"
    );
    doorwatch(["replay", &test, "--to", &serve.url])
        .success()
        .stdout_has("acknowledged 18 (18 new");
    let mut got = BTreeSet::new();
    let doors: serde_json::Value = get_json(&format!("{}/api/v1/doors", serve.url));
    for d in doors.as_array().expect("array") {
        let door = d["door_id"].as_str().expect("door_id");
        let ops: serde_json::Value =
            get_json(&format!("{}/api/v1/doors/{door}/operations", serve.url));
        for o in ops.as_array().expect("array") {
            got.insert((
                door.to_string(),
                o["operation_id"].as_str().expect("id").to_string(),
                o["verdict"].as_str().expect("verdict").to_string(),
                o["class"].as_str().expect("class").to_string(),
            ));
        }
    }
    assert_eq!(got, expected, "service log:\n{}", serve.stderr());
}

/// Every door's stored state (door_id → state JSON), read from the database file.
fn door_states(db: &Path) -> std::collections::BTreeMap<String, String> {
    let c = rusqlite::Connection::open(db).expect("open db");
    let mut st = c
        .prepare("SELECT door_id, state FROM door_state ORDER BY door_id")
        .expect("sql");
    st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .expect("query")
        .map(|r| r.expect("row"))
        .collect()
}

/// A fleet history replayed over HTTP into `serve --model` with per-door state gives
/// every operation the verdict and class of `doorwatch diagnose` on the same history;
/// `kill -9` in the middle of the replay loses no acknowledged operation, and after the
/// restart and the rest of the replay every door's state equals, byte for byte, the
/// state of an uninterrupted replay.
#[test]
fn per_door_state_survives_kill_9_and_equals_diagnose() {
    let dir = TempDir::new("kill9-doors");
    let s = |p: &Path| p.display().to_string();
    let (rig, model, fleet) = (dir.join("rig"), dir.join("m.json"), dir.join("fleet"));
    doorwatch([
        "simulate",
        "--out",
        &s(&rig),
        "-n",
        "80",
        "--mix",
        "normal=6,roller=1,nut=1",
        "--severity",
        "0.5..1",
        "--seed",
        "41",
    ])
    .success();
    doorwatch(["train", &s(&rig), "--out", &s(&model)]).success();
    doorwatch([
        "simulate",
        "--fleet",
        "--out",
        &s(&fleet),
        "--seed",
        "42",
        "--trains",
        "1",
        "--doors-per-train",
        "3",
        "--days",
        "5",
        "--ops-per-day",
        "6",
    ])
    .success();
    let no_events = dir.join("no-events.csv");
    std::fs::write(&no_events, "door_id,at,kind\n").expect("events");
    let csv = doorwatch([
        "diagnose",
        &s(&fleet),
        "--model",
        &s(&model),
        "--format",
        "csv",
        "--calibrate",
        "off",
        "--history",
        "on",
        "--events",
        &s(&no_events),
    ])
    .success()
    .stdout();
    let mut rows = csv.lines();
    let header: Vec<&str> = rows.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (d, o, v, c) = (
        col("door_id"),
        col("operation_id"),
        col("verdict"),
        col("class"),
    );
    let expected: BTreeSet<(String, String, String, String)> = rows
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[d].into(), f[o].into(), f[v].into(), f[c].into())
        })
        .collect();
    let total = expected.len();
    assert!(total >= 80, "{total} operations");

    // Uninterrupted.
    let model_arg = ["--model", model.to_str().expect("utf8")];
    let db2 = dir.join("straight.sqlite");
    let serve = Serve::start_with(&model_arg, &db2, &dir.join("s2.log"), &[]);
    doorwatch([
        "replay",
        &s(&fleet),
        "--to",
        &serve.url,
        "--concurrency",
        "1",
    ])
    .success();
    drop(serve);
    let straight = door_states(&db2);
    assert_eq!(straight.len(), 3);

    // Killed after 30 acknowledgements, restarted, replayed again.
    let db = dir.join("killed.sqlite");
    let acks = dir.join("acked.tsv");
    let mut serve = Serve::start_with(&model_arg, &db, &dir.join("s1.log"), &[]);
    let replay = Command::new(bin())
        .args([
            "replay",
            &s(&fleet),
            "--to",
            &serve.url,
            "--concurrency",
            "1",
            "--ack-log",
        ])
        .arg(&acks)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn replay");
    let deadline = Instant::now() + Duration::from_secs(60);
    while lines(&acks).len() < 30 {
        assert!(
            Instant::now() < deadline,
            "no progress:\n{}",
            serve.stderr()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    serve.child.kill().expect("kill -9");
    serve.child.wait().expect("reap");
    let _ = replay.wait_with_output();
    let acked: BTreeSet<String> = lines(&acks).into_iter().collect();
    assert!(
        acked.len() < total,
        "killed too late: {} of {total}",
        acked.len()
    );
    let serve = Serve::start_with(&model_arg, &db, &dir.join("s3.log"), &[]);
    doorwatch([
        "replay",
        &s(&fleet),
        "--to",
        &serve.url,
        "--concurrency",
        "1",
    ])
    .success();
    let got: BTreeSet<(String, String, String, String)> = {
        let c = rusqlite::Connection::open(&db).expect("db");
        let mut st = c
            .prepare("SELECT door_id, operation_id, verdict, class FROM operations")
            .expect("sql");
        st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .expect("query")
            .map(|r| r.expect("row"))
            .collect()
    };
    for a in &acked {
        let (door, id) = a.split_once('\t').expect("tab");
        assert!(
            got.iter().any(|g| g.0 == door && g.1 == id),
            "acknowledged {a} lost"
        );
    }
    assert_eq!(got, expected, "service verdicts = doorwatch diagnose");
    assert_eq!(
        door_states(&db),
        straight,
        "door states after kill -9 and restart"
    );
    drop(serve);

    // `calibrate` from the history folder and from the service's database (the stored
    // parameters of every door's first operations) fit the same calibration, bit for bit.
    let (from_folder, from_db) = (dir.join("cal-folder.json"), dir.join("cal-db.json"));
    let printed = doorwatch([
        "calibrate",
        &s(&fleet),
        "--model",
        &s(&model),
        "--out",
        &s(&from_folder),
    ])
    .success()
    .stdout_has("calibration: 3 doors")
    .stdout_has("temperature (")
    .stdout();
    doorwatch([
        "calibrate",
        "--db",
        &s(&db2),
        "--model",
        &s(&model),
        "--out",
        &s(&from_db),
    ])
    .success()
    .stdout_has("calibration: 3 doors");
    let calibration = |p: &Path| -> serde_json::Value {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(p).expect("model")).expect("json");
        let mut c = v["calibration"].clone();
        // Everything but where it came from.
        c.as_object_mut().map(|o| o.remove("source"));
        c
    };
    let (a, b) = (calibration(&from_folder), calibration(&from_db));
    assert!(
        a.is_object(),
        "no calibration in {}:\n{printed}",
        from_folder.display()
    );
    assert_eq!(a, b, "calibrate DATASET and calibrate --db differ");
    // The calibrated model diagnoses the history without a first pass.
    doorwatch([
        "diagnose",
        &s(&fleet),
        "--model",
        &s(&from_db),
        "--history",
        "on",
        "--calibrate",
        "off",
    ])
    .success();
}
