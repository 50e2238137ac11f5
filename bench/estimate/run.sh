#!/usr/bin/env bash
# Speed of one stroke's estimation (3 s at 256 µs, ~12k samples): doorwatch (criterion,
# one core) against the NumPy implementation of the same filter and least squares
# (bench/estimate/lif_numpy.py, OPENBLAS_NUM_THREADS=1), on the same stroke, in one run.
#
#   bench/estimate/run.sh            (uses $DOORWATCH_PYTHON, else .venv/bin/python)
set -euo pipefail
cd "$(dirname "$0")/../.."
PY="${DOORWATCH_PYTHON:-.venv/bin/python}"
[ -x "$PY" ] || { echo "error: no Python at $PY (set DOORWATCH_PYTHON)" >&2; exit 1; }
TARGET="${CARGO_TARGET_DIR:-target}"
export RAYON_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
taskset_cmd=()
command -v taskset >/dev/null 2>&1 && taskset_cmd=(taskset -c 0)
"${taskset_cmd[@]}" cargo bench -q -p doorwatch --bench estimate -- --noplot 2>&1 | grep -E "stroke:|J |time:|estimate_stroke" || true
median_ns() {
  "$PY" -c "import json,sys; print(json.load(open(sys.argv[1]))['median']['point_estimate'])" \
    "$TARGET/criterion/estimate_stroke_3s_256us/$1/new/estimates.json"
}
ls_us=$("$PY" -c "print($(median_ns ls)/1000)")
iv_us=$("$PY" -c "print($(median_ns iv)/1000)")
rls_us=$("$PY" -c "print($(median_ns rls)/1000)")
np_out=$("${taskset_cmd[@]}" "$PY" bench/estimate/time_numpy.py "$TARGET/tmp/estimate-bench-stroke.csv" 0.2024)
echo "$np_out" | head -1
np_us=$(echo "$np_out" | awk '/^numpy_us/ {print $2}')
printf 'doorwatch ls : %8.1f µs per stroke\n' "$ls_us"
printf 'doorwatch iv : %8.1f µs per stroke\n' "$iv_us"
printf 'doorwatch rls: %8.1f µs per stroke\n' "$rls_us"
printf 'numpy     ls : %8.1f µs per stroke\n' "$np_us"
"$PY" -c "print(f'ratio numpy/doorwatch (ls): {$np_us/$ls_us:.1f}x')"
