//! The test-suite version of the physics-randomised evaluation (issue 14,
//! bench/generalise/): `test_generalise.py` checks the figure code on hand-made evaluate
//! JSON, then runs `generalise.py --quick` end to end with this build's binary on two
//! physics variants of the independent simulator (tools/indsim) and checks that every
//! figure was computed and lies in its range.

use crate::util::bin;
use std::path::Path;

#[test]
fn the_generalisation_harness_runs_on_two_physics_variants() {
    let python = std::env::var("DOORWATCH_PYTHON").unwrap_or_else(|_| {
        panic!(
            "DOORWATCH_PYTHON is not set: it must name a Python with numpy and scipy \
             (e.g. export DOORWATCH_PYTHON=$PWD/.venv/bin/python; .ci/run sets it)"
        )
    });
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let t0 = std::time::Instant::now();
    let out = std::process::Command::new(&python)
        .arg(root.join("bench/generalise/test_generalise.py"))
        .env("DOORWATCH", bin())
        .env("OPENBLAS_NUM_THREADS", "1")
        .output()
        .unwrap_or_else(|e| panic!("cannot run DOORWATCH_PYTHON={python}: {e}"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "test_generalise.py failed:\n{}\n{stderr}",
        String::from_utf8_lossy(&out.stdout)
    );
    // unittest reports skips on stderr: the end-to-end run must not be one of them.
    assert!(!stderr.contains("skipped"), "{stderr}");
    assert!(stderr.contains("OK"), "{stderr}");
    eprintln!("test_generalise.py: {:?}", t0.elapsed());
}
