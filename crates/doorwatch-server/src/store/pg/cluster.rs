//! A throwaway PostgreSQL cluster for tests and benchmarks: `initdb` into a temporary
//! directory, `postgres` on a free loopback port (as the `postgres` user when run as
//! root: PostgreSQL refuses to run as root), stopped and removed by [`Drop`] — and,
//! should the process die first (a failed test binary, `kill -9`), by a small watcher
//! shell that stops the server once the process that started it is gone.
//!
//! Needs Debian's `postgresql` (`/usr/lib/postgresql/*/bin/postgres`); without it,
//! [`TestCluster::start`] fails with a message saying so (tests must not pass silently).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A running throwaway cluster.
pub struct TestCluster {
    /// Its loopback port.
    pub port: u16,
    dir: PathBuf,
}

/// The directory of `initdb` and `postgres`, if PostgreSQL is installed.
pub fn bin_dir() -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir("/usr/lib/postgresql")
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path().join("bin")))
        .filter(|b| b.join("postgres").is_file() && b.join("initdb").is_file())
        .collect();
    found.sort();
    found.pop()
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

fn free_port() -> Result<u16, String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    Ok(l.local_addr().map_err(|e| e.to_string())?.port())
}

impl TestCluster {
    /// Starts a cluster; `durable`: keep `fsync` on (benchmarks), else off (tests).
    pub fn start(durable: bool) -> Result<TestCluster, String> {
        Self::start_with(durable, None)
    }

    /// [`TestCluster::start`], with TLS on when `tls` gives the server's certificate
    /// and key (PEM files).
    pub fn start_with(durable: bool, tls: Option<(&Path, &Path)>) -> Result<TestCluster, String> {
        let bin = bin_dir().ok_or(
            "PostgreSQL is not installed: no /usr/lib/postgresql/*/bin/postgres \
             (apt-get install postgresql; .ci/run installs it)",
        )?;
        let as_postgres = is_root();
        let dir = std::env::temp_dir().join(format!(
            "doorwatch-pg-{}-{}",
            std::process::id(),
            free_port()?
        ));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        if as_postgres {
            run(Command::new("chown").arg("postgres:postgres").arg(&dir))?;
        }
        let data = dir.join("data");
        let mut initdb = user_command(as_postgres, &bin.join("initdb"));
        initdb.arg("-D").arg(&data).args([
            "-A",
            "trust",
            "-U",
            "postgres",
            "-E",
            "UTF8",
            "--no-sync",
        ]);
        run(&mut initdb)?;
        let ssl = match tls {
            Some((cert, key)) => {
                for (from, to) in [(cert, "server.crt"), (key, "server.key")] {
                    let dest = data.join(to);
                    std::fs::copy(from, &dest).map_err(|e| format!("{}: {e}", dest.display()))?;
                    run(Command::new("chmod").arg("600").arg(&dest))?;
                    if as_postgres {
                        run(Command::new("chown").arg("postgres:postgres").arg(&dest))?;
                    }
                }
                "-c ssl=on"
            }
            None => "",
        };
        let port = free_port()?;
        let fsync = if durable { "on" } else { "off" };
        // The watcher: starts the server, and stops it (and removes the directory) when
        // this process is gone or the server has stopped.
        let script = format!(
            "{run} {pg} -D {data} -h 127.0.0.1 -p {port} -k {dir} -c fsync={fsync} \
               -c max_connections=100 -c shared_buffers=64MB {ssl} >{dir}/log 2>&1 &
             p=$!
             while kill -0 {parent} 2>/dev/null && kill -0 $p 2>/dev/null; do sleep 0.2; done
             if [ -f {data}/postmaster.pid ]; then kill -INT $(head -1 {data}/postmaster.pid) 2>/dev/null; fi
             wait $p
             rm -rf {dir}",
            run = if as_postgres { "runuser -u postgres --" } else { "" },
            pg = bin.join("postgres").display(),
            data = data.display(),
            dir = dir.display(),
            parent = std::process::id(),
        );
        Command::new("sh")
            .arg("-c")
            .arg(script)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| format!("starting postgres: {e}"))?;
        let c = TestCluster { port, dir };
        let until = Instant::now() + Duration::from_secs(30);
        loop {
            if postgres::Client::connect(&c.conn_string("postgres"), postgres::NoTls).is_ok() {
                return Ok(c);
            }
            if Instant::now() > until {
                let log = std::fs::read_to_string(c.dir.join("log")).unwrap_or_default();
                return Err(format!("postgres did not start in 30 s: {log}"));
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn conn_string(&self, db: &str) -> String {
        format!(
            "host=127.0.0.1 port={} user=postgres dbname={db}",
            self.port
        )
    }

    /// The `--db` URL of database `db`.
    pub fn url(&self, db: &str) -> String {
        format!(
            "postgres://postgres@127.0.0.1:{}/{db}?sslmode=disable",
            self.port
        )
    }

    /// Creates database `db` (letters, digits, `_`) and returns its URL.
    pub fn create_db(&self, db: &str) -> Result<String, String> {
        if !db.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_') {
            return Err(format!("database name `{db}`"));
        }
        let url = self.url(db);
        let conn = self.conn_string("postgres");
        super::off_runtime(move || -> Result<(), String> {
            let mut c =
                postgres::Client::connect(&conn, postgres::NoTls).map_err(|e| e.to_string())?;
            c.batch_execute(&format!("CREATE DATABASE {db}"))
                .map_err(|e| e.to_string())
        })?;
        Ok(url)
    }

    /// The data directory (its `log` file is the server's log).
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for TestCluster {
    fn drop(&mut self) {
        let pid_file = self.dir.join("data").join("postmaster.pid");
        if let Ok(text) = std::fs::read_to_string(&pid_file)
            && let Some(pid) = text.lines().next()
        {
            let _ = Command::new("kill").args(["-INT", pid.trim()]).status();
            let until = Instant::now() + Duration::from_secs(20);
            while pid_file.exists() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(50));
            }
        }
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

fn user_command(as_postgres: bool, program: &Path) -> Command {
    if as_postgres {
        let mut c = Command::new("runuser");
        c.args(["-u", "postgres", "--"]).arg(program);
        c
    } else {
        Command::new(program)
    }
}

fn run(c: &mut Command) -> Result<(), String> {
    let out = c.output().map_err(|e| format!("{c:?}: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "{c:?}: {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        ))
    }
}
