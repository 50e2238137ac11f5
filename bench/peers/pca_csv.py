#!/usr/bin/env python3
"""PCA monitoring from CSV files, the way a scikit-learn user would write it: read the
training and test tables with pandas (C parser), fit (sample std, correlation-matrix PCA,
l = 2, limits at 0.99: Jackson–Mudholkar δ², F-distribution τ²), score the test rows
(SPE, T², φ, fault flag of rule spe-or-t2) and write the rows flagged as faults as CSV
(pandas.to_csv): the work of `doorwatch pca fit` + `doorwatch pca score --format csv
--faults-only` (which also writes every contribution of those rows).

Prints one JSON line: the best and the median over --repeat runs of the wall time of
read + score + write (`time.perf_counter`; fit excluded, as doorwatch's fit is a separate
command), the median on-CPU time of the process (`time.process_time`, all threads) and
of the read alone, and the fault count. Compare wall time with wall time: pandas 3
parses the CSV in a worker thread and doorwatch on all cores, so neither the calling
thread's time (`time.thread_time`, which left out almost all of the read) nor the
process's CPU time (which counts every thread's work, not how long the job took) says
how long a user waits.

    OPENBLAS_NUM_THREADS=1 python pca_csv.py TRAIN.csv TEST.csv OUT.csv [--repeat 5]
"""
import argparse
import json
import time

import numpy as np
import pandas as pd
from scipy import stats
from sklearn.decomposition import PCA


def fit(X, l=2, alpha=0.99):
    n = X.shape[0]
    mean, std = X.mean(0), X.std(0, ddof=1)
    pca = PCA(n_components=l, svd_solver="full").fit((X - mean) / std)
    lam_all = np.linalg.eigvalsh(np.corrcoef(X, rowvar=False))[::-1]
    res = lam_all[l:]
    t1, t2, t3 = (np.sum(res**i) for i in (1, 2, 3))
    h0 = 1 - 2 * t1 * t3 / (3 * t2**2)
    c = stats.norm.ppf(alpha)
    delta2 = t1 * (c * np.sqrt(2 * t2) * h0 / t1 + 1 + t2 * h0 * (h0 - 1) / t1**2) ** (1 / h0)
    tau2 = l * (n**2 - 1) / (n * (n - l)) * stats.f.ppf(alpha, l, n - l)
    return mean, std, pca, delta2, tau2


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("train")
    ap.add_argument("test")
    ap.add_argument("out")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    X = pd.read_csv(a.train).to_numpy()
    mean, std, pca, delta2, tau2 = fit(X)
    lam = pca.explained_variance_
    walls, cpus, reads = [], [], []
    faults = 0
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        T = pd.read_csv(a.test, engine="c", dtype=np.float64).to_numpy()
        reads.append(time.process_time() - c0)
        Z = (T - mean) / std
        S = pca.transform(Z)
        t2s = np.sum(S**2 / lam, axis=1)
        E = Z - pca.inverse_transform(S)
        spe = np.sum(E**2, axis=1)
        phi = spe / delta2 + t2s / tau2
        fault = (spe > delta2) | (t2s > tau2)
        k = np.flatnonzero(fault)
        pd.DataFrame({"row": k + 1, "spe": spe[k], "t2": t2s[k], "phi": phi[k]}).to_csv(
            a.out, index=False)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        faults = int(fault.sum())
    print(json.dumps(dict(rows=int(T.shape[0]), wall_best_s=float(np.min(walls)),
                          wall_s=float(np.median(walls)),
                          cpu_s=float(np.median(cpus)), read_cpu_s=float(np.median(reads)),
                          faults=faults)))


if __name__ == "__main__":
    main()
