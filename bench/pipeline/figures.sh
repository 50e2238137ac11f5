#!/usr/bin/env bash
# The tables of docs/pipeline.md, regenerated from the datasets of acceptance.sh (run
# that first with the same WORKDIR): every evaluation as JSON in WORKDIR/fig-*.json and
# the Markdown of doc_tables.py on stdout.
#
#   bench/pipeline/figures.sh WORKDIR > /tmp/figures.md
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="$1"
py="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
dw="$CARGO_TARGET_DIR/release/doorwatch"
for d in ind-train ind-test ind-inc ind-unk demo/train demo/test demo/unknown; do
  [ -f "$work/$d/manifest.csv" ] || { echo "$work/$d missing: run bench/pipeline/acceptance.sh $work first" >&2; exit 2; }
done
# Our simulator's incipient set (the same as sweep.sh's own-inc).
[ -f "$work/own-inc/manifest.csv" ] || "$dw" simulate --out "$work/own-inc" -n 600 --severity 0.15..0.4 --doors 6 --seed 13 >/dev/null
# A setting never trained: the independent training set without its 3.5 s operations.
if [ ! -f "$work/ind-train-no35/manifest.csv" ]; then
  mkdir -p "$work/ind-train-no35"
  cp "$work/ind-train/dataset.toml" "$work/ind-train-no35/"
  ln -sfn ../ind-train/strokes "$work/ind-train-no35/strokes"
  awk -F, 'NR == 1 || $4 != "3.5"' "$work/ind-train/manifest.csv" > "$work/ind-train-no35/manifest.csv"
fi
"$dw" train "$work/ind-train" --out "$work/ind-model.json" >/dev/null
"$dw" train "$work/ind-train-no35" --out "$work/ind-model-no35.json" >/dev/null
"$dw" train "$work/demo/train" --out "$work/demo/model.json" >/dev/null
ev() { # NAME DATASET MODEL
  "$dw" evaluate "$work/$2" --model "$work/$3" --format json > "$work/fig-$1.json"
}
ev ind-test ind-test ind-model.json
ev ind-inc ind-inc ind-model.json
ev ind-unk ind-unk ind-model.json
ev own-test demo/test demo/model.json
ev own-inc own-inc demo/model.json
ev own-unk demo/unknown demo/model.json
ev no35-test ind-test ind-model-no35.json
ev no35-inc ind-inc ind-model-no35.json
t() { "$py" "$here/doc_tables.py" "$@"; }
echo "### Independent simulator (tools/indsim)"; echo
t "faults at 50–100 % (ind-test, seed 2)=$work/fig-ind-test.json" --table4
t "incipient faults at 15–40 % (ind-inc, seed 3)=$work/fig-ind-inc.json" --table4
t "faults never trained: lubrication, obstruction (ind-unk, seed 4)=$work/fig-ind-unk.json" --confusion-only
echo "### doorwatch's own simulator (doorwatch demo --seed 1)"; echo
t "faults at 50–100 % (demo/test)=$work/fig-own-test.json" --table4
t "incipient faults at 15–40 % (own-inc, seed 13)=$work/fig-own-inc.json" --table4
t "faults never trained: lubrication, motor, obstruction (demo/unknown)=$work/fig-own-unk.json" --confusion-only
echo "### A setting never trained (independent simulator, trained without 3.5 s)"; echo
t "faults at 50–100 %=$work/fig-no35-test.json" --methods signature
t "incipient faults=$work/fig-no35-inc.json" --methods signature
echo; "$py" "$here/summarize.py" "ind-test=$work/fig-ind-test.json" "ind-inc=$work/fig-ind-inc.json" \
  "ind-unk=$work/fig-ind-unk.json" "own-test=$work/fig-own-test.json" "own-inc=$work/fig-own-inc.json" \
  "own-unk=$work/fig-own-unk.json" "no35-test=$work/fig-no35-test.json" "no35-inc=$work/fig-no35-inc.json"
