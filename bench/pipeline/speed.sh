#!/usr/bin/env bash
# Whole pipeline per operation from CSV on disk (doorwatch diagnose) against a NumPy
# implementation of the estimation stage alone (numpy_estimate.py), on the same files:
# operations of two 3 s strokes at 1 ms (doorwatch's simulator, 300 operations, a third
# each normal, roller, nut). Prints, for both, the wall time and the CPU time (user +
# system) per operation — medians of 11 runs (NumPy: 3; a doorwatch run is 6× shorter, so it gets more) after a warm-up that fills the page cache —
# and the ratios; doorwatch on one thread (the like-for-like figure: the NumPy script is
# single-threaded) and on every core (what `doorwatch diagnose` does by default).
# The machine may be shared: the CPU figures are the ones to compare then.
#
#   bench/pipeline/speed.sh [WORKDIR]      (default: a temporary folder)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${1:-$(mktemp -d)}"
py="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
[ -x "$py" ] || { echo "no Python at $py: set DOORWATCH_PYTHON or make .venv (see DEVELOPERS.md)" >&2; exit 2; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
dw="$CARGO_TARGET_DIR/release/doorwatch"
mkdir -p "$work"
if [ ! -f "$work/speed-test/manifest.csv" ]; then
  "$dw" simulate --out "$work/speed-train" -n 140 --mix normal=5,roller=1,nut=1 --severity 0.5..1 --doors 6 --seed 31 >/dev/null
  "$dw" simulate --out "$work/speed-test" -n 300 --profiles 3 --doors 6 --seed 32 --severity 0.5..1 >/dev/null
  "$dw" train "$work/speed-train" --out "$work/speed-model.json" >/dev/null
fi
kt=$(sed -n 's/^torque_constant *= *//p' "$work/speed-test/dataset.toml")
n=$(( $(wc -l < "$work/speed-test/manifest.csv") / 2 ))
ncpu=$(nproc)
# One timed run: prints "WALL CPU" in seconds (CPU = user + system of the process).
run_dw() { # THREADS
  local TIMEFORMAT='%R %U %S'
  { time "$dw" diagnose "$work/speed-test" --model "$work/speed-model.json" --threads "$1" >/dev/null 2>&1; } 2>&1 \
    | awk '{ printf "%s %.6f\n", $1, $2 + $3 }'
}
med() { sort -g | sed -n 6p; }
"$dw" diagnose "$work/speed-test" --model "$work/speed-model.json" --threads 1 >/dev/null 2>&1
declare -A W C
for t in 1 "$ncpu"; do
  runs=$(for k in $(seq 11); do run_dw "$t"; done)
  W[$t]=$(echo "$runs" | awk '{print $1}' | med)
  C[$t]=$(echo "$runs" | awk '{print $2}' | med)
  printf 'doorwatch diagnose (%d thread(s), CSV → diagnosis, all stages): %d operations, wall %.3f s = %.0f µs/operation, CPU %.3f s = %.0f µs/operation (medians of 11)\n' \
    "$t" "$n" "${W[$t]}" "$(echo "1000000 * ${W[$t]} / $n" | bc -l)" "${C[$t]}" "$(echo "1000000 * ${C[$t]} / $n" | bc -l)"
done
np_out=$(OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$py" "$here/numpy_estimate.py" "$work/speed-test" --kt "$kt" --repeat 3)
echo "$np_out"
np_us=$(echo "$np_out" | sed -n 's/.*, \([0-9]*\) µs per operation$/\1/p' | head -1)
np_cpu=$(echo "$np_out" | sed -n 's/.*, \([0-9]*\) µs CPU per operation$/\1/p' | head -1)
ratio() { echo "$1 / (1000000 * $2 / $n)" | bc -l; }
printf 'ratio, 1 thread:  wall %.1f×, CPU %.1f× (doorwatch whole pipeline vs NumPy estimation alone, CSV → result)\n' \
  "$(ratio "$np_us" "${W[1]}")" "$(ratio "$np_cpu" "${C[1]}")"
printf 'ratio, %d threads: wall %.1f× (all cores of this machine against the single-threaded script)\n' \
  "$ncpu" "$(ratio "$np_us" "${W[$ncpu]}")"
echo "(doorwatch's own split — CSV parsing against the stages — is in the criterion bench:"
echo " cargo bench -p doorwatch --bench pipeline, groups parse_operation_csv and diagnose_operation_two_3s_strokes)"
