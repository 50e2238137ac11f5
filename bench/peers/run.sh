#!/usr/bin/env bash
# doorwatch against the Python peers, in one command from a fresh clone:
#
#   bench/peers/run.sh [--quick] [--no-build]
#
# Builds the release binary and the criterion benches, makes a virtual environment from
# bench/requirements.txt (pinned: numpy, scipy, scikit-learn, pandas, rough-theory, …;
# in $BENCH_VENV, default $CARGO_TARGET_DIR/bench-venv), generates the inputs both sides
# read (one stroke, 1e6 × 6 PCA table as binary and CSV, a simulated dataset at 256 µs,
# the rough-set tables of bench/roughset/tables), runs doorwatch and the peers on one
# core each (OPENBLAS_NUM_THREADS=1, OMP_NUM_THREADS=1, RAYON_NUM_THREADS=1), prints a
# table of median on-CPU times and ratios and writes it into docs/benchmarks.md.
# --quick: fewer repeats, a smaller dataset and a 30 s limit for the rough-set peer
# (its time is then a lower bound). Without it ≈ 4 minutes once built (measured on 2 cores).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"
QUICK=; BUILD=1
for a in "$@"; do
  case "$a" in
    --quick) QUICK=--quick ;;
    --no-build) BUILD= ;;
    -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
    *) echo "unknown option $a (see --help)" >&2; exit 2 ;;
  esac
done
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
if [ -n "$BUILD" ]; then
  echo "==> building (release binary and benches)" >&2
  cargo build --release -q -p doorwatch-cli
  cargo bench -q -p doorwatch --no-run --bench estimate --bench detect --bench identify 2>/dev/null
fi
VENV="${BENCH_VENV:-$CARGO_TARGET_DIR/bench-venv}"
if [ ! -x "$VENV/bin/python" ]; then
  echo "==> making $VENV from bench/requirements.txt" >&2
  python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install -q --disable-pip-version-check -r bench/requirements.txt
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
"$VENV/bin/python" bench/peers/harness.py --bin "$CARGO_TARGET_DIR/release/doorwatch" \
  --python "$VENV/bin/python" --work "$WORK" --target "$CARGO_TARGET_DIR" $QUICK
