#!/usr/bin/env python3
"""One line per `doorwatch evaluate --format json` file: for each method, the smallest
Table 7 cell and the Average row over the trained classes, the false-alarm and
missed-detection rates, and the share of untrained faults answered `unknown`.

  python3 summarize.py LABEL=EVAL.json ... [--method signature]
"""
import json, sys

args = [a for a in sys.argv[1:] if not a.startswith("--")]
want = None
if "--method" in sys.argv:
    want = sys.argv[sys.argv.index("--method") + 1]
    args = [a for a in args if a != want]
for arg in args:
    label, path = arg.split("=", 1) if "=" in arg else (arg, arg)
    e = json.load(open(path))
    d = e["detection"]
    trained = [c for c in e["classes"] if c in e["trained_classes"]]
    ti = [e["classes"].index(c) for c in trained]
    for m in e["per_method"]:
        if want and m["method"] != want:
            continue
        cells = [row[j] for row in m["table7"] for j in ti if row[j] is not None]
        av = [m["average"][j] for j in ti]
        c = m["confusion"]
        uj = c["predicted"].index("unknown")
        unk = [(c["counts"][i][uj], sum(c["counts"][i])) for i, t in enumerate(c["truth"]) if t not in e["trained_classes"]]
        u = sum(a for a, _ in unk), sum(b for _, b in unk)
        s = f"{label:<28} {m['method']:<9}"
        if cells:
            s += f" min cell {min(cells):5.1f}  avg " + "/".join(f"{v:.1f}" for v in av)
        s += f"  FA {d['false_alarm_rate'] if d['false_alarm_rate'] is not None else float('nan'):.2f}%  MD {d['missed_rate'] if d['missed_rate'] is not None else float('nan'):.2f}%"
        if u[1]:
            s += f"  unknown {u[0]}/{u[1]}"
        print(s)
