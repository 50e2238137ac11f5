#!/usr/bin/env bash
# Exact reducts on 200 objects x 12 attributes: doorwatch (criterion) against Python
# rough-set packages from PyPI, on the same tables (bench/roughset/tables/*.csv), in one
# run. Prints both times, the ratio, and whether the peers' reducts equal doorwatch's.
#
#   bash bench/roughset/run.sh            # PEER_TIMEOUT=600 s per peer and table
#
# The peers are pinned in bench/requirements.txt; the virtual environment goes to
# $BENCH_VENV (default /tmp/doorwatch-roughset-venv; .venv works too).
set -euo pipefail
cd "$(dirname "$0")/../.."
HERE=bench/roughset
VENV=${BENCH_VENV:-/tmp/doorwatch-roughset-venv}
TIMEOUT=${PEER_TIMEOUT:-600}
TARGET=${CARGO_TARGET_DIR:-target}
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1

if [ ! -x "$VENV/bin/python" ]; then
  python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install -q --disable-pip-version-check -r bench/requirements.txt

echo "==> doorwatch (criterion, release)"
cargo bench -p doorwatch --bench identify -- 'reducts/(exact|greedy)' 2>&1 | grep -E "^reducts|time:" || true
cargo build -q --release -p doorwatch-cli --no-default-features

OUT=$(mktemp -d)
for t in "$HERE"/tables/*.csv; do
  name=$(basename "$t" .csv)
  "$TARGET/release/doorwatch" roughset "$t" -d d --rules none --format json > "$OUT/$name.doorwatch.json"
  for peer in rough-theory rst-tools; do
    if timeout "$TIMEOUT" "$VENV/bin/python" "$HERE/peers.py" "$peer" "$t" > "$OUT/$name.$peer.json" 2> "$OUT/$name.$peer.err"; then
      :
    else
      echo "{\"peer\": \"$peer\", \"table\": \"$t\", \"seconds\": null, \"timeout\": $TIMEOUT}" > "$OUT/$name.$peer.json"
    fi
  done
done

"$VENV/bin/python" - "$OUT" "$TARGET/criterion" <<'PY'
import glob, json, os, sys
out, crit = sys.argv[1], sys.argv[2]
def ns(kind, name):
    p = os.path.join(crit, "reducts", f"{kind}_{name}", "new", "estimates.json")
    if not os.path.exists(p):
        p = os.path.join(crit, "reducts", kind, name, "new", "estimates.json")
    return json.load(open(p))["mean"]["point_estimate"]
print(f"{'table':<16} {'doorwatch exact':>16} {'greedy':>10}  {'peer':<13} {'peer time':>12} {'ratio':>9}  same answer")
for f in sorted(glob.glob(os.path.join(out, "*.doorwatch.json"))):
    name = os.path.basename(f).split(".")[0]
    dw = json.load(open(f))
    exact, greedy = ns("exact", name) * 1e-9, ns("greedy", name) * 1e-9
    ours = sorted(sorted(r) for r in dw["reducts"])
    for peer, mine, t_mine in [("rough-theory", ours, exact), ("rst-tools", [sorted(dw["greedy_reduct"])], greedy)]:
        p = json.load(open(os.path.join(out, f"{name}.{peer}.json")))
        if p["seconds"] is None:
            print(f"{name:<16} {exact*1e3:>13.3f} ms {greedy*1e3:>7.3f} ms  {peer:<13} {'> %d s' % p['timeout']:>12} {'> %.0f' % (p['timeout'] / t_mine):>9}  (timed out)")
            continue
        theirs = sorted(sorted(r) for r in p["reducts"])
        if peer == "rst-tools":
            same = "is a reduct" if theirs[0] in ours else "NOT a reduct"
        else:
            same = "yes" if theirs == mine else f"no ({len(theirs)} vs {len(mine)} reducts)"
        print(f"{name:<16} {exact*1e3:>13.3f} ms {greedy*1e3:>7.3f} ms  {peer:<13} {p['seconds']:>10.3f} s {p['seconds'] / t_mine:>9.0f}  {same}")
PY
rm -rf "$OUT"
