#!/usr/bin/env bash
# Re-trains every variant of a finished `bench/generalise/run.sh` with other signature
# classifier settings and prints, per variant, the share of untrained faults answered
# `unknown`, the smallest Table 7 cells of the incipient and standard sets (signature
# method) and the false alarms (healthy operations alarmed, %, the worse of the two
# sets), then the worst and median over the variants. Reuses the run's datasets; the
# variants' own results are left alone.
#
#   bench/generalise/sweep_classifier.sh KEY=VALUE ...     # [classifier] settings
#   bench/generalise/sweep_classifier.sh class_inflation=2.0
#   bench/generalise/sweep_classifier.sh net_scatter=true
#
# WORK (environment) defaults to /tmp/doorwatch-generalise (run.sh's). DOORWATCH: the
# binary (default: the release build of this checkout).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
[ $# -gt 0 ] || { sed -n '2,14p' "$0"; exit 2; }
work=${WORK:-/tmp/doorwatch-generalise}
D=${DOORWATCH:-$root/target/release/doorwatch}
out=$(mktemp -d); trap 'rm -rf "$out"' EXIT
"$D" train --print-config > "$out/c.toml"
for kv in "$@"; do
  k=${kv%%=*}; v=${kv#*=}
  grep -q "^$k = " "$out/c.toml" || { echo "no setting $k in train --print-config" >&2; exit 2; }
  sed -i "s/^$k = .*/$k = $v/" "$out/c.toml"
done
for v in "$work"/v0*; do
  n=$(basename "$v"); [ -f "$v/unknown.json" ] || continue
  "$D" train "$v/train" --config "$out/c.toml" --out "$out/$n.model.json" >/dev/null 2>&1 || { echo "$n: train failed"; continue; }
  for set in unknown incipient standard; do
    "$D" evaluate "$v/$set" --model "$out/$n.model.json" --format json > "$out/$n.$set.json" 2>/dev/null
  done
done
echo "settings: $*"
python3 - "$out" <<'PY'
import glob, json, os, statistics, sys
out = sys.argv[1]
rows = []
for f in sorted(glob.glob(out + "/v0*.unknown.json")):
    n = os.path.basename(f).split(".")[0]
    r = {}
    for s in ["unknown", "incipient", "standard"]:
        with open(f"{out}/{n}.{s}.json") as fh:
            j = json.load(fh)
        t = [m for m in j["per_method"] if m["method"] == "signature"][0]["table7"]
        if s == "unknown":  # the untrained classes' columns: the share answered unknown
            cells = [row[1:] for row in t]
            r[s] = sum(map(sum, cells)) / sum(map(len, cells))
        else:
            r[s] = min(map(min, t))
            # column 0 is `normal` (equal cells): false alarms, the worse of the two sets
            fa = 100.0 - sum(row[0] for row in t) / len(t)
            r["false_alarms"] = max(r.get("false_alarms", 0.0), fa)
    rows.append(r)
    print(n, " ".join(f"{k} {v:.1f}" for k, v in r.items()))
for k in ["unknown", "incipient", "standard", "false_alarms"]:
    vals = [r[k] for r in rows]
    worst = max(vals) if k == "false_alarms" else min(vals)
    print(f"{k}: worst {worst:.1f}, median {statistics.median(vals):.1f} over {len(vals)} variants")
PY
