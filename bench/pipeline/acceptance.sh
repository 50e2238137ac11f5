#!/usr/bin/env bash
# The acceptance figures of issue 6, in one command, on data from the independent
# simulator tools/indsim/indsim.py (never used to develop doorwatch's methods):
#
#   train    --preset train --seed 1   (100 healthy + 5 labelled per fault and setting, faults 50–100 %)
#   test     --preset test  --seed 2   (3 conditions × 4 settings × 50, faults 50–100 %)
#   incipient --preset test --seed 3 --severity 0.15:0.4
#   unknown  --operations 80 --faults lubrication,obstruction --seed 4
#
# then doorwatch train / evaluate with the default settings, the checks
#   test: every Table 7 cell ≥ 98 %, average ≥ 99.5 %; incipient: every cell ≥ 94 %,
#   average ≥ 98 %; healthy false alarms ≤ 1 % (each set); unknown faults `unknown`,
# the same for doorwatch's own simulator (`doorwatch demo`), and the speed comparison
# (speed.sh). Exit status 1 if a figure is not reached.
#
#   bench/pipeline/acceptance.sh [WORKDIR]     (default: a temporary folder; datasets are
#                                               kept there and reused on a second run)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="${1:-$(mktemp -d)}"
py="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
[ -x "$py" ] || { echo "no Python at $py: set DOORWATCH_PYTHON or make .venv (see DEVELOPERS.md)" >&2; exit 2; }
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
export OPENBLAS_NUM_THREADS=1
cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
dw="$CARGO_TARGET_DIR/release/doorwatch"
mkdir -p "$work"
gen() { # DIR ARGS...
  local d="$1"; shift
  if [ ! -f "$work/$d/manifest.csv" ]; then
    "$py" "$root/tools/indsim/indsim.py" "$@" --out "$work/$d" --force >/dev/null
  fi
}
echo "== independent simulator (tools/indsim), datasets in $work"
gen ind-train --preset train --seed 1
gen ind-test --preset test --seed 2
gen ind-inc --preset test --seed 3 --severity 0.15:0.4
gen ind-unk --operations 80 --faults lubrication,obstruction --seed 4
"$dw" train "$work/ind-train" --out "$work/ind-model.json"
status=0
for set in test inc unk; do
  echo; echo "== indsim $set"
  "$dw" evaluate "$work/ind-$set" --model "$work/ind-model.json"
  "$dw" evaluate "$work/ind-$set" --model "$work/ind-model.json" --format json > "$work/ind-$set.json"
done
"$py" "$here/check.py" "$work/ind-test.json" --cell 98 --average 99.5 --false-alarms 1 || status=1
"$py" "$here/check.py" "$work/ind-inc.json" --cell 94 --average 98 --false-alarms 1 || status=1
"$py" "$here/check.py" "$work/ind-unk.json" --unknown 95 || status=1
echo; echo "== doorwatch's own simulator (doorwatch demo --seed 1)"
"$dw" demo --out "$work/demo" --seed 1
"$dw" evaluate "$work/demo/test" --model "$work/demo/model.json" --format json > "$work/demo-test.json"
"$dw" evaluate "$work/demo/unknown" --model "$work/demo/model.json" --format json > "$work/demo-unk.json"
"$py" "$here/check.py" "$work/demo-test.json" --cell 98 --average 99.5 --false-alarms 1 || status=1
"$py" "$here/check.py" "$work/demo-unk.json" --unknown 90 || status=1
echo; echo "== speed"
"$here/speed.sh" "$work"
exit $status
