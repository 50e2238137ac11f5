"""Times the NumPy implementation of the LIF estimation (`lif_numpy.estimate_ls_fast`: whole
window, LIF, column-scaled least squares — the same work as `doorwatch`'s default estimate)
on one stroke CSV and prints the median time per stroke in microseconds: wall clock
(`numpy_us`) and on-CPU time of the thread (`numpy_cpu_us`, `time.thread_time`, not
inflated by waiting for a core on a shared machine).

    OPENBLAS_NUM_THREADS=1 python bench/estimate/time_numpy.py STROKE.csv [KT]
"""

import os
import sys
import time
import timeit

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lif_numpy as lf  # noqa: E402


def main():
    path = sys.argv[1]
    kt = float(sys.argv[2]) if len(sys.argv) > 2 else 1.0
    d = np.loadtxt(path, delimiter=",", skiprows=1)
    t, i, th = d[:, 0], d[:, 1], d[:, 3]
    ts = lf.uniform_period(t)
    L = max(2, int(np.floor(0.03 / ts + 0.5)))
    J, a, b = lf.estimate_ls_fast(t, i, th, L, kt)
    n = 200
    runs = timeit.repeat(lambda: lf.estimate_ls_fast(t, i, th, L, kt), number=n, repeat=7)
    per = np.median(np.array(runs) / n) * 1e6
    cpu = []
    for _ in range(7):
        c0 = time.thread_time()
        for _ in range(n):
            lf.estimate_ls_fast(t, i, th, L, kt)
        cpu.append((time.thread_time() - c0) / n)
    print(f"numpy: {len(t)} samples, L = {L}: J {J:.5e} alpha {a:.5e} beta {b:.5f}")
    print(f"numpy_us {per:.1f}")
    print(f"numpy_cpu_us {np.median(cpu) * 1e6:.1f}")


if __name__ == "__main__":
    main()
