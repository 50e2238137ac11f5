#!/usr/bin/env python3
"""The estimation stage of doorwatch written the way a NumPy user would: for every
operation of a dataset folder, read both stroke CSVs (np.loadtxt), orient each stroke by
its net motion, keep the moving part (centred-difference speed above 10 % of its peak,
1 % of the travel away from both ends), apply the linear integral filter (trapezoidal
window sums via np.cumsum, window L = round(0.03 s / Ts)) and solve
Γ2θ = b1 Γ0i − a1 Γ1θ + b2 T² by np.linalg.lstsq; J = Kt/b1, α = a1 J, β = −b2 J.

It times the whole loop (reading included) and prints operations, seconds and µs per
operation; with truth.csv it also prints the median |relative error| of J, α, β so that
one can see it is a working estimator, not a stub.

  python3 numpy_estimate.py DATASET [--kt 0.2024] [--repeat 3]
"""
import argparse, csv, os, sys, time
import numpy as np


def window_sum(x, L, ts):
    """S x(k) = Ts (x_{k−L}/2 + x_{k−L+1} + … + x_{k−1} + x_k/2) for k = L … n−1."""
    c = np.concatenate(([0.0], np.cumsum(x)))
    k = np.arange(L, len(x))
    return ts * ((c[k + 1] - c[k - L]) - 0.5 * (x[k] + x[k - L]))


def estimate(t, i, th, kt):
    ts = (t[-1] - t[0]) / (len(t) - 1)
    L = max(2, int(round(0.03 / ts)))
    s = np.sign(th[-1] - th[0])
    th, i = s * th, s * i
    m = max(1, int(round(0.01 / ts / 2)))
    v = np.zeros_like(th)
    v[m:-m] = (th[2 * m:] - th[:-2 * m]) / (2 * m * ts)
    travel = th.max() - th.min()
    ok = (v > 0.1 * v.max()) & (th > th.min() + 0.01 * travel) & (th < th.max() - 0.01 * travel)
    idx = np.flatnonzero(ok)
    a, b = idx[0], idx[-1] + 1
    th, i = th[a:b], i[a:b]
    g2 = th[2 * L:] - 2 * th[L:-L] + th[:-2 * L]
    u = th[L:] - th[:-L]
    g1 = window_sum(u, L, ts)
    g0 = window_sum(window_sum(i, L, ts), L, ts)
    T2 = (L * ts) ** 2
    A = np.column_stack([g0, -g1, np.full(len(g0), T2)])
    x, *_ = np.linalg.lstsq(A, g2, rcond=None)
    b1, a1, b2 = x
    J = kt / b1
    return J, a1 * J, -b2 * J


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset")
    ap.add_argument("--kt", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    with open(os.path.join(a.dataset, "manifest.csv")) as f:
        rows = list(csv.DictReader(f))
    ops = sorted({r["operation_id"] for r in rows})
    times, cpus, reads, est = [], [], [], {}
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        tr = 0.0
        for r in rows:
            t1 = time.perf_counter()
            d = np.loadtxt(os.path.join(a.dataset, r["file"]), delimiter=",", skiprows=1)
            tr += time.perf_counter() - t1
            est[(r["operation_id"], r["direction"])] = estimate(d[:, 0], d[:, 1], d[:, 3], a.kt)
        times.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
        reads.append(tr)
    k = int(np.argsort(times)[len(times) // 2])
    tmed, tread = times[k], reads[k]
    cmed = float(np.median(cpus))
    print(f"numpy: {len(ops)} operations ({len(rows)} strokes) in {tmed:.3f} s (median of "
          f"{a.repeat}), {1e6 * tmed / len(ops):.0f} µs per operation")
    print(f"numpy: CPU time (process_time, median of {a.repeat}) {cmed:.3f} s, "
          f"{1e6 * cmed / len(ops):.0f} µs CPU per operation")
    print(f"numpy: of which reading (np.loadtxt) {1e6 * tread / len(ops):.0f} µs and estimation "
          f"{1e6 * (tmed - tread) / len(ops):.0f} µs per operation")
    tp = os.path.join(a.dataset, "truth.csv")
    if os.path.exists(tp):
        err = {"J": [], "alpha": [], "beta": []}
        with open(tp) as f:
            for r in csv.DictReader(f):
                e = est.get((r["operation_id"], r["direction"]))
                if e is None:
                    continue
                ke = float(r["Ke"])
                for k, v in zip(("J", "alpha", "beta"), e):
                    err[k].append(abs(v / a.kt * ke / float(r[k]) - 1))
        print("numpy: median |relative error| vs truth.csv: " +
              ", ".join(f"{k} {100 * np.median(v):.2f} %" for k, v in err.items()))


if __name__ == "__main__":
    sys.exit(main())
