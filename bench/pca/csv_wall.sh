#!/usr/bin/env bash
# `doorwatch pca score` from a 78 MB CSV against pandas + scikit-learn, by wall time:
#
#   bench/pca/csv_wall.sh [DIR]     (DIR: a folder for the inputs; default a temporary one)
#
# Makes the inputs of the harness's from-CSV row (bench/pca/peer.py: 1e6 × 6 rows, seed 7;
# bench/peers/to_csv.py: the same numbers as CSV), fits the model with `doorwatch pca
# fit`, then times the whole job on each side, best of 3 wall-clock runs: doorwatch as
# a whole process with its default threads (all cores; bench/peers/rusage.py), pandas
# read_csv + scikit-learn + to_csv of the fault rows in-process (bench/peers/pca_csv.py,
# interpreter start, imports and fit not counted). Needs $DOORWATCH_PYTHON (or
# .venv/bin/python) with numpy, scipy, scikit-learn and pandas (bench/requirements.txt).
set -euo pipefail
cd "$(dirname "$0")/../.."
PY="${DOORWATCH_PYTHON:-$PWD/.venv/bin/python}"
[ -x "$PY" ] || { echo "no Python at $PY: set DOORWATCH_PYTHON" >&2; exit 1; }
BIN="${CARGO_TARGET_DIR:-$PWD/target}/release/doorwatch"
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
DIR="${1:-}"
if [ -z "$DIR" ]; then DIR="$(mktemp -d)"; trap 'rm -rf "$DIR"' EXIT; fi
[ -f "$DIR/test.csv" ] || {
  "$PY" bench/pca/peer.py --dir "$DIR" --repeat 1 > /dev/null
  "$PY" bench/peers/to_csv.py "$DIR"
}
"$BIN" pca fit "$DIR/train.csv" --out "$DIR/model.json" --components fixed:2 > /dev/null
echo "load average $(cut -d' ' -f1-3 /proc/loadavg) on $(getconf _NPROCESSORS_ONLN) cores; test.csv $(stat -c %s "$DIR/test.csv") bytes"
"$PY" - "$BIN" "$DIR" "$PY" <<'PYEOF'
import json, subprocess, sys
sys.path.insert(0, "bench/peers")
from rusage import measure
dw, d, py = sys.argv[1], sys.argv[2], sys.argv[3]
cmd = [dw, "pca", "score", f"{d}/model.json", f"{d}/test.csv", "--format", "csv", "--faults-only"]
runs = [measure(cmd, f"{d}/dw_scores.csv") for _ in range(3)]
assert all(r[3] == 0 for r in runs), runs
pc = json.loads(subprocess.run([py, "bench/peers/pca_csv.py", f"{d}/train.csv", f"{d}/test.csv",
                                f"{d}/py_scores.csv", "--repeat", "3"], capture_output=True,
                               text=True, check=True).stdout.strip().splitlines()[-1])
best = min(r[0] for r in runs)
print("doorwatch pca score --format csv --faults-only, wall of 3 runs:",
      " ".join(f"{r[0]:.3f}" for r in runs), f"s (CPU {min(r[1] for r in runs):.3f} s at best)")
print(f"pandas read_csv + scikit-learn + to_csv, wall: best {pc['wall_best_s']:.3f} s, "
      f"median {pc['wall_s']:.3f} s (process CPU median {pc['cpu_s']:.3f} s); {pc['faults']} faults")
print(f"best of 3, wall: doorwatch {best:.3f} s, pandas {pc['wall_best_s']:.3f} s: "
      f"{pc['wall_best_s'] / best:.2f}x")
PYEOF
