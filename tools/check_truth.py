#!/usr/bin/env python3
"""Independent check that a dataset's strokes are physically consistent with truth.csv.

Not doorwatch's code: numpy/scipy only. For every stroke of a dataset folder:

1. orient it by its measured net motion, s = sign(theta_end - theta_start), and work
   with s*theta and s*i (DEVELOPERS.md "Sign of motion");
2. differentiate the encoder angle with a Savitzky-Golay filter (scipy.signal.savgol_filter,
   window --window-s seconds (41 ms: shorter windows let the encoder quantization noise
   in theta'' bias J low), polynomial order --polyorder), and smooth the current with
   the same window so that both sides of the model see the same filter;
3. keep the moving part: samples whose speed exceeds --speed-fraction of the stroke's
   peak speed (this drops the standstill, the breakaway, the slow final creep and the
   end stop);
4. fit  Ke*i = J*theta'' + alpha*theta' + beta  by least squares (numpy.linalg.lstsq),
   with Ke from truth.csv, and compare J, alpha, beta with truth.csv;
5. also fit the armature equation  v = Ra*i + La*di/dt + Ke_emf*theta'  (information:
   the simulator's Ra, La and back-EMF constant).

Prints a table, or JSON with --json. With --max-err J=0.03,alpha=0.15,beta=0.01 the exit
status is 1 when the median absolute relative error of a parameter exceeds its bound.

Usage: check_truth.py DATASET_DIR [--window-s 0.041 | --window N] [--polyorder 3] [--speed-fraction 0.2]
                      [--label normal] [--json] [--max-err ...]
"""

import argparse
import csv
import json
import math
import os
import sys

import numpy as np
from scipy.signal import savgol_filter


def read_csv_dicts(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def load_stroke(path):
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if data.shape[1] != 4:
        raise ValueError(f"{path}: expected 4 columns, found {data.shape[1]}")
    return data[:, 0], data[:, 1], data[:, 2], data[:, 3]


def fit_stroke(t, cur, volt, ang, ke, window, polyorder, speed_fraction):
    n = len(t)
    if n < window + 2:
        raise ValueError(f"stroke has {n} samples, fewer than the window {window}")
    dt = (t[-1] - t[0]) / (n - 1)
    s = 1.0 if ang[-1] >= ang[0] else -1.0
    th = s * ang
    i = s * cur
    v = s * volt
    w = savgol_filter(th, window, polyorder, deriv=1, delta=dt)
    a = savgol_filter(th, window, polyorder, deriv=2, delta=dt)
    i_f = savgol_filter(i, window, polyorder, deriv=0)
    di = savgol_filter(i, window, polyorder, deriv=1, delta=dt)
    v_f = savgol_filter(v, window, polyorder, deriv=0)
    half = window // 2
    mask = np.zeros(n, dtype=bool)
    mask[half : n - half] = True
    mask &= w > speed_fraction * np.max(w[half : n - half])
    m = int(mask.sum())
    if m < 10:
        raise ValueError("fewer than 10 moving samples")
    A = np.column_stack([a[mask], w[mask], np.ones(m)])
    b = ke * i_f[mask]
    (J, alpha, beta), *_ = np.linalg.lstsq(A, b, rcond=None)
    cond = float(np.linalg.cond(A / np.linalg.norm(A, axis=0)))
    resid = b - A @ np.array([J, alpha, beta])
    E = np.column_stack([i_f[mask], di[mask], w[mask]])
    (ra, la, ke_emf), *_ = np.linalg.lstsq(E, v_f[mask], rcond=None)
    return {
        "J": float(J),
        "alpha": float(alpha),
        "beta": float(beta),
        "moving_samples": m,
        "cond": cond,
        "resid_rms_nm": float(np.sqrt(np.mean(resid**2))),
        "Ra": float(ra),
        "La": float(la),
        "Ke_emf": float(ke_emf),
        "sample_period_s": float(dt),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("--window", type=int, default=None, help="Savitzky-Golay window, samples (odd); default from --window-s")
    ap.add_argument("--window-s", type=float, default=0.041, help="Savitzky-Golay window, seconds (default 0.041)")
    ap.add_argument("--polyorder", type=int, default=3)
    ap.add_argument("--speed-fraction", type=float, default=0.2)
    ap.add_argument("--label", default=None, help="only operations with this label")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--max-err", default=None, help="e.g. J=0.03,alpha=0.15,beta=0.01")
    args = ap.parse_args(argv)
    if args.window is not None and (args.window % 2 == 0 or args.window <= args.polyorder):
        ap.error("--window must be odd and larger than --polyorder")

    root = args.dataset
    manifest = read_csv_dicts(os.path.join(root, "manifest.csv"))
    truth = {}
    for r in read_csv_dicts(os.path.join(root, "truth.csv")):
        truth[(r["operation_id"], r["direction"])] = {k: float(r[k]) for k in ("J", "alpha", "beta", "Ke")}
    results = []
    for row in manifest:
        if args.label is not None and row["label"] != args.label:
            continue
        key = (row["operation_id"], row["direction"])
        if key not in truth:
            raise SystemExit(f"truth.csv has no row for operation {key[0]} {key[1]}")
        tr = truth[key]
        t, cur, volt, ang = load_stroke(os.path.join(root, row["file"]))
        window = args.window
        if window is None:
            dt = (t[-1] - t[0]) / (len(t) - 1)
            window = max(args.polyorder + 2, int(round(args.window_s / dt)) | 1)
        fit = fit_stroke(t, cur, volt, ang, tr["Ke"], window, args.polyorder, args.speed_fraction)
        fit["window"] = window
        rel = {p: (fit[p] - tr[p]) / tr[p] for p in ("J", "alpha", "beta")}
        results.append(
            {
                "operation_id": row["operation_id"],
                "direction": row["direction"],
                "profile_s": float(row["profile_s"]),
                "label": row["label"],
                "truth": tr,
                "fit": fit,
                "rel_err": rel,
            }
        )
    if not results:
        raise SystemExit("no strokes selected")
    summary = {}
    for p in ("J", "alpha", "beta"):
        e = np.abs(np.array([r["rel_err"][p] for r in results]))
        summary[p] = {
            "median_abs_rel_err": float(np.median(e)),
            "p90_abs_rel_err": float(np.percentile(e, 90)),
            "max_abs_rel_err": float(np.max(e)),
            "mean_rel_err": float(np.mean([r["rel_err"][p] for r in results])),
        }
    for p in ("Ra", "La", "Ke_emf"):
        x = np.array([r["fit"][p] for r in results])
        summary[p] = {"median": float(np.median(x)), "min": float(np.min(x)), "max": float(np.max(x))}
    windows = sorted({r["fit"]["window"] for r in results})
    out = {"strokes": len(results), "window": windows, "polyorder": args.polyorder, "summary": summary, "results": results}
    failed = []
    if args.max_err:
        for part in args.max_err.split(","):
            name, bound = part.split("=")
            name = name.strip()
            if summary[name]["median_abs_rel_err"] > float(bound):
                failed.append(f"{name}: median |rel err| {summary[name]['median_abs_rel_err']:.4g} > {bound}")
    out["failed"] = failed
    if args.json:
        json.dump(out, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(f"{len(results)} strokes, Savitzky-Golay window {windows} samples, order {args.polyorder}")
        print(f"{'param':8} {'median|err|':>12} {'p90|err|':>10} {'max|err|':>10} {'mean err':>10}")
        for p in ("J", "alpha", "beta"):
            s = summary[p]
            print(
                f"{p:8} {s['median_abs_rel_err']:12.4%} {s['p90_abs_rel_err']:10.4%} "
                f"{s['max_abs_rel_err']:10.4%} {s['mean_rel_err']:10.4%}"
            )
        for p in ("Ra", "La", "Ke_emf"):
            s = summary[p]
            print(f"{p:8} median {s['median']:.5g} (min {s['min']:.5g}, max {s['max']:.5g})")
        for f in failed:
            print("FAILED", f)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
