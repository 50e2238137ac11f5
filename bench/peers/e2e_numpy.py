#!/usr/bin/env python3
"""End to end from CSV, the NumPy way: for every operation of a dataset folder read both
stroke CSVs and estimate J, α, β of each (the estimation stage alone: orientation, motion
window, linear integral filter, least squares), with the estimator of
bench/pipeline/numpy_estimate.py (reused as is). Two readers a NumPy user would reach
for: `np.loadtxt` and `pandas.read_csv` (C parser, much faster).

Prints one JSON line per reader: the median over --repeat runs of the on-CPU time of the
process (`time.process_time`, all threads: pandas 3 parses in a worker thread, which the
calling thread's `time.thread_time`, used here before, left out) and of the wall time for
the whole folder, per operation.

    OPENBLAS_NUM_THREADS=1 python e2e_numpy.py DATASET --kt 0.2024 [--repeat 3]
"""
import argparse
import csv
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "pipeline"))
from numpy_estimate import estimate  # noqa: E402


def read_loadtxt(path):
    return np.loadtxt(path, delimiter=",", skiprows=1)


def read_pandas(path):
    import pandas as pd

    return pd.read_csv(path, engine="c", dtype=np.float64).to_numpy()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--kt", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--readers", default="loadtxt,pandas")
    a = ap.parse_args()
    with open(os.path.join(a.dataset, "manifest.csv")) as f:
        rows = list(csv.DictReader(f))
    ops = len({r["operation_id"] for r in rows})
    for name in a.readers.split(","):
        read = {"loadtxt": read_loadtxt, "pandas": read_pandas}[name]
        read(os.path.join(a.dataset, rows[0]["file"]))  # import / warm up
        walls, cpus, j = [], [], []
        for _ in range(a.repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            j = []
            for r in rows:
                d = read(os.path.join(a.dataset, r["file"]))
                j.append(estimate(d[:, 0], d[:, 1], d[:, 3], a.kt)[0])
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        print(json.dumps(dict(reader=name, operations=ops, strokes=len(rows),
                              cpu_us_per_op=1e6 * float(np.median(cpus)) / ops,
                              wall_us_per_op=1e6 * float(np.median(walls)) / ops,
                              median_J=float(np.median(j)))))


if __name__ == "__main__":
    main()
