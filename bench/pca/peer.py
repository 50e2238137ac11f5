#!/usr/bin/env python3
"""Peer benchmark for `doorwatch` PCA scoring: scikit-learn PCA + numpy computing the same
statistics (SPE, T², φ and the fault flag of rule spe-or-t2) for 1e6 observations of 6
variables, on one core (run with OPENBLAS_NUM_THREADS=1; bench/pca/run.sh does).

Writes train.f64 / test.f64 (little-endian float64, row-major) into --dir so that the
criterion benchmark (crates/doorwatch/benches/detect.rs) scores the very same numbers,
and prints a JSON line of timings (seconds, over --repeat runs): best and median wall
clock, best and median on-CPU time of the (single) computing thread.
"""
import argparse
import json
import os
import time

import numpy as np
from scipy import stats
from sklearn.decomposition import PCA


def generate(rng, n):
    W = np.array([[1.0, 0.8, 0.3, 0.9, 0.7, 0.2], [0.1, -0.5, 0.9, 0.2, -0.4, 1.0]])
    f = rng.standard_normal((n, 2))
    return f @ W + 0.35 * rng.standard_normal((n, 6))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", required=True)
    ap.add_argument("--rows", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    X = generate(rng, 500)
    T = generate(rng, args.rows)
    os.makedirs(args.dir, exist_ok=True)
    X.astype("<f8").tofile(os.path.join(args.dir, "train.f64"))
    T.astype("<f8").tofile(os.path.join(args.dir, "test.f64"))

    # Fit (not timed): sample std, correlation-matrix PCA, l = 2, limits at 0.99.
    n, m, l, alpha = X.shape[0], X.shape[1], 2, 0.99
    mean, std = X.mean(0), X.std(0, ddof=1)
    pca = PCA(n_components=l, svd_solver="full").fit((X - mean) / std)
    lam_all = np.linalg.eigvalsh(np.corrcoef(X, rowvar=False))[::-1]
    lam = pca.explained_variance_  # divisor N-1, = lam_all[:l]
    res = lam_all[l:]
    t1, t2, t3 = (np.sum(res**i) for i in (1, 2, 3))
    h0 = 1 - 2 * t1 * t3 / (3 * t2**2)
    c = stats.norm.ppf(alpha)
    delta2 = t1 * (c * np.sqrt(2 * t2) * h0 / t1 + 1 + t2 * h0 * (h0 - 1) / t1**2) ** (1 / h0)
    tau2 = l * (n**2 - 1) / (n * (n - l)) * stats.f.ppf(alpha, l, n - l)

    def sklearn_stats(T):
        Z = (T - mean) / std
        S = pca.transform(Z)  # (Z - pca.mean_) @ P; pca.mean_ ~ 0
        t2s = np.sum(S**2 / lam, axis=1)
        E = Z - pca.inverse_transform(S)
        spe = np.sum(E**2, axis=1)
        phi = spe / delta2 + t2s / tau2
        return spe, t2s, phi, (spe > delta2) | (t2s > tau2)

    P = pca.components_.T

    def numpy_stats(T):
        Z = (T - mean) / std
        S = Z @ P
        t2s = np.einsum("ij,ij->i", S, S / lam)
        E = Z - S @ P.T
        spe = np.einsum("ij,ij->i", E, E)
        phi = spe / delta2 + t2s / tau2
        return spe, t2s, phi, (spe > delta2) | (t2s > tau2)

    def best(fn):
        wall, cpu = [], []
        for _ in range(args.repeat):
            t0, c0 = time.perf_counter(), time.thread_time()
            out = fn(T)
            wall.append(time.perf_counter() - t0)
            cpu.append(time.thread_time() - c0)
        return min(wall), min(cpu), float(np.median(wall)), float(np.median(cpu)), out

    t_sk, c_sk, mt_sk, mc_sk, a = best(sklearn_stats)
    t_np, c_np, mt_np, mc_np, b = best(numpy_stats)
    assert np.allclose(a[0], b[0], rtol=1e-9, atol=1e-12) and np.allclose(a[1], b[1], rtol=1e-9)
    print(
        json.dumps(
            dict(
                rows=args.rows,
                sklearn_s=t_sk,
                numpy_s=t_np,
                sklearn_cpu_s=c_sk,
                numpy_cpu_s=c_np,
                sklearn_median_s=mt_sk,
                numpy_median_s=mt_np,
                sklearn_median_cpu_s=mc_sk,
                numpy_median_cpu_s=mc_np,
                faults=int(a[3].sum()),
                openblas_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
            )
        )
    )


if __name__ == "__main__":
    main()
