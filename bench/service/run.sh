#!/usr/bin/env bash
# Load figure of the door-health service: sustained HTTP ingestion with persistence.
#
# Simulates operations of two 3 s strokes at 1 ms (doorwatch simulate), starts a release
# `doorwatch serve` on a temporary database (WAL, synchronous=FULL) and replays the
# operations over HTTP: first closed loop (as fast as answered: the capacity), then
# open loop at a fixed rate (latency at that load). Everything runs on this machine:
# the load generator shares the cores with the service.
#
#   [RATE=200] [REPEAT=15] [CONCURRENCY=8] [KEEP=1] [FAKE_COST=N] [CBOR=1] bench/service/run.sh
#
# CBOR=1: the bodies are sent as CBOR with typed float64 arrays (replay --cbor).
#
# The diagnoser is a trained model (`doorwatch train` on a simulated training set at
# 1 ms: 100 healthy + 20 roller + 20 nut operations), the same as `doorwatch demo`'s.
# FAKE_COST=N instead uses the built-in fake diagnoser (--fake-diagnoser, N least-squares
# passes) to measure the service without the model.
set -euo pipefail
cd "$(dirname "$0")/../.."
RATE=${RATE:-200}
REPEAT=${REPEAT:-15}
FAKE_COST=${FAKE_COST:-}
CONCURRENCY=${CONCURRENCY:-8}
KEEP=${KEEP:-}   # KEEP=1: --keep-samples
CBOR=${CBOR:-}   # CBOR=1: replay --cbor

export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli
BIN="$CARGO_TARGET_DIR/release/doorwatch"
[ -x "$BIN" ] || { echo "no $BIN: build first (unset NO_BUILD)"; exit 1; }

WORK=$(mktemp -d)
SERVE_PID=
cleanup() { [ -n "$SERVE_PID" ] && kill "$SERVE_PID" 2>/dev/null; wait 2>/dev/null; rm -rf "$WORK"; }
trap cleanup EXIT

if [ -n "$FAKE_COST" ]; then
  DIAG=(--fake-diagnoser --fake-cost "$FAKE_COST"); WHAT="fake diagnoser, cost $FAKE_COST"
else
  "$BIN" simulate --out "$WORK/train" -n 140 --mix normal=5,roller=1,nut=1 --severity 0.5..1 \
      --sample-period 1ms --doors 20 --seed 11 >/dev/null
  "$BIN" train "$WORK/train" --out "$WORK/model.json" >/dev/null
  DIAG=(--model "$WORK/model.json"); WHAT="trained model"
fi
"$BIN" simulate --out "$WORK/ds" -n 200 --profiles 3 --sample-period 1ms --doors 20 >/dev/null
"$BIN" convert "$WORK/ds" --to "$WORK/ops.jsonl" >/dev/null 2>&1
DS="$WORK/ds"; [ -s "$WORK/ops.jsonl" ] && DS="$WORK/ops.jsonl"

start_serve() {
  rm -f "$WORK"/bench.sqlite*
  "$BIN" serve "${DIAG[@]}" --db "$WORK/bench.sqlite" \
      --listen 127.0.0.1:0 --no-auth ${KEEP:+--keep-samples} > "$WORK/serve.out" 2> "$WORK/serve.err" &
  SERVE_PID=$!
  for _ in $(seq 100); do grep -q "listening on" "$WORK/serve.out" 2>/dev/null && break; sleep 0.1; done
  URL=$(sed -n 's/^doorwatch serve: listening on //p' "$WORK/serve.out")
  [ -n "$URL" ] || { cat "$WORK/serve.err"; exit 1; }
}
stop_serve() { kill "$SERVE_PID"; wait "$SERVE_PID" 2>/dev/null || true; SERVE_PID=; }

echo "== machine: $(nproc) cores; operations of two ~3.2 s strokes at 1 ms ($(du -h "$DS" | cut -f1) for 200 ops); $WHAT; samples $([ -n "$KEEP" ] && echo kept || echo "not kept"); bodies $([ -n "$CBOR" ] && echo CBOR || echo JSON)"
start_serve
echo "== closed loop: 200 x $REPEAT operations, concurrency $CONCURRENCY, as fast as answered"
"$BIN" replay "$DS" --to "$URL" --rate 0 --concurrency "$CONCURRENCY" --repeat "$REPEAT" ${CBOR:+--cbor}
curl -s "$URL/api/v1/health" | python3 -c '
import json, sys
h = json.load(sys.stdin)
n, c = h["totals"]["operations"], h["counters"]["commits"]
print(f"   stored {n} operations in {c} commits ({n / max(c, 1):.1f} operations per commit)")'
stop_serve
start_serve
echo "== open loop: 200 x $REPEAT operations at $RATE operations/s, concurrency $CONCURRENCY"
"$BIN" replay "$DS" --to "$URL" --rate "$RATE" --concurrency "$CONCURRENCY" --repeat "$REPEAT" ${CBOR:+--cbor}
stop_serve
echo "== database: $(du -h "$WORK/bench.sqlite" | cut -f1) for $((200 * REPEAT)) operations"
