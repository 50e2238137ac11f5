#!/usr/bin/env python3
"""Checks an `doorwatch evaluate --format json` result against thresholds and prints one
PASS/FAIL line per figure (for acceptance.sh). Exit status 1 if any figure fails."""
import argparse, json, sys

ap = argparse.ArgumentParser()
ap.add_argument("evaluation")
ap.add_argument("--method", default=None, help="default: the model's method")
ap.add_argument("--cell", type=float, help="every Table 7 cell ≥ this %%")
ap.add_argument("--average", type=float, help="every Average-row entry ≥ this %%")
ap.add_argument("--false-alarms", type=float, help="healthy false-alarm rate ≤ this %%")
ap.add_argument("--unknown", type=float, help="untrained fault classes answered `unknown` ≥ this %%")
a = ap.parse_args()
e = json.load(open(a.evaluation))
m = next(x for x in e["per_method"] if x["method"] == (a.method or e["primary"]))
ok = True
def line(good, what):
    global ok
    ok &= good
    print(f"{'PASS' if good else 'FAIL'} {a.evaluation}: {what}")
trained = [c for c in e["classes"] if c in e["trained_classes"]]
ti = [e["classes"].index(c) for c in trained]
if a.cell is not None:
    cells = [row[j] for row in m["table7"] for j in ti if row[j] is not None]
    line(min(cells) >= a.cell, f"{m['method']}: smallest Table 7 cell {min(cells):.1f} % (≥ {a.cell})")
if a.average is not None:
    av = [m["average"][j] for j in ti]
    line(min(av) >= a.average, f"{m['method']}: Average row {', '.join(f'{c} {v:.2f}' for c, v in zip(trained, av))} % (each ≥ {a.average})")
if a.false_alarms is not None:
    fa = e["detection"]["false_alarm_rate"]
    line(fa is not None and fa <= a.false_alarms, f"false alarms {e['detection']['false_alarms']} of {e['detection']['healthy']} healthy = {fa:.2f} % (≤ {a.false_alarms})")
if a.unknown is not None:
    c = m["confusion"]
    uj = c["predicted"].index("unknown")
    for i, t in enumerate(c["truth"]):
        if t in e["trained_classes"]:
            continue
        n = sum(c["counts"][i]); u = c["counts"][i][uj]
        line(n > 0 and 100 * u / n >= a.unknown, f"{m['method']}: untrained `{t}` answered unknown {u} of {n} = {100*u/max(n,1):.1f} % (≥ {a.unknown})")
sys.exit(0 if ok else 1)
