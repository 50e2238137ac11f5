#!/usr/bin/env bash
# One-command comparison: doorwatch PCA scoring (criterion, 1e6 × 6, one core) against
# scikit-learn PCA + numpy computing the same statistics on the same data, one core.
#   bench/pca/run.sh            (uses $DOORWATCH_PYTHON, else .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY="${DOORWATCH_PYTHON:-$PWD/.venv/bin/python}"
[ -x "$PY" ] || { echo "no Python at $PY: set DOORWATCH_PYTHON (see tools/requirements.txt)" >&2; exit 1; }
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
TARGET="${CARGO_TARGET_DIR:-$PWD/target}"
DATA="$(mktemp -d)"
trap 'rm -rf "$DATA"' EXIT

echo "==> load average: $(cut -d' ' -f1-3 /proc/loadavg) on $(getconf _NPROCESSORS_ONLN) cores"
echo "==> scikit-learn / numpy (OPENBLAS_NUM_THREADS=1)"
PEER="$("$PY" bench/pca/peer.py --dir "$DATA")"
echo "$PEER"

echo "==> doorwatch (criterion, release, one thread)"
OUT="$(DOORWATCH_PCA_BENCH_DIR="$DATA" cargo bench -q -p doorwatch --bench detect -- pca_score 2>&1)"
echo "$OUT" | grep -E "cpu-time|pca_score/|time:|thrpt:" || true

"$PY" - "$TARGET" "$PEER" "$OUT" <<'PYEOF'
import json, re, sys, pathlib
target, peer, out = pathlib.Path(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
cpu = {m[0]: float(m[1]) * 1e-3 for m in re.findall(r"cpu-time pca_score/(\S+) median_ms ([0-9.]+)", out)}
def est(name):
    p = target / "criterion" / "pca_score" / name / "new" / "estimates.json"
    return json.loads(p.read_text())["median"]["point_estimate"] * 1e-9
dw = est("stats_1e6x6")
dwc = est("stats_and_contributions_1e6x6")
c_dw, c_dwc = cpu.get("stats_1e6x6", float("nan")), cpu.get("stats_and_contributions_1e6x6", float("nan"))
print(f"rows: {peer['rows']}; wall = criterion median / Python best of 7; cpu = median of 7 (Python) or 9 (doorwatch) on-CPU times of the thread")
print(f"{'':34}{'wall ms':>9}{'cpu ms':>9}{'cpu / doorwatch stats':>23}")
print(f"{'doorwatch stats':34}{dw*1e3:9.1f}{c_dw*1e3:9.1f}{1.0:23.2f}")
print(f"{'doorwatch stats + contributions':34}{dwc*1e3:9.1f}{c_dwc*1e3:9.1f}{c_dwc/c_dw:23.2f}")
print(f"{'scikit-learn PCA + numpy':34}{peer['sklearn_s']*1e3:9.1f}{peer['sklearn_median_cpu_s']*1e3:9.1f}{peer['sklearn_median_cpu_s']/c_dw:23.2f}")
print(f"{'numpy only':34}{peer['numpy_s']*1e3:9.1f}{peer['numpy_median_cpu_s']*1e3:9.1f}{peer['numpy_median_cpu_s']/c_dw:23.2f}")
PYEOF
