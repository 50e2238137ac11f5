#!/usr/bin/env bash
# NATS JetStream ingestion, for docs/scaling.md: Debian's nats-server (-js, the partition
# mapping in its configuration) on a free loopback port, `doorwatch serve --nats` with
# the real diagnosis (a model from `doorwatch demo --quick`), one SQLite file per
# instance. Prints
#   1. the ingest rate of one instance: a dataset published with `replay --nats`
#      (CBOR), from the first publish to the last operation stored;
#   2. the same with two instances;
#   3. the takeover: two instances, the dataset published at RATE operations/s, one
#      instance `kill -9`ed when a third is stored; the time until the survivor owns
#      every partition, whether every operation is stored, how many twice; the killed
#      one restarted (it takes its share back).
#
#   bench/nats/run.sh [OPS=200] [REPEAT=5] [PERIOD=256us] [RATE=40]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
OPS=${1:-200}; REPEAT=${2:-5}; PERIOD=${3:-256us}; RATE=${4:-40}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
BIN="$CARGO_TARGET_DIR/release/doorwatch"
NATS=$(command -v nats-server || echo /usr/sbin/nats-server)
WORK=$(mktemp -d)
PIDS=()
cleanup() { for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null; rm -rf "$WORK"; }
trap cleanup EXIT
port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }

"$BIN" demo --out "$WORK/demo" --quick >/dev/null 2>&1
"$BIN" simulate --out "$WORK/ds" -n "$OPS" --profiles 3 --sample-period "$PERIOD" --doors 20 --seed 9 >/dev/null
"$BIN" convert "$WORK/ds" --to "$WORK/ops.jsonl" >/dev/null 2>&1

start_nats() {
  NPORT=$(port)
  rm -rf "$WORK/js"
  cat > "$WORK/nats.conf" <<EOF
listen: 127.0.0.1:$NPORT
jetstream { store_dir: "$WORK/js" }
mappings = {
  "doorwatch.ops.*": "doorwatch.ops.{{partition(16,1)}}.{{wildcard(1)}}"
}
EOF
  "$NATS" -c "$WORK/nats.conf" > "$WORK/nats.log" 2>&1 &
  NPID=$!; PIDS+=("$NPID")
  for _ in $(seq 100); do (echo > "/dev/tcp/127.0.0.1/$NPORT") 2>/dev/null && break; sleep 0.05; done
}

# start_serve NAME: serve --nats on its own database; sets URL_NAME and PID_NAME.
start_serve() {
  local name=$1
  "$BIN" serve --model "$WORK/demo/model.json" --db "$WORK/$name.sqlite" --listen 127.0.0.1:0 --no-auth \
      --nats "nats://127.0.0.1:$NPORT" > "$WORK/$name.out" 2> "$WORK/$name.err" &
  local pid=$!; PIDS+=("$pid")
  for _ in $(seq 300); do grep -q "listening on" "$WORK/$name.out" 2>/dev/null && break; sleep 0.1; done
  local url; url=$(sed -n 's/^doorwatch serve: listening on //p' "$WORK/$name.out")
  [ -n "$url" ] || { cat "$WORK/$name.err"; exit 1; }
  printf -v "URL_$name" %s "$url"; printf -v "PID_$name" %s "$pid"
}

owned() { curl -s "$1/api/v1/health" | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["nats"]["owned"]))' 2>/dev/null || echo 0; }
stored() { python3 - "$@" <<'PY'
import sqlite3, sys, os
rows = []
for db in sys.argv[1:]:
    if os.path.exists(db):
        rows.append({tuple(r) for r in sqlite3.connect(db).execute("SELECT door_id, operation_id FROM operations")})
union = set().union(*rows) if rows else set()
twice = len(rows[0] & rows[1]) if len(rows) == 2 else 0
print(len(union), twice)
PY
}
wait_stored() { # N DB...: seconds until N distinct operations are stored
  local n=$1; shift
  local t0; t0=$(date +%s.%N)
  while [ "$(stored "$@" | cut -d' ' -f1)" -lt "$n" ]; do sleep 0.2; done
  python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$t0" "$(date +%s.%N)"
}
N=$((OPS * REPEAT))
echo "== $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $OPS operations of two ~3.2 s strokes at $PERIOD, replayed $REPEAT times ($N), CBOR; nats-server $("$NATS" --version | awk '{print $NF}')"

for instances in 1 2; do
  start_nats
  start_serve A; [ "$instances" = 2 ] && start_serve B
  for _ in $(seq 100); do
    total=$(( $(owned "$URL_A") + $([ "$instances" = 2 ] && owned "$URL_B" || echo 0) ))
    [ "$total" = 16 ] && { [ "$instances" = 1 ] || [ "$(owned "$URL_A")" = 8 ]; } && break; sleep 0.2
  done
  t0=$(date +%s.%N)
  "$BIN" replay "$WORK/ops.jsonl" --nats "nats://127.0.0.1:$NPORT" --cbor --concurrency 64 --repeat "$REPEAT" > "$WORK/replay.txt" 2>&1
  dbs=("$WORK/A.sqlite"); [ "$instances" = 2 ] && dbs+=("$WORK/B.sqlite")
  while [ "$(stored "${dbs[@]}" | cut -d' ' -f1)" -lt "$N" ]; do sleep 0.2; done
  t1=$(date +%s.%N)
  python3 -c "import sys; n,a,b=int(sys.argv[1]),float(sys.argv[2]),float(sys.argv[3]); print(f'{sys.argv[4]} instance(s): {n} operations stored in {b-a:.1f} s = {n/(b-a):.0f} operations/s (publish to last commit)')" "$N" "$t0" "$t1" "$instances"
  grep -E "throughput" "$WORK/replay.txt" | sed 's/^/  replay --nats (publish only):/'
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done; wait 2>/dev/null || true; PIDS=()
  rm -f "$WORK"/*.sqlite*
done

echo "== takeover: two instances, $N operations published at $RATE/s, A killed (-9) when a third is stored"
start_nats
start_serve A; start_serve B
for _ in $(seq 100); do [ "$(owned "$URL_A")" = 8 ] && [ "$(owned "$URL_B")" = 8 ] && break; sleep 0.2; done
"$BIN" replay "$WORK/ops.jsonl" --nats "nats://127.0.0.1:$NPORT" --cbor --rate "$RATE" --repeat "$REPEAT" > "$WORK/replay.txt" 2>&1 &
RP=$!; PIDS+=("$RP")
while [ "$(stored "$WORK/A.sqlite" "$WORK/B.sqlite" | cut -d' ' -f1)" -lt $((N / 3)) ]; do sleep 0.1; done
kill -9 "$PID_A"; t0=$(date +%s.%N)
while [ "$(owned "$URL_B")" != 16 ]; do sleep 0.1; done
t1=$(date +%s.%N)
python3 -c "import sys; print(f'survivor B owned all 16 partitions {float(sys.argv[2]) - float(sys.argv[1]):.2f} s after kill -9 of A')" "$t0" "$t1"
wait "$RP" || true
wait_stored "$N" "$WORK/A.sqlite" "$WORK/B.sqlite" > /dev/null
read -r union twice < <(stored "$WORK/A.sqlite" "$WORK/B.sqlite")
echo "stored: $union distinct of $N published; $twice stored by both (committed by A, not acknowledged before the kill)"
start_serve A
for _ in $(seq 100); do [ "$(owned "$URL_A")" = 8 ] && break; sleep 0.2; done
echo "A restarted: owns $(owned "$URL_A"), B $(owned "$URL_B") partitions"
