//! The one helper every CLI test goes through.
#![allow(dead_code)] // not every test module uses every helper

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Path of the built `doorwatch` binary.
pub fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_doorwatch"))
}

/// A fresh temporary folder under the target directory, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(name: &str) -> Self {
        let base = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
        let dir = base.join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create temp dir");
        Self(dir)
    }
    pub fn path(&self) -> &Path {
        &self.0
    }
    pub fn join(&self, p: &str) -> PathBuf {
        self.0.join(p)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The result of one run of the binary.
pub struct Run {
    pub cmdline: String,
    pub out: Output,
}

impl Run {
    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.out.stdout).into_owned()
    }
    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.out.stderr).into_owned()
    }
    fn report(&self) -> String {
        format!(
            "\n--- command\n{}\n--- status\n{:?}\n--- stdout\n{}\n--- stderr\n{}\n",
            self.cmdline,
            self.out.status.code(),
            self.stdout(),
            self.stderr()
        )
    }
    /// Asserts success; returns self for chaining.
    #[track_caller]
    pub fn success(self) -> Self {
        assert!(
            self.out.status.success(),
            "command failed:{}",
            self.report()
        );
        self
    }
    /// Asserts failure; returns self for chaining.
    #[track_caller]
    pub fn failure(self) -> Self {
        assert!(
            !self.out.status.success(),
            "command unexpectedly succeeded:{}",
            self.report()
        );
        self
    }
    /// Asserts that stdout contains `s`.
    #[track_caller]
    pub fn stdout_has(self, s: &str) -> Self {
        assert!(
            self.stdout().contains(s),
            "stdout lacks {s:?}:{}",
            self.report()
        );
        self
    }
    /// Asserts that stderr contains `s`.
    #[track_caller]
    pub fn stderr_has(self, s: &str) -> Self {
        assert!(
            self.stderr().contains(s),
            "stderr lacks {s:?}:{}",
            self.report()
        );
        self
    }
    /// Asserts an arbitrary condition, printing the run on failure.
    #[track_caller]
    pub fn check(self, ok: bool, what: &str) -> Self {
        assert!(ok, "{what}:{}", self.report());
        self
    }
}

/// Runs `doorwatch ARGS...` in `cwd` (or the current dir).
pub fn doorwatch<I, S>(args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    run_in(None, args)
}

/// Runs `doorwatch ARGS...` in the folder `cwd`.
pub fn run_in<I, S>(cwd: Option<&Path>, args: I) -> Run
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    let args: Vec<std::ffi::OsString> = args.into_iter().map(|a| a.as_ref().to_owned()).collect();
    let mut c = Command::new(bin());
    c.args(&args);
    if let Some(d) = cwd {
        c.current_dir(d);
    }
    let cmdline = std::iter::once("doorwatch".to_string())
        .chain(args.iter().map(|a| a.to_string_lossy().into_owned()))
        .collect::<Vec<_>>()
        .join(" ");
    let out = c.output().expect("spawn doorwatch");
    Run { cmdline, out }
}
