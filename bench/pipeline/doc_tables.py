#!/usr/bin/env python3
"""Markdown tables for docs/pipeline.md from `doorwatch evaluate --format json` files:
for one evaluation, the detection figures, Table 7 of every method (our cells, then the
paper's), the confusion matrices and Table 4 beside the paper's.

  python3 doc_tables.py TITLE=EVAL.json ... [--table4] [--confusion-only]
                        [--methods signature,paper]

Nothing here is computed but formatting: every figure comes from the JSON.
"""
import json, sys

PAPER7 = {2.5: [82, 78, 82], 3.0: [93, 86, 91], 3.5: [100, 92, 93], 4.0: [100, 92, 96]}
PAPER7_AVG = [93.75, 87, 90.5]
PAPER4 = [[0.00643, 0.00741, 0.00844], [0.0056, 0.0080, 0.0041], [1.272, 1.681, 1.370],
          [0.00785, 0.00771, 0.00443], [0.0038, 0.0067, 0.0039], [1.28, 1.63, 1.31]]
NAMES = ["J_c", "α_c", "β_c", "J_o", "α_o", "β_o"]


def pct(v):
    return "–" if v is None else f"{v:.1f}"


def table7(e, m):
    classes = e["classes"]
    paper = classes == ["normal", "roller", "nut"]
    head = ["O/C time"] + classes + (["paper: normal", "roller", "nut"] if paper else [])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s, row in zip(e["settings"], m["table7"]):
        cells = [f"{s:g} s"] + [pct(v) for v in row]
        if paper:
            cells += [f"{v:g}" for v in PAPER7.get(s, ["", "", ""])]
        out.append("| " + " | ".join(cells) + " |")
    avg = ["**Average**"] + [f"**{pct(v)}**" for v in m["average"]]
    if paper:
        avg += [f"{v:g}" for v in PAPER7_AVG]
    out.append("| " + " | ".join(avg) + " |")
    return "\n".join(out)


def confusion(m):
    c = m["confusion"]
    cols = [p for j, p in enumerate(c["predicted"]) if any(r[j] for r in c["counts"])]
    idx = [c["predicted"].index(p) for p in cols]
    out = ["| true \\ answer | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]
    for t, r in zip(c["truth"], c["counts"]):
        out.append(f"| {t} | " + " | ".join(str(r[j]) for j in idx) + " |")
    return "\n".join(out)


def table4(e):
    t = e["table4"]
    conds = t["conditions"]
    paper = conds[:3] == ["normal", "roller", "nut"]
    head = ["parameter"] + conds + (["paper: normal", "roller", "nut"] if paper else [])
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for k, n in enumerate(NAMES):
        cells = [n] + ["–" if t["mean"][c][k] is None else f"{t['mean'][c][k]:.5g}" for c in range(len(conds))]
        if paper:
            cells += [f"{v:g}" for v in PAPER4[k]]
        out.append("| " + " | ".join(cells) + " |")
    out.append("| operations | " + " | ".join(str(n) for n in t["operations"]) + (" | | | |" if paper else " |"))
    return "\n".join(out)


def main():
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    want = None
    if "--methods" in sys.argv:
        want = sys.argv[sys.argv.index("--methods") + 1].split(",")
        args = [a for a in args if a != sys.argv[sys.argv.index("--methods") + 1]]
    for arg in args:
        title, path = arg.split("=", 1)
        e = json.load(open(path))
        d = e["detection"]
        fa = "–" if d["false_alarm_rate"] is None else f"{d['false_alarm_rate']:.2f} %"
        md = "–" if d["missed_rate"] is None else f"{d['missed_rate']:.2f} %"
        print(f"#### {title}\n")
        print(f"{e['operations']} operations. Detection: false alarms {d['false_alarms']} of "
              f"{d['healthy']} healthy ({fa}), missed detections {d['missed']} of {d['faulty']} "
              f"faulty ({md}), undetermined {d['undetermined']}.\n")
        for m in e["per_method"]:
            if want and m["method"] not in want:
                continue
            tag = " (default)" if m["method"] == e["primary"] else ""
            print(f"`{m['method']}`{tag} — {m['overall']:.2f} % of all operations correct:\n")
            if "--confusion-only" not in sys.argv:
                print(table7(e, m) + "\n")
            print(confusion(m) + "\n")
        if "--table4" in sys.argv:
            print("Table 4 (mean estimated parameters per condition):\n")
            print(table4(e) + "\n")


if __name__ == "__main__":
    main()
