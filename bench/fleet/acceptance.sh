#!/usr/bin/env bash
# The fleet acceptance figures of docs/pipeline.md ("Doors in a fleet"): a 24-door,
# two-month history (4 trains x 6 doors, 60 days, 4 operations per door and day) from
# each simulator, diagnosed with per-door state by a model trained on that simulator's
# rig set, through `doorwatch evaluate` (false alarms after commissioning, severity at
# the first alarm and the first 3 in a row, class accuracy; the static model beside):
#
#   bench/fleet/acceptance.sh [WORK]     (WORK: a folder for the datasets; default /tmp)
#
# 1. tools/indsim (the independent simulator) --fleet, with and without ambient_c;
# 2. doorwatch simulate --fleet, with a rig set at full severity and one at 30–100 %.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
WORK="${1:-$(mktemp -d /tmp/doorwatch-fleet-acc.XXXXXX)}"
mkdir -p "$WORK"; cd "$WORK"
PY="${DOORWATCH_PYTHON:-$root/.venv/bin/python}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}" OPENBLAS_NUM_THREADS=1
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
DW="$CARGO_TARGET_DIR/release/doorwatch"; IS="$root/tools/indsim/indsim.py"
FLEET=(--trains 4 --doors-per-train 6 --days 60 --ops-per-day 4)
echo "== work folder $WORK; $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
[ -f ind-train/manifest.csv ] || "$PY" "$IS" --preset train --seed 1 --out ind-train --force >/dev/null
"$DW" train ind-train --out ind-model.json >/dev/null
[ -f ind-fleet/manifest.csv ] || "$PY" "$IS" --fleet --out ind-fleet --seed 11 "${FLEET[@]}" --force --quiet
[ -f ind-fleet-noamb/manifest.csv ] || "$PY" "$IS" --fleet --out ind-fleet-noamb --seed 11 "${FLEET[@]}" --no-ambient --force --quiet
echo; echo "== indsim fleet, with ambient_c"; "$DW" evaluate ind-fleet --model ind-model.json
echo; echo "== indsim fleet, without ambient_c"; "$DW" evaluate ind-fleet-noamb --model ind-model.json
[ -f own-fleet/manifest.csv ] || "$DW" simulate --fleet --out own-fleet --seed 1 "${FLEET[@]}" >/dev/null
[ -f own-rig/manifest.csv ] || "$DW" simulate --out own-rig -n 120 --seed 3 --mix normal=6,roller=1,nut=1 >/dev/null
[ -f own-rig-inc/manifest.csv ] || "$DW" simulate --out own-rig-inc -n 120 --seed 3 --mix normal=6,roller=1,nut=1 --severity 0.3..1 >/dev/null
"$DW" train own-rig --out own-model.json >/dev/null
"$DW" train own-rig-inc --out own-model-inc.json >/dev/null
echo; echo "== doorwatch fleet, rig trained at full severity"; "$DW" evaluate own-fleet --model own-model.json
echo; echo "== doorwatch fleet, rig trained at 30–100 % severity"; "$DW" evaluate own-fleet --model own-model-inc.json
