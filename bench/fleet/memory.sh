#!/usr/bin/env bash
# Peak memory and throughput of `doorwatch estimate` / `diagnose` on two fleet archives,
# one 10× the size of the other, and a kill -9 / --resume check on the large one.
#
#   bench/fleet/memory.sh [OPS] [MEMBERS]     (defaults: 800 operations per member, 10 members)
#
# Each member is a dataset folder of OPS simulated operations (two 3 s strokes at 256 µs,
# ≈ 1.3 MB of CSV per operation: 800 operations ≈ 1 GB). The small archive holds one
# member, the large one MEMBERS members (different seeds). Peak RSS, wall and CPU time
# come from the kernel (os.wait4, bench/peers/rusage.py). The work folder is
# $FLEET_WORK (default: a new folder under /tmp) and is deleted at the end unless KEEP=1.
# It refuses to start when the archives would leave less than 8 GB free on its disk.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
OPS=${1:-800}
MEMBERS=${2:-10}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$root/target}"
[ -n "${NO_BUILD:-}" ] || cargo build --release -q -p doorwatch-cli --manifest-path "$root/Cargo.toml"
BIN="$CARGO_TARGET_DIR/release/doorwatch"
RU="python3 $root/bench/peers/rusage.py"
WORK="${FLEET_WORK:-$(mktemp -d /tmp/doorwatch-fleet.XXXXXX)}"
mkdir -p "$WORK"
[ -n "${KEEP:-}" ] || trap 'rm -rf "$WORK"' EXIT

need_kb=$(( (MEMBERS + 1) * OPS * 1300 + 8 * 1024 * 1024 ))
free_kb=$(df -Pk "$WORK" | awk 'NR == 2 {print $4}')
if [ "$free_kb" -lt "$need_kb" ]; then
  echo "not enough disk at $WORK: $((free_kb / 1048576)) GB free, need $((need_kb / 1048576)) GB (archives + 8 GB)" >&2
  exit 2
fi
echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(free -g | awk '/Mem:/ {print $2}') GB RAM, load $(cut -d' ' -f1-3 /proc/loadavg)"

sim() {  # sim DIR SEED
  [ -f "$1/manifest.csv" ] || "$BIN" simulate --out "$1" -n "$OPS" --sample-period 256us --profiles 3 \
      --doors 8 --seed "$2" --mix normal=4,roller=1,nut=1 --severity 0.5..1 >/dev/null
}
mkdir -p "$WORK/small" "$WORK/large"
sim "$WORK/small/m01" 1
for k in $(seq 1 "$MEMBERS"); do sim "$WORK/large/m$(printf %02d "$k")" "$k"; done
[ -f "$WORK/demo/model.json" ] || "$BIN" demo --out "$WORK/demo" --quick >/dev/null 2>&1
size() { du -sb "$1" | awk '{printf "%.2f GB", $1 / 1e9}'; }
ops() { cat "$1"/*/manifest.csv | grep -vc '^operation_id' | awk '{print $1 / 2}'; }
echo "== small archive: $(size "$WORK/small"), $(ops "$WORK/small") operations; large: $(size "$WORK/large"), $(ops "$WORK/large") operations"

run() {  # run LABEL ARCHIVE OUT CMD...
  local label=$1 arch=$2 out=$3; shift 3
  local j; j=$($RU --stdout "$out" -- "$@" 2>"$WORK/err.txt") || { cat "$WORK/err.txt" >&2; return 1; }
  echo "$j" > "$WORK/last-$label.json"
  local n; n=$(ops "$arch")
  python3 - "$label" "$j" "$n" "$(du -sb "$arch" | cut -f1)" <<'PY'
import json, sys
label, j, n, b = sys.argv[1], json.loads(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
print(f"{label:<34} peak RSS {j['maxrss_mib']:7.1f} MiB  wall {j['wall_s']:7.1f} s  cpu {j['cpu_s']:7.1f} s  "
      f"{n / j['wall_s']:7.0f} ops/s  {b / j['wall_s'] / 1e6:6.0f} MB/s  {1e6 * j['cpu_s'] / n:6.0f} µs cpu/op")
PY
}
for a in small large; do
  run "estimate $a (--out, all cores)" "$WORK/$a" /dev/null "$BIN" estimate "$WORK/$a" --out "$WORK/est-$a.csv" --force
  run "diagnose $a (--out, all cores)" "$WORK/$a" /dev/null "$BIN" diagnose "$WORK/$a" --model "$WORK/demo/model.json" --out "$WORK/diag-$a.csv" --force
done

echo "== kill -9 mid-run and --resume (estimate, large archive)"
rm -f "$WORK/res.csv" "$WORK/res.csv.partial" "$WORK/res.csv.journal"
"$BIN" estimate "$WORK/large" --out "$WORK/res.csv" --checkpoint 1 2>/dev/null &
pid=$!
# Kill at ≈ 40 % of the uninterrupted run's time.
full=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['wall_s'])" "$WORK/last-estimate large (--out, all cores).json")
sleep "$(python3 -c "print(0.4 * $full)")"
if ! kill -9 "$pid" 2>/dev/null; then
  echo "the run finished before it could be killed: use a larger archive" >&2; exit 1
fi
wait "$pid" 2>/dev/null || true
done_rows=$(( $(wc -l < "$WORK/res.csv.partial") - 1 ))
echo "killed after $done_rows rows written to res.csv.partial (journal: $(wc -l < "$WORK/res.csv.journal") lines)"
"$BIN" estimate "$WORK/large" --out "$WORK/res.csv" --resume 2> "$WORK/resume.err" || { cat "$WORK/resume.err"; exit 1; }
grep -iE "resum|checkpoint" "$WORK/resume.err" | head -3 || true
if cmp -s "$WORK/res.csv" "$WORK/est-large.csv"; then
  echo "resumed output is byte-identical to the uninterrupted run ($(( $(wc -l < "$WORK/res.csv") - 1 )) rows)"
else
  echo "RESUMED OUTPUT DIFFERS from the uninterrupted run:"; diff <(sort "$WORK/res.csv") <(sort "$WORK/est-large.csv") | head
  exit 1
fi
