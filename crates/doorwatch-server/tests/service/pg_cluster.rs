//! The throwaway PostgreSQL cluster of this test binary: one per run, started on first
//! use ([`doorwatch_server::store::pg::cluster::TestCluster`]: a free loopback port, a
//! temporary directory, stopped and removed when the binary exits, however it exits),
//! and a database per test.

use doorwatch_server::store::pg::cluster::TestCluster;
use std::path::PathBuf;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The cluster (started once); panics with the reason when PostgreSQL is missing.
pub fn cluster() -> &'static TestCluster {
    static C: OnceLock<Result<TestCluster, String>> = OnceLock::new();
    match C.get_or_init(|| TestCluster::start(false)) {
        Ok(c) => c,
        Err(e) => panic!("the PostgreSQL tests need a server: {e}"),
    }
}

/// A new, empty database; its `--db` URL.
pub fn database(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    PathBuf::from(
        cluster()
            .create_db(&format!("{name}_{n}"))
            .expect("create database"),
    )
}

/// A plain client of the database behind `url` (for the tests' own checks), used off
/// any async runtime.
pub fn sql<R: Send>(url: &std::path::Path, f: impl FnOnce(&mut postgres::Client) -> R + Send) -> R {
    let conn = format!(
        "host=127.0.0.1 port={} user=postgres dbname={}",
        cluster().port,
        url.to_string_lossy()
            .rsplit('/')
            .next()
            .and_then(|s| s.split('?').next())
            .unwrap_or("postgres")
    );
    std::thread::scope(|s| {
        s.spawn(move || {
            let mut c = postgres::Client::connect(&conn, postgres::NoTls).expect("connect");
            f(&mut c)
        })
        .join()
        .expect("sql thread")
    })
}
