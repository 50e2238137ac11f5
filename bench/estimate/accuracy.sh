#!/usr/bin/env bash
# Accuracy of `doorwatch estimate` against truth.csv, on two independent simulators:
#   - doorwatch's rig (`doorwatch simulate --spread 0.5`: J, α, β uniform ±50 %),
#   - tools/indsim (another motor, controller, encoder; spread from faults of severity
#     0–1 and 5× its normal variation),
# at 256 µs and 1 ms. Prints, per data set:
#   1. default settings (whole window) and --window paper (the issue-3 tables);
#   2. accuracy vs LIF span and encoder resolution (doorwatch rig, friction ripple on and off).
#
#   bench/estimate/accuracy.sh [OUT_DIR]      (default /tmp/doorwatch-accuracy)
# Environment: DOORWATCH (binary; default: cargo build --release), DOORWATCH_PYTHON,
# OPS (operations per data set, default 100), QUICK=1 (skip the L × encoder sweep).
set -euo pipefail
cd "$(dirname "$0")/../.."
OUT="${1:-/tmp/doorwatch-accuracy}"
OPS="${OPS:-100}"
PY="${DOORWATCH_PYTHON:-.venv/bin/python}"
if [ -z "${DOORWATCH:-}" ]; then
  cargo build -q --release -p doorwatch-cli
  DOORWATCH="${CARGO_TARGET_DIR:-target}/release/doorwatch"
fi
mkdir -p "$OUT"
sim() { # name, args...
  local name=$1; shift
  [ -f "$OUT/$name/manifest.csv" ] || "$DOORWATCH" simulate --out "$OUT/$name" --seed 11 \
    --operations "$OPS" --faults none --spread 0.5 --doors 50 "$@" >/dev/null
}
ind() { # name, args...
  local name=$1; shift
  [ -f "$OUT/$name/manifest.csv" ] || "$PY" tools/indsim/indsim.py --out "$OUT/$name" --seed 21 \
    --operations "$OPS" --mix normal=1,roller=1,nut=1 --severity 0:1 --variation 5 --quiet "$@"
}
summary() { # dataset, extra estimate args...
  local ds=$1; shift
  "$DOORWATCH" estimate "$OUT/$ds" --truth --summary --format table "$@"
}

echo "== 1. default settings and --window paper"
for ts in 256us 1ms; do
  sim "dw-$ts" --sample-period "$ts"
  if [ -x "$PY" ] && [ -f tools/indsim/indsim.py ]; then ind "ind-$ts" --sample-period "$ts"; fi
done
for ds in dw-256us dw-1ms ind-256us ind-1ms; do
  [ -f "$OUT/$ds/manifest.csv" ] || continue
  for w in whole paper; do
    echo "--- $ds, --window $w"
    summary "$ds" --window "$w"
  done
done

[ "${QUICK:-0}" = 1 ] && exit 0
echo
echo "== 2. median |relative error| (J / α / β, %) vs LIF span and encoder lines (doorwatch rig)"
printf 'ripple=0 writes a config with variation.ripple_fraction = 0 (no unmodelled friction)\n'
printf '[variation]\nripple_fraction = 0.0\n' > "$OUT/noripple.toml"
spans="0.005 0.01 0.02 0.03 0.05 0.1"
for ripple in on off; do
  for ts in 256us 1ms; do
    printf '\nripple %s, Ts %s\n%-8s' "$ripple" "$ts" "lines"
    for s in $spans; do printf ' %20s' "span ${s}s"; done
    printf '\n'
    for lines in 64 256 1024 4096; do
      name="sweep-$ripple-$ts-$lines"
      extra=(--sample-period "$ts" --encoder-lines "$lines")
      [ "$ripple" = off ] && extra+=(--config "$OUT/noripple.toml")
      sim "$name" "${extra[@]}"
      printf '%-8s' "$lines"
      for s in $spans; do
        line=$("$DOORWATCH" estimate "$OUT/$name" --truth --summary --format csv --lif-span "$s" | awk -F, '$1=="all"')
        printf ' %20s' "$(echo "$line" | awk -F, '{printf "%.2f/%.1f/%.2f", 100*$7, 100*$9, 100*$11}')"
      done
      printf '\n'
    done
  done
done
