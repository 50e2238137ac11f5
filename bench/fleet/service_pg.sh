#!/usr/bin/env bash
# The service's closed-loop capacity with samples kept, on SQLite and on PostgreSQL
# (one instance, then two instances on one database, each fed by its own `doorwatch
# replay`), for docs/scaling.md. A throwaway PostgreSQL cluster (fsync on) is started
# on a free loopback port as the `postgres` user and removed afterwards. The load
# generators share the machine with the service and the database.
#
#   bench/fleet/service_pg.sh [OPS=200] [REPEAT=5] [PERIOD=1ms]
#   CBOR=1 bench/fleet/service_pg.sh     # replay --cbor
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
OPS=${1:-200}; REPEAT=${2:-5}; PERIOD=${3:-1ms}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
BIN="$CARGO_TARGET_DIR/release/doorwatch"
. "$root/bench/lib/pg.sh"
WORK=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
  # (not a bare `wait`: the PostgreSQL server is a child too, and stops only here)
  pg_stop "$WORK"
  rm -rf "$WORK"
}
trap cleanup EXIT
pg_start "$WORK" -c shared_buffers=256MB

"$BIN" demo --out "$WORK/demo" --quick >/dev/null 2>&1
"$BIN" simulate --out "$WORK/ds" -n "$OPS" --profiles 3 --sample-period "$PERIOD" --doors 20 --seed 9 >/dev/null
"$BIN" convert "$WORK/ds" --to "$WORK/ops.jsonl" >/dev/null 2>&1
# The second generator's copy: the same operations under other ids (new operations).
python3 - "$WORK/ops.jsonl" "$WORK/ops_b.jsonl" <<'PY'
import json, sys
with open(sys.argv[1]) as src, open(sys.argv[2], "w") as out:
    for line in src:
        op = json.loads(line)
        op["operation_id"] += ".b"
        out.write(json.dumps(op) + "\n")
PY
echo "== samples kept; bodies $([ -n "${CBOR:-}" ] && echo CBOR || echo JSON); $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); $OPS operations at $PERIOD, replayed $REPEAT times per generator; PostgreSQL $("$PGBIN/postgres" --version | awk '{print $3}') (fsync on)"

start() {  # start DB NAME: a serve on DB; sets URL_NAME
  "$BIN" serve --model "$WORK/demo/model.json" --db "$1" --listen 127.0.0.1:0 --no-auth \
      --keep-samples > "$WORK/$2.out" 2> "$WORK/$2.err" &
  PIDS+=($!)
  for _ in $(seq 300); do grep -q "listening on" "$WORK/$2.out" 2>/dev/null && break; sleep 0.1; done
  local url; url=$(sed -n 's/^doorwatch serve: listening on //p' "$WORK/$2.out")
  [ -n "$url" ] || { cat "$WORK/$2.err"; exit 1; }
  printf -v "URL_$2" '%s' "$url"
}
stop_all() { for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done; PIDS=(); }
run() {  # run LABEL URL...: one replay per URL at once (each its own operations)
  local label=$1; shift
  sleep 0.5
  local t0 t1 k=0 rp=() files=("$WORK/ops.jsonl" "$WORK/ops_b.jsonl")
  t0=$(date +%s.%N)
  for u in "$@"; do
    "$BIN" replay "${files[$k]}" --to "$u" --rate 0 --concurrency 8 --repeat "$REPEAT" ${CBOR:+--cbor} > "$WORK/replay$k.txt" 2>&1 &
    rp+=($!); k=$((k + 1))
  done
  for p in "${rp[@]}"; do wait "$p"; done
  t1=$(date +%s.%N)
  local n=$((OPS * REPEAT * $#))
  python3 -c "import sys; n,t0,t1=int(sys.argv[1]),float(sys.argv[2]),float(sys.argv[3]); print(f'{sys.argv[4]:<34} {n} operations in {t1-t0:5.1f} s: {n/(t1-t0):6.0f} operations/s')" "$n" "$t0" "$t1" "$label"
  grep -ihE "p50|p99|latency" "$WORK/replay0.txt" | head -1 || true
}

start "$WORK/db.sqlite" a; run "SQLite, one serve" "$URL_a"; stop_all
psql -c "CREATE DATABASE one"
start "postgres://postgres@127.0.0.1:$PGPORT/one?sslmode=disable" a; run "PostgreSQL, one serve" "$URL_a"; stop_all
psql -c "CREATE DATABASE two"
start "postgres://postgres@127.0.0.1:$PGPORT/two?sslmode=disable" a
start "postgres://postgres@127.0.0.1:$PGPORT/two?sslmode=disable" b
run "PostgreSQL, two serves, one db" "$URL_a" "$URL_b"; stop_all
psql -d two -Atc "SELECT 'stored once each: ' || count(*) || ' operation keys, ' || (SELECT count(*) FROM operations) || ' operations, ' || (SELECT sum(operations) FROM doors) || ' counted in doors' FROM operation_keys"
