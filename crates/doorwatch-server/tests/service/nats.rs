//! NATS JetStream ingestion through a real nats-server (Debian's 2.9, `-js`, on a free
//! loopback port, with the partition mapping in its configuration): one instance
//! stores every operation once and answers redeliveries as duplicates; two instances
//! split the partitions, keep each door in order, and one that stops mid-stream as if
//! killed (nothing acknowledged, no lease given back) is taken over within 10 s; bad
//! payloads are dead letters, never redelivered.

use crate::support::*;
use doorwatch_server::nats::{NatsConfig, partition_of};
use doorwatch_server::replay::{Prepared, ReplayConfig, ReplayReport, Target, replay};
use std::collections::{BTreeMap, BTreeSet};
use std::net::TcpStream;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

pub const PARTITIONS: u32 = 16;

/// nats-server with JetStream and the partition mapping, stopped on drop.
pub struct NatsServer {
    /// `nats://127.0.0.1:PORT`.
    pub url: String,
    pub port: u16,
    child: std::process::Child,
    dir: TempDir,
}

impl NatsServer {
    pub fn start() -> NatsServer {
        Self::start_with("")
    }

    /// A server whose configuration also has `extra` (e.g. `tls { … }`, `authorization
    /// { … }`).
    pub fn start_with(extra: &str) -> NatsServer {
        let exe = ["/usr/sbin/nats-server", "/usr/bin/nats-server"]
            .into_iter()
            .find(|p| Path::new(p).exists())
            .unwrap_or_else(|| {
                panic!("nats-server is not installed (/usr/sbin/nats-server): `apt-get install -y nats-server` (.ci/run installs it)")
            });
        let dir = TempDir::new("nats");
        let port = free_port();
        let conf = dir.join("nats.conf");
        let text = format!(
            "listen: 127.0.0.1:{port}\njetstream {{ store_dir: \"{}\" }}\n{}\n{extra}\n",
            dir.join("js").display(),
            doorwatch_server::nats::mapping_config(PARTITIONS)
        );
        std::fs::write(&conf, text).expect("write nats.conf");
        let log = std::fs::File::create(dir.join("nats.log")).expect("log");
        let child = std::process::Command::new(exe)
            .arg("-c")
            .arg(&conf)
            .stdout(log.try_clone().expect("log"))
            .stderr(log)
            .spawn()
            .expect("spawn nats-server");
        let deadline = Instant::now() + Duration::from_secs(10);
        while TcpStream::connect(("127.0.0.1", port)).is_err() {
            assert!(
                Instant::now() < deadline,
                "nats-server did not listen on {port}: {}",
                std::fs::read_to_string(dir.join("nats.log")).unwrap_or_default()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        NatsServer {
            url: format!("nats://127.0.0.1:{port}"),
            port,
            child,
            dir,
        }
    }

    /// What the server logged so far.
    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("nats.log")).unwrap_or_default()
    }
}

impl Drop for NatsServer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = &self.dir;
    }
}

fn nats_server(name: &str, url: &str, instance: &str) -> TestServer {
    TestServer::start_with(name, |c| {
        c.nats = Some(NatsConfig {
            url: url.to_string(),
            partitions: PARTITIONS,
            instance: Some(instance.into()),
            ..NatsConfig::default()
        })
    })
}

fn health(s: &TestServer) -> serde_json::Value {
    get(&format!("{}/api/v1/health", s.url)).json
}

fn owned(s: &TestServer) -> Vec<u64> {
    health(s)["nats"]["owned"]
        .as_array()
        .map(|a| a.iter().filter_map(|v| v.as_u64()).collect())
        .unwrap_or_default()
}

/// `doors` doors × `per_door` operations, interleaved door by door (publish order).
fn dataset(doors: usize, per_door: usize) -> Vec<doorwatch::Operation> {
    (0..per_door)
        .flat_map(|k| {
            (0..doors).map(move |d| {
                operation(
                    &format!("T{:02}-D{}", d / 4 + 1, d % 4 + 1),
                    &format!("op{k:03}"),
                    60,
                    0.8,
                )
            })
        })
        .collect()
}

fn publish(url: &str, ops: &[doorwatch::Operation], rate: f64) -> ReplayReport {
    let prepared: Vec<Prepared> = ops
        .iter()
        .map(|o| Prepared::new(o).expect("prepare"))
        .collect();
    let cfg = ReplayConfig {
        target: Target::Nats(NatsConfig {
            url: url.to_string(),
            ..NatsConfig::default()
        }),
        rate,
        concurrency: 32,
        repeat: 1,
        timeout_s: 10.0,
        token: None,
        ca: None,
    };
    replay(&prepared, &cfg, None, &|_| {}).expect("replay --nats")
}

/// `(door, operation)` in commit order (seq) of one database.
fn stored(db: &Path) -> Vec<(String, String)> {
    let c = rusqlite::Connection::open(db).expect("open db");
    let mut st = c
        .prepare("SELECT door_id, operation_id FROM operations ORDER BY seq")
        .expect("prepare");
    st.query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .expect("query")
        .map(|r| r.expect("row"))
        .collect()
}

/// Each door's operations in commit order.
fn by_door(rows: &[(String, String)]) -> BTreeMap<String, Vec<String>> {
    let mut m: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for (d, o) in rows {
        m.entry(d.clone()).or_default().push(o.clone());
    }
    m
}

/// Publishes raw payloads (no `Nats-Msg-Id`) and waits for the stream's acks.
fn publish_raw(url: &str, msgs: &[(String, Vec<u8>)]) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    rt.block_on(async {
        let client = async_nats::connect(url).await.expect("connect");
        let js = async_nats::jetstream::new(client);
        for (subject, payload) in msgs {
            js.publish(subject.clone(), payload.clone().into())
                .await
                .expect("publish")
                .await
                .expect("stream ack");
        }
    });
}

#[test]
fn partition_hash_matches_the_server_mapping() {
    // The doc's test vectors.
    assert_eq!(partition_of("T01-D1", 16), 0);
    assert_eq!(partition_of("T02-D3", 16), 9);
    // A server mapped with another N is refused at start, with the lines to add.
    let nats = NatsServer::start();
    let dir = TempDir::new("nats-wrong-n");
    let r = doorwatch_server::Server::start(
        doorwatch_server::ServiceConfig {
            db: dir.join("db.sqlite"),
            listen: "127.0.0.1:0".into(),
            auth: false,
            nats: Some(NatsConfig {
                url: nats.url.clone(),
                partitions: 7,
                ..NatsConfig::default()
            }),
            ..doorwatch_server::ServiceConfig::default()
        },
        Arc::new(doorwatch_server::fake::FakeDiagnoser::default()),
    );
    let e = r.err().expect("refused").to_string();
    assert!(e.contains("{{partition(7,1)}}"), "{e}");
}

#[test]
fn one_instance_stores_each_operation_once_and_redeliveries_are_duplicates() {
    let nats = NatsServer::start();
    let s = nats_server("nats-one", &nats.url, "one");
    wait_until(10.0, "all partitions owned", || {
        owned(&s).len() == PARTITIONS as usize
    });
    let ops = dataset(8, 5);
    let r = publish(&nats.url, &ops, 0.0);
    assert_eq!((r.accepted, r.duplicates, r.failed), (40, 0, 0), "{r:?}");
    wait_until(20.0, "40 operations stored", || {
        count(&s.db(), "operations") == 40
    });
    // In publish order per door.
    let rows = stored(&s.db());
    for (door, ids) in by_door(&rows) {
        let want: Vec<String> = (0..5).map(|k| format!("op{k:03}")).collect();
        assert_eq!(ids, want, "door {door}");
    }
    // Replayed: JetStream's de-duplication window drops every one.
    let again = publish(&nats.url, &ops, 0.0);
    assert_eq!((again.accepted, again.duplicates), (0, 40), "{again:?}");
    // Redelivered past the window (no message id): the store answers duplicates.
    let raw: Vec<(String, Vec<u8>)> = ops
        .iter()
        .take(10)
        .map(|o| (format!("doorwatch.ops.{}", o.door_id), body(o)))
        .collect();
    publish_raw(&nats.url, &raw);
    wait_until(20.0, "10 duplicates answered", || {
        health(&s)["counters"]["duplicates"] == 10
    });
    assert_eq!(count(&s.db(), "operations"), 40);
    assert_eq!(health(&s)["counters"]["stored"], 40);
}

#[test]
fn bad_payloads_are_dead_letters_and_not_redelivered() {
    let nats = NatsServer::start();
    let s = nats_server("nats-bad", &nats.url, "bad");
    wait_until(10.0, "all partitions owned", || {
        owned(&s).len() == PARTITIONS as usize
    });
    let good = operation("T07-D1", "g1", 60, 0.8);
    let other = operation("T07-D2", "x1", 60, 0.8);
    publish_raw(
        &nats.url,
        &[
            ("doorwatch.ops.T07-D1".into(), b"{not json".to_vec()),
            ("doorwatch.ops.T07-D1".into(), body(&other)), // door mismatch
            ("doorwatch.ops.T07-D1".into(), body(&good)),
        ],
    );
    wait_until(20.0, "the good operation stored", || {
        count(&s.db(), "operations") == 1
    });
    assert_eq!(count(&s.db(), "rejected"), 2);
    // Past the ack wait: terminated, not redelivered.
    std::thread::sleep(doorwatch_server::nats::ACK_WAIT + Duration::from_millis(1500));
    assert_eq!(count(&s.db(), "rejected"), 2);
    let h = health(&s);
    assert_eq!(h["counters"]["rejected_nats"], 2, "{h}");
    assert_eq!(h["counters"]["nats_acked"], 3, "{h}");
    let dead = get(&format!("{}/api/v1/rejected", s.url)).json;
    let codes: BTreeSet<String> = dead
        .as_array()
        .expect("rows")
        .iter()
        .filter_map(|r| r["code"].as_str().map(String::from))
        .collect();
    assert_eq!(
        codes,
        BTreeSet::from(["bad_json".into(), "door_mismatch".into()]),
        "{dead}"
    );
    let mismatch = dead
        .as_array()
        .expect("rows")
        .iter()
        .find(|r| r["code"] == "door_mismatch");
    assert_eq!(
        mismatch.expect("row")["topic"],
        format!(
            "doorwatch.ops.{}.T07-D1",
            partition_of("T07-D1", PARTITIONS)
        ),
        "{dead}"
    );
}

#[test]
fn two_instances_split_the_doors_in_order_and_take_over_a_lost_one() {
    let nats = NatsServer::start();
    let mut a = nats_server("nats-a", &nats.url, "a");
    let b = nats_server("nats-b", &nats.url, "b");
    wait_until(15.0, "the partitions split 8/8", || {
        owned(&a).len() == 8 && owned(&b).len() == 8
    });
    let a_parts: BTreeSet<u64> = owned(&a).into_iter().collect();
    let ops = dataset(16, 12);
    let total = ops.len() as i64;
    // Publish over ~4 s; cut A off from the server once a third is stored.
    let url = nats.url.clone();
    let all = ops.clone();
    let publisher = std::thread::spawn(move || publish(&url, &all, 48.0));
    wait_until(20.0, "a third stored", || {
        count(&a.db(), "operations") + count(&b.db(), "operations") >= total / 3
    });
    // A stops as if killed: nothing acknowledged any more, no lease given back.
    let a_server = a.server.take().expect("A runs");
    a_server
        .service()
        .nats_status
        .abandon
        .store(true, Ordering::SeqCst);
    let cut_at = Instant::now();
    a_server.shutdown().expect("A stops");
    wait_until(15.0, "B owns every partition", || {
        owned(&b).len() == PARTITIONS as usize
    });
    let takeover = cut_at.elapsed();
    eprintln!(
        "takeover: B owned all {PARTITIONS} partitions {:.2} s after A was abandoned",
        takeover.as_secs_f64()
    );
    assert!(takeover <= Duration::from_secs(10), "{takeover:?}");
    let r = publisher.join().expect("publisher");
    assert_eq!(r.accepted, total as u64, "{r:?}");
    let both = || {
        let (ra, rb) = (stored(&a.db()), stored(&b.db()));
        let union: BTreeSet<(String, String)> = ra.iter().chain(rb.iter()).cloned().collect();
        (ra, rb, union)
    };
    wait_until(30.0, "every operation stored", || {
        both().2.len() == total as usize
    });
    let (ra, rb, _) = both();
    let (sa, sb): (BTreeSet<_>, BTreeSet<_>) = (ra.iter().collect(), rb.iter().collect());
    let twice = sa.intersection(&sb).count();
    eprintln!(
        "A stored {}, B stored {}, {twice} on both (committed by A, not acknowledged)",
        ra.len(),
        rb.len()
    );
    // At most one message outstanding per partition A held.
    assert!(twice <= a_parts.len(), "{twice} stored twice");
    let (da, db) = (by_door(&ra), by_door(&rb));
    for d in 0..16 {
        let door = format!("T{:02}-D{}", d / 4 + 1, d % 4 + 1);
        let want: Vec<String> = (0..12).map(|k| format!("op{k:03}")).collect();
        let on_a = da.get(&door).cloned().unwrap_or_default();
        let on_b = db.get(&door).cloned().unwrap_or_default();
        let p = u64::from(partition_of(&door, PARTITIONS));
        if !a_parts.contains(&p) {
            assert!(
                on_a.is_empty(),
                "door {door} of B's partition {p} on A: {on_a:?}"
            );
            assert_eq!(on_b, want, "door {door}");
            continue;
        }
        // A's part is a prefix in order, B's the rest in order (overlap ≤ 1).
        assert_eq!(on_a[..], want[..on_a.len()], "door {door} on A");
        let from = on_a
            .len()
            .saturating_sub(usize::from(on_b.first() != want.get(on_a.len())));
        assert_eq!(
            on_b[..],
            want[from..],
            "door {door} on B (A had {})",
            on_a.len()
        );
    }
}
