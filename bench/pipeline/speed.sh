#!/usr/bin/env bash
# Whole pipeline per operation from CSV on disk (doorwatch diagnose, one thread) against
# a NumPy implementation of the estimation stage alone (numpy_estimate.py), on the same
# files: operations of two 3 s strokes at 1 ms. Prints both and the ratio.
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
# Warm the page cache, then time three runs of each.
"$dw" diagnose "$work/speed-test" --model "$work/speed-model.json" --threads 1 >/dev/null 2>&1
best=()
for k in 1 2 3; do
  s=$(date +%s.%N)
  "$dw" diagnose "$work/speed-test" --model "$work/speed-model.json" --threads 1 >/dev/null 2>&1
  e=$(date +%s.%N)
  best+=("$(echo "$e - $s" | bc -l)")
done
med=$(printf '%s\n' "${best[@]}" | sort -g | sed -n 2p)
dw_us=$(echo "1000000 * $med / $n" | bc -l)
printf 'doorwatch diagnose (1 thread, CSV → diagnosis, all stages): %d operations in %.3f s (median of 3), %.0f µs per operation\n' "$n" "$med" "$dw_us"
np_out=$(OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$py" "$here/numpy_estimate.py" "$work/speed-test" --kt "$kt" --repeat 3)
echo "$np_out"
np_us=$(echo "$np_out" | sed -n 's/.*, \([0-9]*\) µs per operation/\1/p')
printf 'ratio end to end (CSV → result): doorwatch whole pipeline is %.1f× faster than NumPy estimation alone\n' "$(echo "$np_us / $dw_us" | bc -l)"
echo "(doorwatch's own split — CSV parsing against the stages — is in the criterion bench:"
echo " cargo bench -p doorwatch --bench pipeline, groups parse_operation_csv and diagnose_operation_two_3s_strokes)"
