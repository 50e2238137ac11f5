"""Shared fixtures: small simulated datasets and a model made by the `doorwatch` CLI.

The CLI is `$DOORWATCH_BIN`, else the workspace's `target/release/doorwatch` (built by
`cargo test --release` / `cargo build --release` before pytest runs in .ci/run).
"""

import csv
import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def cli_path() -> Path:
    p = Path(os.environ.get("DOORWATCH_BIN", REPO / "target" / "release" / "doorwatch"))
    if not p.is_file():
        pytest.exit(f"the doorwatch CLI is not built: {p} (cargo build --release)", 2)
    return p


def run_cli(*args) -> str:
    """Runs the CLI, returns its standard output; a failure fails the test with stderr."""
    r = subprocess.run([str(cli_path()), *map(str, args)], capture_output=True, text=True)
    assert r.returncode == 0, f"doorwatch {' '.join(map(str, args))}: {r.stderr}"
    return r.stdout


@pytest.fixture(scope="session")
def data(tmp_path_factory):
    """train/ (60 labelled operations, seed 1), test/ (12 operations on 3 doors, seed 2),
    bad/ (test/ with the first operation's opening stroke standing still and not driven,
    no current: undetermined; with its current it would be a stalled door, a fault),
    model.json (trained on train/)."""
    root = tmp_path_factory.mktemp("dw")
    run_cli("simulate", "--out", root / "train", "-n", 60, "--seed", 1)
    run_cli("simulate", "--out", root / "test", "-n", 12, "--seed", 2, "--doors", 3)
    run_cli("train", root / "train", "--out", root / "model.json")
    shutil.copytree(root / "test", root / "bad")
    with open(root / "bad" / "manifest.csv", newline="") as f:
        first = next(r for r in csv.DictReader(f) if r["direction"] == "open")
    stroke = root / "bad" / first["file"]
    lines = stroke.read_text().splitlines()
    still = [lines[0]] + [",".join(l.split(",")[:1] + ["0"] + l.split(",")[2:3] + ["0.5"]) for l in lines[1:]]
    stroke.write_text("\n".join(still) + "\n")
    return root
