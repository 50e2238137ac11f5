"""Figures of the generalisation benchmark: per variant (from doorwatch evaluate/estimate
JSON and the LIF reference) and their distribution over variants (markdown).

    python bench/generalise/figures.py WORK/results.jsonl [--out docs/generalise.md]
"""

from __future__ import annotations

import json
import math
import statistics
import sys

# Issue 14's bars
BARS = {
    "incipient_cell": (">=", 94.0), "incipient_average": (">=", 98.0),
    "standard_cell": (">=", 98.0), "false_alarm_pct": ("<=", 1.0), "unknown_pct": (">=", 95.0),
}
PARAMS = ("J", "alpha", "beta")
TIE_PP = 0.01  # percentage points: a median error this close to the reference's is a tie


def table7_figures(e: dict) -> dict:
    """Smallest Table 7 cell (trained classes), its place, the Average row, false alarms."""
    m = next(x for x in e["per_method"] if x["method"] == e["primary"])
    ti = [j for j, c in enumerate(e["classes"]) if c in e["trained_classes"]]
    cells = [(row[j], e["classes"][j], e["settings"][r]) for r, row in enumerate(m["table7"])
             for j in ti if row[j] is not None]
    low = min(cells) if cells else (float("nan"), "-", "-")
    av = [m["average"][j] for j in ti if m["average"][j] is not None]
    det = e["detection"]
    return {
        "cell": low[0], "cell_at": f"{low[1]} {low[2]:g} s" if cells else "-",
        "average_min": min(av) if av else float("nan"),
        "average_mean": statistics.fmean(av) if av else float("nan"),
        "false_alarms": det["false_alarms"], "healthy": det["healthy"],
        "false_alarm_pct": det["false_alarm_rate"] if det["false_alarm_rate"] is not None else float("nan"),
        "missed": det["missed"], "faulty": det["faulty"],
    }


def unknown_share(e: dict) -> dict:
    """Share (%) of operations of untrained fault classes answered `unknown`, per class and all."""
    m = next(x for x in e["per_method"] if x["method"] == e["primary"])
    c = m["confusion"]
    uj = c["predicted"].index("unknown")
    per, n_all, u_all = {}, 0, 0
    for i, t in enumerate(c["truth"]):
        if t in e["trained_classes"]:
            continue
        n = sum(c["counts"][i])
        u = c["counts"][i][uj]
        per[t] = {"unknown": u, "n": n, "pct": 100.0 * u / n if n else float("nan")}
        n_all += n
        u_all += u
    return {"per_class": per, "n": n_all, "unknown": u_all, "pct": 100.0 * u_all / n_all if n_all else float("nan")}


def median_errors(strokes: list[dict]) -> dict:
    """Median |relative error| (%) of J, alpha, beta over the strokes that have all three."""
    ok = [s for s in strokes if s.get("error") is None
          and all(isinstance(s.get("err_" + k), (int, float)) and math.isfinite(s["err_" + k]) for k in PARAMS)]
    out = {k: 100.0 * statistics.median(abs(s["err_" + k]) for s in ok) if ok else float("nan") for k in PARAMS}
    out.update(strokes=len(ok), failed=len(strokes) - len(ok))
    return out


def variant_figures(variant: int, phys: dict, evals: dict, est: list, ref: list) -> dict:
    std, inc = table7_figures(evals["standard"]), table7_figures(evals["incipient"])
    unk = unknown_share(evals["unknown"])
    dw_err, ref_err = median_errors(est), median_errors(ref)
    fa = [std["false_alarm_pct"], inc["false_alarm_pct"]]
    rec = {
        "variant": variant,
        "physics": {k: phys[k] for k in ("control", "antiwindup", "profile", "friction", "encoder_cpr")}
        | {k: round(phys[k], 3) for k in ("kt_scale", "noise_scale", "stribeck", "roller_width_m")}
        | {"nut_harmonics": phys["nut_harmonics"]},
        "standard": std, "incipient": inc, "unknown": unk,
        "false_alarm_pct": max(fa),
        "estimate": {"doorwatch": dw_err, "reference": ref_err},
    }
    rec["failures"] = failures(rec)
    return rec


def failures(rec: dict) -> list[str]:
    got = {
        "incipient_cell": (rec["incipient"]["cell"], rec["incipient"]["cell_at"]),
        "incipient_average": (rec["incipient"]["average_min"], ""),
        "standard_cell": (rec["standard"]["cell"], rec["standard"]["cell_at"]),
        "false_alarm_pct": (rec["false_alarm_pct"], ""),
        "unknown_pct": (rec["unknown"]["pct"], ""),
    }
    out = []
    for name, (op, bar) in BARS.items():
        v, where = got[name]
        ok = v >= bar if op == ">=" else v <= bar
        if not ok:
            why = ""
            if where:
                why = " (" + where + (": healthy operations alarmed" if where.startswith("normal") else
                                      ": faulty operations missed, misclassified or `unknown`") + ")"
            out.append(f"{name} {v:.1f} {'<' if op == '>=' else '>'} {bar:g}{why}")
    dw, ref = rec["estimate"]["doorwatch"], rec["estimate"]["reference"]
    worse = [k for k in PARAMS if dw[k] > ref[k] + TIE_PP]
    if worse:
        out.append("estimate worse than LIF+LS: " + ", ".join(f"{k} {dw[k]:.2f} % vs {ref[k]:.2f} %" for k in worse))
    return out


def variant_line(rec: dict) -> str:
    p = rec["physics"]
    return (f"variant {rec['variant']}: {p['control']}/{p['profile']}/{p['friction']}/{p['encoder_cpr']} cpr: "
            f"standard cell {rec['standard']['cell']:.1f}, incipient cell {rec['incipient']['cell']:.1f} "
            f"avg {rec['incipient']['average_min']:.1f}, false alarms {rec['false_alarm_pct']:.2f} %, "
            f"unknown {rec['unknown']['pct']:.1f} %; {'; '.join(rec['failures']) or 'all bars met'} "
            f"({rec['seconds']['total']:.0f} s)")


def quartiles(xs: list[float]) -> tuple:
    xs = sorted(x for x in xs if isinstance(x, (int, float)) and math.isfinite(x))
    if not xs:
        return (float("nan"),) * 5
    if len(xs) == 1:
        return (xs[0],) * 5
    q = statistics.quantiles(xs, n=4, method="inclusive")
    return xs[0], q[0], q[1], q[2], xs[-1]


def markdown(results: list[dict], wall_s: float | None = None, command: str | None = None) -> str:
    n = len(results)
    rows = [
        ("standard: smallest Table 7 cell, %", [r["standard"]["cell"] for r in results], "≥ 98"),
        ("standard: Average row (lowest class), %", [r["standard"]["average_min"] for r in results], ""),
        ("incipient: smallest Table 7 cell, %", [r["incipient"]["cell"] for r in results], "≥ 94"),
        ("incipient: Average row (lowest class), %", [r["incipient"]["average_min"] for r in results], "≥ 98"),
        ("false alarms (worse of the two test sets), %", [r["false_alarm_pct"] for r in results], "≤ 1"),
        ("untrained faults answered `unknown`, %", [r["unknown"]["pct"] for r in results], "≥ 95"),
    ]
    for k, sym in zip(PARAMS, ("J", "α", "β")):
        rows.append((f"estimate: doorwatch median error {sym}, %", [r["estimate"]["doorwatch"][k] for r in results], "≤ ref"))
        rows.append((f"estimate: LIF + LS reference median error {sym}, %", [r["estimate"]["reference"][k] for r in results], ""))
    own = any(r.get("protocol", {}).get("simulator") == "doorwatch" for r in results)
    if own:
        out = ["# Generalisation: doorwatch on physics variants of its own simulator", ""]
        out.append("Generated by `bench/generalise/run.sh --simulator doorwatch` (issue 14). Each "
                   "variant is one draw of `bench/generalise/dwsim.py` (a `doorwatch simulate "
                   "--config`: motor, loop gains, feed-forward, profile, encoder, noise, breakaway, "
                   "ripple, fault-signature shapes), trained and tested on its own data with the "
                   "protocol of bench/pipeline/acceptance.sh mapped to `doorwatch simulate`.")
    else:
        out = ["# Generalisation: doorwatch on physics variants of the independent simulator", ""]
        out.append("Generated by `bench/generalise/run.sh` (issue 14). Each variant is one draw of "
                   "`tools/indsim/physics.py` (motor, controller structure and gains, anti-windup, "
                   "profile, encoder, noise, friction law, ripple, fault-signature shapes; see "
                   "tools/indsim/README.md), trained and tested on its own data with the protocol of "
                   "bench/pipeline/acceptance.sh.")
    out.append("")
    if command:
        out += [f"Command: `{command}`", ""]
    quick = any(r.get("quick") for r in results)
    out.append(f"{n} variant(s){' (--quick: tiny sets, not the protocol)' if quick else ''}"
               + (f", {wall_s / 60:.1f} min of wall time for the variants run now" if wall_s is not None else "") + ".")
    out += ["", "## Distribution over variants", "",
            "| figure | min | q1 | median | q3 | max | bar |", "|---|---|---|---|---|---|---|"]
    for name, xs, bar in rows:
        q = quartiles(xs)
        out.append(f"| {name} | " + " | ".join(f"{x:.2f}" for x in q) + f" | {bar} |")
    out += ["", "## Per variant", "",
            "| variant | control / profile / friction / encoder | Kt×, noise× | std cell (where) | inc cell (where) | inc avg | FA std/inc | unknown: per class (all) | est. J/α/β % (ref) |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        p, e = r["physics"], r["estimate"]
        est = "/".join(f"{e['doorwatch'][k]:.2f}" for k in PARAMS) + " (" + "/".join(f"{e['reference'][k]:.2f}" for k in PARAMS) + ")"
        unk = ", ".join(f"{c} {u['unknown']}/{u['n']}" for c, u in r["unknown"]["per_class"].items())
        fa = ", ".join(f"{r[s]['false_alarms']}/{r[s]['healthy']}" for s in ("standard", "incipient"))
        out.append(f"| {r['variant']} | {p['control']} / {p['profile']} / {p['friction']} / {p['encoder_cpr']} | "
                   f"{p['kt_scale']:.2f}, {p['noise_scale']:.2f} | {r['standard']['cell']:.1f} ({r['standard']['cell_at']}) | "
                   f"{r['incipient']['cell']:.1f} ({r['incipient']['cell_at']}) | {r['incipient']['average_min']:.1f} | "
                   f"{fa} | {unk} ({r['unknown']['pct']:.1f} %) | {est} |")
    out += ["", "## Which variants fail, and why", ""]
    failing = [r for r in results if r["failures"]]
    if not failing:
        out.append("Every variant meets every bar.")
    for r in failing:
        out.append(f"- variant {r['variant']}: " + "; ".join(r["failures"]))
    out += ["", f"{len(failing)} of {n} variant(s) miss at least one bar.", ""]
    return "\n".join(out)


def main(argv) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 2
    with open(argv[0]) as f:
        last = {}
        for line in f:  # the last record of each variant (a later run supersedes)
            if line.strip():
                r = json.loads(line)
                last[r["variant"]] = r
    text = markdown([last[v] for v in sorted(last)])
    if len(argv) == 3 and argv[1] == "--out":
        with open(argv[2], "w") as f:
            f.write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
