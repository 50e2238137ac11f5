#!/usr/bin/env python3
"""How the smoothing windows of `doorwatch features` affect class separability.

Simulates a dataset, computes the features for a grid of --speed-window x
--current-window, and prints leave-one-out nearest-centroid (L1) accuracy of the three
classes and of the two faults, for opening and closing strokes. This is the measurement
behind the defaults documented in crates/doorwatch/src/identify/features.rs.

  python3 bench/roughset/feature_windows.py [path/to/doorwatch]   (needs numpy)
"""
import csv
import io
import itertools
import os
import subprocess
import sys
import tempfile

import numpy as np

BIN = sys.argv[1] if len(sys.argv) > 1 else "target/release/doorwatch"


def loo(X, y):
    ok = 0
    for i in range(len(y)):
        m = np.ones(len(y), bool)
        m[i] = False
        cents = {c: X[m & (y == c)].mean(0) for c in set(y)}
        ok += min(cents, key=lambda c: np.abs(X[i] - cents[c]).sum()) == y[i]
    return ok / len(y)


with tempfile.TemporaryDirectory() as tmp:
    ds = os.path.join(tmp, "ds")
    subprocess.run([BIN, "simulate", "--out", ds, "-n", "120", "--profiles", "3", "--seed", "11",
                    "--severity", "0.3..0.7"], check=True, capture_output=True)
    print("speed_w cur_w  open:3cls  open:faults  close:3cls close:faults")
    for sw, cw in itertools.product([0.005, 0.01, 0.02, 0.05], [0.0, 0.005, 0.01, 0.02]):
        out = subprocess.run([BIN, "features", ds, "--speed-window", str(sw), "--current-window", str(cw)],
                             capture_output=True, text=True, check=True).stdout
        rows = list(csv.DictReader(io.StringIO(out)))
        res = []
        for d in ["open", "close"]:
            R = [r for r in rows if r["direction"] == d]
            X = np.array([[float(r[f"A{k}"]) for k in range(10)] for r in R])
            y = np.array([r["label"] for r in R])
            f = y != "normal"
            res += [loo(X, y), loo(X[f], y[f])]
        print(f"{sw:7} {cw:5}   " + "   ".join(f"{v:.3f}" for v in res))
