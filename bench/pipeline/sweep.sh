#!/usr/bin/env bash
# How the defaults were chosen: trains variants of the settings (one TOML each) on the
# training sets of both simulators and evaluates them on both simulators' test,
# incipient and unknown-fault sets, one summary line per (variant, set, method).
# Needs the datasets of acceptance.sh in WORKDIR (ind-*) and own-* made here.
#
#   bench/pipeline/sweep.sh WORKDIR
#   VARIANTS="phi-0.999 spe-0.999" bench/pipeline/sweep.sh WORKDIR   (only these)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
work="$1"
py="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
dw="$CARGO_TARGET_DIR/release/doorwatch"
own() { [ -f "$work/$1/manifest.csv" ] || "$dw" simulate --out "$work/$1" "${@:2}" >/dev/null; }
own own-train -n 140 --mix normal=5,roller=1,nut=1 --severity 0.5..1 --doors 6 --seed 11
own own-test -n 600 --severity 0.5..1 --doors 6 --seed 12
own own-inc -n 600 --severity 0.15..0.4 --doors 6 --seed 13
own own-unk -n 120 --mix lubrication=1,obstruction=1,motor=1 --severity 0.5..1 --doors 6 --seed 14
variant() { # NAME TOML
  local name="$1" toml="$2"
  if [ -n "${VARIANTS:-}" ] && [[ " $VARIANTS " != *" $name "* ]]; then return 0; fi
  printf '%s\n' "$toml" > "$work/sweep-$name.toml"
  for sim in ind own; do
    "$dw" train "$work/$sim-train" --out "$work/sweep-$name-$sim.json" --config "$work/sweep-$name.toml" >/dev/null
    args=()
    for set in test inc unk; do
      "$dw" evaluate "$work/$sim-$set" --model "$work/sweep-$name-$sim.json" --format json > "$work/sweep-$name-$sim-$set.json"
      args+=("$name $sim-$set=$work/sweep-$name-$sim-$set.json")
    done
    "$py" "$here/summarize.py" "${args[@]}" ${METHOD:+--method $METHOD}
  done
}
METHOD=
variant default ''
METHOD=signature
variant alpha-0.99 $'[pca]\nalpha = 0.99'
variant alpha-0.995 $'[pca]\nalpha = 0.995'
variant phi-0.999 $'[pca]\nrule = "phi"\nalpha = 0.999'
variant spe-0.999 $'[pca]\nrule = "spe"\nalpha = 0.999'
variant pooled-ref 'reference = "pooled"'
variant inflation-1 $'[classifier]\nclass_inflation = 1.0'
variant inflation-2 $'[classifier]\nclass_inflation = 2.0'
variant inflation-8 $'[classifier]\nclass_inflation = 8.0'
variant offsets-only $'[classifier]\nsignature = false'
variant signature-only $'[classifier]\noffsets = false'
METHOD=paper
variant paper-both $'[paper]\nstrokes = "both"'
