#!/usr/bin/env bash
# The door-health service with the real diagnosis (a model from `doorwatch demo`), for
# docs/scaling.md: closed-loop HTTP capacity (as fast as answered), the CPU the service
# spends per operation, and the growth of its SQLite database per operation, without and
# with --keep-samples. The load generator (`doorwatch replay`) shares the machine.
#
#   bench/fleet/service.sh [OPS=200] [REPEAT=10] [PERIOD=1ms]
#   HISTORY=on bench/fleet/service.sh    # every operation judged with its door's state
#                                        # (serve --history on; default auto: the rig's
#                                        # operations have no started_at, so none is)
#   CBOR=1 bench/fleet/service.sh        # replay --cbor: bodies as CBOR with typed
#                                        # float64 arrays instead of JSON
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
OPS=${1:-200}; REPEAT=${2:-10}; PERIOD=${3:-1ms}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
BIN="$CARGO_TARGET_DIR/release/doorwatch"
WORK=$(mktemp -d)
PID=
cleanup() { [ -n "$PID" ] && kill "$PID" 2>/dev/null; wait 2>/dev/null; rm -rf "$WORK"; }
trap cleanup EXIT
"$BIN" demo --out "$WORK/demo" --quick >/dev/null 2>&1
"$BIN" simulate --out "$WORK/ds" -n "$OPS" --profiles 3 --sample-period "$PERIOD" --doors 20 --seed 9 >/dev/null
"$BIN" convert "$WORK/ds" --to "$WORK/ops.jsonl" >/dev/null 2>&1
echo "== serve --history ${HISTORY:-auto}; bodies $([ -n "${CBOR:-}" ] && echo "CBOR (replay --cbor)" || echo JSON); $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $OPS operations of two ~3.2 s strokes at $PERIOD ($(du -h "$WORK/ops.jsonl" | cut -f1) of JSON), replayed $REPEAT times"
for keep in "" 1; do
  rm -f "$WORK"/db.sqlite*
  "$BIN" serve --model "$WORK/demo/model.json" --db "$WORK/db.sqlite" --listen 127.0.0.1:0 --no-auth \
      --history "${HISTORY:-auto}" ${keep:+--keep-samples} > "$WORK/serve.out" 2> "$WORK/serve.err" &
  PID=$!
  for _ in $(seq 300); do grep -q "listening on" "$WORK/serve.out" 2>/dev/null && break; sleep 0.1; done
  URL=$(sed -n 's/^doorwatch serve: listening on //p' "$WORK/serve.out")
  [ -n "$URL" ] || { cat "$WORK/serve.err"; exit 1; }
  sleep 0.5
  c0=$(awk '{print $14 + $15}' "/proc/$PID/stat")
  t0=$(date +%s.%N)
  "$BIN" replay "$WORK/ops.jsonl" --to "$URL" --rate 0 --concurrency 8 --repeat "$REPEAT" ${CBOR:+--cbor} > "$WORK/replay.txt" 2>&1
  t1=$(date +%s.%N)
  c1=$(awk '{print $14 + $15}' "/proc/$PID/stat")
  tck=$(getconf CLK_TCK)
  kill "$PID"; wait "$PID" 2>/dev/null || true; PID=
  n=$((OPS * REPEAT))
  bytes=$(du -cb "$WORK"/db.sqlite* | tail -1 | cut -f1)
  python3 - "$n" "$t0" "$t1" "$c0" "$c1" "$tck" "$bytes" "$([ -n "$keep" ] && echo kept || echo "not kept")" <<'PY'
import sys
n, t0, t1, c0, c1, tck, b, k = int(sys.argv[1]), *map(float, sys.argv[2:8]), sys.argv[8]
wall, cpu = t1 - t0, (c1 - c0) / tck
print(f"samples {k:<9} {n} operations in {wall:.1f} s: {n / wall:6.0f} operations/s closed loop; "
      f"service CPU {1e3 * cpu / n:.2f} ms per operation; database {b / 1e6:.1f} MB = {b / n / 1e3:.1f} kB per operation")
PY
  grep -iE "p50|p99|latency" "$WORK/replay.txt" | head -2 || true
done
