#!/usr/bin/env bash
# Issue 17's scale-out figure: two `serve` instances on one PostgreSQL database, fed by
# NATS JetStream (server-mapped partitions, KV leases), a fleet *history* replayed (per-door
# state matters: commissioning, references, trends), one instance `kill -9`ed mid-stream
# and restarted. Checks, against a single `serve` on SQLite fed the same history over
# HTTP one operation at a time:
#   - every published operation stored exactly once (operation_keys = operations = N);
#   - every door's state (the door_state JSON) and its per-operation verdicts equal;
#   - the time from the kill until the survivor owns every partition.
# A throwaway PostgreSQL cluster and nats-server run on free loopback ports and are removed.
#
#   bench/scaling/failover.sh [DOORS_PER_TRAIN=4] [DAYS=6] [OPS_PER_DAY=8] [RATE=25]
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
DPT=${1:-4}; DAYS=${2:-6}; OPD=${3:-8}; RATE=${4:-25}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
BIN="$CARGO_TARGET_DIR/release/doorwatch"
. "$root/bench/lib/pg.sh"
NATS=$(command -v nats-server || echo /usr/sbin/nats-server)
[ -x "$NATS" ] || { echo "nats-server is not installed (apt-get install nats-server)"; exit 1; }
WORK=$(mktemp -d)
PIDS=()
cleanup() {
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; wait "$p" 2>/dev/null || true; done
  # (not a bare `wait`: the PostgreSQL server is a child too, and stops only here)
  pg_stop "$WORK"
  rm -rf "$WORK"
}
trap cleanup EXIT
now() { date +%s.%N; }
since() { python3 -c "import sys; print(f'{float(sys.argv[2]) - float(sys.argv[1]):.2f}')" "$1" "$2"; }

# PostgreSQL (fsync on) and nats-server with the partition mapping.
pg_start "$WORK"
psql -c "CREATE DATABASE fleet" >/dev/null
PGURL="postgres://postgres@127.0.0.1:$PGPORT/fleet?sslmode=disable"
NPORT=$(free_port)
cat > "$WORK/nats.conf" <<EOF
listen: 127.0.0.1:$NPORT
jetstream { store_dir: "$WORK/js" }
mappings = {
  "doorwatch.ops.*": "doorwatch.ops.{{partition(16,1)}}.{{wildcard(1)}}"
}
EOF
"$NATS" -c "$WORK/nats.conf" > "$WORK/nats.log" 2>&1 &
PIDS+=($!)
for _ in $(seq 100); do (echo > "/dev/tcp/127.0.0.1/$NPORT") 2>/dev/null && break; sleep 0.05; done

# A fleet history and a calibrated model (per-door state in the service).
"$BIN" simulate --out "$WORK/rig" -n 120 --seed 3 --mix normal=6,roller=1,nut=1 >/dev/null
"$BIN" train "$WORK/rig" --out "$WORK/rig.json" >/dev/null 2>&1
"$BIN" simulate --fleet --out "$WORK/fl" --seed 5 --trains 2 --doors-per-train "$DPT" --days "$DAYS" --ops-per-day "$OPD" >/dev/null
"$BIN" calibrate "$WORK/fl" --model "$WORK/rig.json" --out "$WORK/model.json" >/dev/null 2>&1
"$BIN" convert "$WORK/fl" --to "$WORK/ops.jsonl" >/dev/null 2>&1
N=$(wc -l < "$WORK/ops.jsonl")

start() {  # start NAME DB [serve flags...]: sets URL_NAME, PID_NAME
  local name=$1 db=$2; shift 2
  "$BIN" serve --model "$WORK/model.json" --db "$db" --listen 127.0.0.1:0 --no-auth "$@" \
      > "$WORK/$name.out" 2> "$WORK/$name.err" &
  local pid=$!; PIDS+=("$pid")
  for _ in $(seq 300); do grep -q "listening on" "$WORK/$name.out" 2>/dev/null && break; sleep 0.1; done
  local url; url=$(sed -n 's/^doorwatch serve: listening on //p' "$WORK/$name.out")
  [ -n "$url" ] || { cat "$WORK/$name.err"; exit 1; }
  printf -v "URL_$name" '%s' "$url"; printf -v "PID_$name" '%s' "$pid"
}
owned() { curl -s "$1/api/v1/health" | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["nats"]["owned"]))' 2>/dev/null || echo 0; }
pg_count() { psql -tA -d fleet -c "SELECT (SELECT count(*) FROM operation_keys) || ' ' || (SELECT count(*) FROM operations)"; }

echo "== $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg); a fleet history of $N operations ($((2 * DPT)) doors, $DAYS days, $OPD per door and day, 1 ms); PostgreSQL $("$PGBIN/postgres" --version | awk '{print $3}'), nats-server $("$NATS" --version | awk '{print $NF}')"

# The reference: one serve on SQLite, the history over HTTP one operation at a time.
start REF "$WORK/ref.sqlite"
"$BIN" replay "$WORK/ops.jsonl" --to "$URL_REF" --concurrency 1 > "$WORK/ref.txt" 2>&1
kill "$PID_REF"; wait "$PID_REF" 2>/dev/null || true

# Two instances on PostgreSQL + JetStream; A killed (-9) when a third is stored.
start A "$PGURL" --nats "nats://127.0.0.1:$NPORT"
start B "$PGURL" --nats "nats://127.0.0.1:$NPORT"
for _ in $(seq 150); do [ "$(owned "$URL_A")" = 8 ] && [ "$(owned "$URL_B")" = 8 ] && break; sleep 0.2; done
echo "partitions owned before the kill: A $(owned "$URL_A"), B $(owned "$URL_B")"
"$BIN" replay "$WORK/ops.jsonl" --nats "nats://127.0.0.1:$NPORT" --rate "$RATE" > "$WORK/replay.txt" 2>&1 &
RP=$!; PIDS+=("$RP")
while [ "$(pg_count | cut -d' ' -f1)" -lt $((N / 3)) ]; do sleep 0.1; done
kill -9 "$PID_A"; t0=$(now)
echo "A killed (-9) with $(pg_count | cut -d' ' -f1) of $N stored"
while [ "$(owned "$URL_B")" != 16 ]; do sleep 0.1; done
echo "survivor B owned all 16 partitions $(since "$t0" "$(now)") s after the kill"
start A "$PGURL" --nats "nats://127.0.0.1:$NPORT"
wait "$RP" || true
t1=$(now)
while [ "$(pg_count | cut -d' ' -f1)" -lt "$N" ]; do
  [ "$(since "$t1" "$(now)" | cut -d. -f1)" -lt 120 ] || { echo "timeout: $(pg_count) of $N"; break; }
  sleep 0.2
done
sleep 1
echo "A restarted: owns $(owned "$URL_A"), B $(owned "$URL_B") partitions"
read -r keys ops < <(pg_count)
echo "stored: $keys keys, $ops operations of $N published"

# Compare with the reference: door states and every operation's verdict, class and report.
psql -tA -d fleet -c "COPY (SELECT door_id, state FROM door_state ORDER BY door_id) TO STDOUT WITH CSV" > "$WORK/pg_states.csv"
psql -tA -d fleet -c "COPY (SELECT door_id, operation_id, verdict, class, coalesce(door_report, '') FROM operations ORDER BY door_id, operation_id) TO STDOUT WITH CSV" > "$WORK/pg_ops.csv"
python3 - "$WORK/ref.sqlite" "$WORK/pg_states.csv" "$WORK/pg_ops.csv" "$N" <<'PY'
import csv, json, sqlite3, sys
ref = sqlite3.connect(sys.argv[1])
rs = {d: json.loads(s) for d, s in ref.execute("SELECT door_id, state FROM door_state")}
ps = {d: json.loads(s) for d, s in csv.reader(open(sys.argv[2]))}
ro = {(r[0], r[1]): (r[2], r[3], r[4] or "") for r in ref.execute(
    "SELECT door_id, operation_id, verdict, class, coalesce(door_report, '') FROM operations")}
po = {(r[0], r[1]): (r[2], r[3], r[4]) for r in csv.reader(open(sys.argv[3]))}
def norm(v):  # the stored JSON text may differ in key order or float spelling only
    return json.loads(v) if v else None
same_states = sum(1 for d in rs if ps.get(d) == rs[d])
same_ops = sum(1 for k in ro if k in po and po[k][:2] == ro[k][:2] and norm(po[k][2]) == norm(ro[k][2]))
print(f"reference (one serve, SQLite, HTTP in order): {len(ro)} operations, {len(rs)} doors")
print(f"door states equal to the reference: {same_states} of {len(rs)} doors")
print(f"operations with the same verdict, class and door report: {same_ops} of {len(ro)}")
ok = same_states == len(rs) and same_ops == len(ro) == int(sys.argv[4]) and len(po) == len(ro)
print("RESULT:", "equal" if ok else "DIFFERENT")
for d in sorted(rs):
    if ps.get(d) != rs[d]:
        diff = [k for k in rs[d] if ps.get(d, {}).get(k) != rs[d][k]]
        print(f"  {d}: differs in {diff[:8]}")
PY
