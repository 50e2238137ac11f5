"""The estimation reference of issue 14: a plain whole-stroke LIF + least squares in NumPy.

Per stroke: the moving part of the stroke (centred-difference speed above 10 % of its
peak, 1 % of the travel away from both ends; no other window exclusions), the LIF filter
of the paper with one fixed span (0.03 s, L = round(0.03 s / Ts)) and column-scaled
ordinary least squares; J = Kt/b1, α = Kt a1/b1, β = -Kt c/(T² b1). Errors are of
J/Kt, α/Kt, β/Kt (the true values per the stroke's true Ke), as doorwatch reports them. The numerics are
bench/estimate/lif_numpy.py's (`estimate_ls_fast`), written from the maths independently
of doorwatch's Rust code; this file only fixes the settings and reads a dataset.

    python bench/generalise/lif_reference.py DATASET...    # median |error| J, α, β (%)
"""

from __future__ import annotations

import csv
import os
import sys
import tomllib

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "estimate"))
import lif_numpy  # noqa: E402

SPAN_S = 0.03  # fixed LIF span
THRESHOLD, SPEED_SPAN_S, END_ZONE = 0.1, 0.01, 0.01


def torque_constant(ds: str) -> float:
    path = os.path.join(ds, "dataset.toml")
    if os.path.exists(path):
        with open(path, "rb") as f:
            return float(tomllib.load(f).get("torque_constant", 1.0))
    return 1.0


def stroke_errors(ds: str) -> list[dict]:
    """Relative errors of J/Kt, alpha/Kt, beta/Kt for every stroke with truth.

    As `doorwatch estimate --truth`: the estimate per unit of the torque constant used
    (dataset.toml's) against the truth per unit of the stroke's true Ke, so that a door's
    Kt differing from the nominal one does not count as an estimation error.
    """
    kt = torque_constant(ds)
    with open(os.path.join(ds, "truth.csv"), newline="") as f:
        truth = {(r["operation_id"], r["direction"]): r for r in csv.DictReader(f)}
    out = []
    with open(os.path.join(ds, "manifest.csv"), newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        tr = truth.get((r["operation_id"], r["direction"]))
        if tr is None:
            continue
        a = np.loadtxt(os.path.join(ds, r["file"]), delimiter=",", skiprows=1, ndmin=2)
        t, i, theta = a[:, 0], a[:, 1], a[:, 3]
        ts = lif_numpy.uniform_period(t)
        L = max(1, int(np.floor(SPAN_S / ts + 0.5)))
        rec = {"operation_id": r["operation_id"], "direction": r["direction"], "sample_period_s": ts}
        try:
            est = lif_numpy.estimate_ls_fast(t, i, theta, L, kt, THRESHOLD, SPEED_SPAN_S, END_ZONE)
            for name, e in zip(("J", "alpha", "beta"), est):  # of p/Kt, as doorwatch estimate --truth
                rec["err_" + name] = (e / kt) / (float(tr[name]) / float(tr["Ke"])) - 1.0
        except (ValueError, np.linalg.LinAlgError) as exc:
            rec["error"] = str(exc)
        out.append(rec)
    return out


def median_abs(errors: list[dict]) -> dict:
    """Median |relative error| (fraction) of J, alpha, beta over the strokes estimated."""
    ok = [e for e in errors if "error" not in e and all(np.isfinite(e["err_" + k]) for k in ("J", "alpha", "beta"))]
    return {k: float(np.median([abs(e["err_" + k]) for e in ok])) if ok else float("nan")
            for k in ("J", "alpha", "beta")} | {"strokes": len(ok), "failed": len(errors) - len(ok)}


def main(argv) -> int:
    if not argv:
        print(__doc__.strip().splitlines()[-1].strip(), file=sys.stderr)
        return 2
    errs = [e for ds in argv for e in stroke_errors(ds)]
    m = median_abs(errs)
    print(f"plain LIF + LS, span {SPAN_S} s: {m['strokes']} strokes ({m['failed']} failed); median |error| "
          f"J {100 * m['J']:.2f} %, alpha {100 * m['alpha']:.2f} %, beta {100 * m['beta']:.2f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
