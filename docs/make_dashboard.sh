#!/usr/bin/env bash
# Regenerates docs/dashboard.png: the dashboard of `doorwatch serve` running the model of
# `doorwatch demo` on simulated traffic — 12 healthy doors of 3 trains, and door T02-D3
# whose roller wears out (severity rising from 0.1 to 1) after 12 healthy operations.
#
#   docs/make_dashboard.sh            (needs chromium; uses ./doorwatch-demo/model.json,
#                                      running `doorwatch demo` first if it is missing)
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
cargo build --release -q -p doorwatch-cli
dw="$CARGO_TARGET_DIR/release/doorwatch"
[ -f doorwatch-demo/model.json ] || "$dw" demo >/dev/null
work=$(mktemp -d)
pid=
cleanup() { [ -n "$pid" ] && kill "$pid" 2>/dev/null; wait 2>/dev/null; rm -rf "$work"; }
trap cleanup EXIT

doors=$(for t in 1 2 3; do for d in 1 2 3 4; do printf 'T0%s-D%s,' "$t" "$d"; done; done)
"$dw" simulate --out "$work/fleet" -n 144 --mix normal=1 --doors "${doors%,}" --seed 101 >/dev/null
"$dw" convert "$work/fleet" --to "$work/fleet.jsonl" >/dev/null 2>&1
: > "$work/wear.jsonl"
k=0
for s in 0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8 0.9 1.0; do
  k=$((k + 1))
  "$dw" simulate --out "$work/w$k" -n 3 --mix roller=1 --severity "$s" --doors T02-D3 \
      --seed $((200 + k)) >/dev/null
  "$dw" convert "$work/w$k" --to "$work/w$k.jsonl" >/dev/null 2>&1
  # Unique operation ids, after the healthy ones.
  python3 -c '
import json, sys
k = int(sys.argv[1])
for n, line in enumerate(open(sys.argv[2])):
    op = json.loads(line)
    op["operation_id"] = f"wear-{k:02d}-{n}"
    print(json.dumps(op))' "$k" "$work/w$k.jsonl" >> "$work/wear.jsonl"
done

"$dw" serve --model doorwatch-demo/model.json --db "$work/d.sqlite" --listen 127.0.0.1:0 --no-auth \
    > "$work/serve.out" 2> "$work/serve.err" &
pid=$!
for _ in $(seq 100); do grep -q "listening on" "$work/serve.out" 2>/dev/null && break; sleep 0.1; done
url=$(sed -n 's/^doorwatch serve: listening on //p' "$work/serve.out")
[ -n "$url" ] || { cat "$work/serve.err"; exit 1; }
"$dw" replay "$work/fleet.jsonl" --to "$url" --concurrency 1 >/dev/null
"$dw" replay "$work/wear.jsonl" --to "$url" --concurrency 1 >/dev/null
chrome=$(command -v chromium || command -v chromium-browser || command -v google-chrome)
"$chrome" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,1500 \
    --virtual-time-budget=5000 --screenshot="$PWD/docs/dashboard.png" "$url/doors/T02-D3" 2>/dev/null
"$chrome" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1280,800 \
    --virtual-time-budget=5000 --screenshot="$PWD/docs/dashboard-fleet.png" "$url/" 2>/dev/null
echo "wrote docs/dashboard.png and docs/dashboard-fleet.png"
