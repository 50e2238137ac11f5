"""NumPy implementation of doorwatch's LIF estimation (the same filter, window and solvers as
`doorwatch::estimate`), written from the maths rather than from the Rust code. It serves as
the independent check of the Rust numerics (`crates/doorwatch/tests/fixtures/estimate/
make_golden.py`) and as the NumPy side of the speed comparison (`bench/estimate/run.sh`).

The filter (paper eq. 6, see `crates/doorwatch/src/signal/lif.rs`), window L samples,
trapezoidal rule, sample period Ts:

    Γ2 θ(k) = θ_k − 2 θ_{k−L} + θ_{k−2L}
    Γ1 θ(k) = S u(k),  u_j = θ_j − θ_{j−L}
    Γ0 i(k) = S(S i)(k)
    S x(k)  = Ts (x_{k−L}/2 + x_{k−L+1} + … + x_{k−1} + x_k/2)

computed here with cumulative sums (vectorised). Oriented by s = sign(θ_end − θ_start), the
regression Γ2 θ̃ = b1 Γ0 ĩ − a1 Γ1 θ̃ + c·1 is solved on column-scaled regressors;
J = Kt/b1, α = Kt a1/b1, β = −Kt c/(T² b1), T = L Ts.
"""

import numpy as np


def window_sum(x, L, ts):
    """Trapezoidal window integral S x(k), for k = L .. len(x)-1."""
    c = np.concatenate(([0.0], np.cumsum(x)))
    full = c[L + 1:] - c[:-L - 1]  # sum_{j=k-L}^{k} x_j
    return ts * (full - 0.5 * (x[L:] + x[:-L]))


def lif_rows(theta, current, L, ts):
    """Rows k = 2L .. n-1 of one segment: (Γ2 θ, Γ1 θ, Γ0 i)."""
    g2 = theta[2 * L:] - 2.0 * theta[L:-L] + theta[:-2 * L]
    g1 = window_sum(theta[L:] - theta[:-L], L, ts)
    g0 = window_sum(window_sum(current, L, ts), L, ts)
    return g2, g1, g0


def uniform_period(time):
    return (time[-1] - time[0]) / (len(time) - 1)


def motion_segments(theta, s, ts, threshold=0.1, span_s=0.01, end_zone=0.01):
    """The `whole` window: runs where the centred-difference speed exceeds threshold × peak
    and the oriented angle lies end_zone × range away from both ends of its range, each
    shrunk by the half-span m at both ends. Half-open (start, end) sample ranges.
    (The Rust version locates the runs on a grid of m samples and refines them to the
    sample, so it ignores dips shorter than m samples; identical when there are none.)"""
    n = len(theta)
    m = max(1, int(np.floor(span_s / ts / 2.0 + 0.5)))
    d = s * (theta[2 * m:] - theta[:-2 * m])  # speed × 2m Ts at k = m .. n-m-1
    peak = d.max()
    if not peak > 0:
        return [], 0.0
    p = s * theta
    lo = p.min() + end_zone * (p.max() - p.min())
    hi = p.max() - end_zone * (p.max() - p.min())
    pk = p[m:n - m]
    moving = (d > threshold * peak) & (pk >= lo) & (pk <= hi)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], moving.astype(np.int8), [0]))))
    segs = []
    for a, b in zip(edges[::2] + m, edges[1::2] + m):
        if b > a + 2 * m:
            segs.append((int(a + m), int(b - m)))
    return segs, peak / (2 * m * ts)


def smooth_angle(theta, h):
    """Centred moving average over 2h+1 samples, shrinking symmetric windows at the ends."""
    n = len(theta)
    x = theta - theta[0]
    c = np.concatenate(([0.0], np.cumsum(x)))
    k = np.arange(n)
    w = np.minimum(np.minimum(k, n - 1 - k), h)
    return (c[k + w + 1] - c[k - w]) / (2 * w + 1)


def regression(time, current, angle, L, segments, solver="ls", iv_smoothing=1.0):
    """Rows of the oriented regression over `segments`: phi (n×3), y, z (n×3 or None).
    The IV instruments come from the angle smoothed over 2h+1 samples, h = round(iv_smoothing·L/2)."""
    ts = uniform_period(time)
    s = np.sign(angle[-1] - angle[0])
    h = max(1, int(np.floor(iv_smoothing * L / 2.0 + 0.5)))
    ref = smooth_angle(angle, h) if solver == "iv" else None
    phi, y, z = [], [], []
    for a, b in segments:
        if b - a <= 2 * L:
            continue
        g2, g1, g0 = lif_rows(angle[a:b], current[a:b], L, ts)
        phi.append(np.column_stack((s * g0, -s * g1, np.ones_like(g0))))
        y.append(s * g2)
        if ref is not None:
            h2, h1, _ = lif_rows(ref[a:b], current[a:b], L, ts)
            z.append(np.column_stack((s * h2, -s * h1, np.ones_like(h2))))
    phi, y = np.concatenate(phi), np.concatenate(y)
    return phi, y, (np.concatenate(z) if ref is not None else None)


def estimate(time, current, angle, L, kt=1.0, segments=None, solver="ls", iv_smoothing=1.0):
    """J, α, β and the diagnostics (as doorwatch defines them) of one stroke."""
    n = len(time)
    ts = uniform_period(time)
    if segments is None:
        segments = [(0, n)]
    phi, y, z = regression(time, current, angle, L, segments, solver, iv_smoothing)
    d = 1.0 / np.sqrt((phi * phi).sum(axis=0))
    ns = (phi * d).T @ (phi * d)
    ev = np.linalg.eigvalsh(ns)
    cond = ev.max() / ev.min()
    if solver == "iv":
        dz = 1.0 / np.sqrt((z * z).sum(axis=0))
        a_mat = z.T @ phi
        x = d * np.linalg.solve((z * dz).T @ (phi * d), (z * dz).T @ y)
        zz = z
    else:
        x = d * np.linalg.lstsq(phi * d, y, rcond=None)[0]
        a_mat = phi.T @ phi
        zz = phi
    e = y - phi @ x
    rss = e @ e
    tss = ((y - y.mean()) ** 2).sum()
    # block sandwich over blocks of 4L rows
    B = 4 * L
    g = np.array([(zz[k:k + B] * e[k:k + B, None]).sum(axis=0) for k in range(0, len(y), B)])
    G = len(g)
    ai = np.linalg.inv(a_mat)
    cov = ai @ (g.T @ g) @ ai.T * (G / (G - 1.0))
    b1, a1, c = x
    t2 = (L * ts) ** 2
    grads = np.array([
        [-kt / b1**2, 0.0, 0.0],
        [-kt * a1 / b1**2, kt / b1, 0.0],
        [kt * c / (t2 * b1**2), 0.0, -kt / (t2 * b1)],
    ])
    se = np.sqrt(np.einsum("ij,jk,ik->i", grads, cov, grads))
    return {
        "J": kt / b1, "alpha": kt * a1 / b1, "beta": -kt * c / (t2 * b1),
        "rows": len(y), "residual_rms": np.sqrt(rss / len(y)), "r2": 1.0 - rss / tss,
        "condition": cond, "se_j": se[0], "se_alpha": se[1], "se_beta": se[2],
    }


def estimate_ls_fast(time, current, angle, L, kt=1.0, threshold=0.1, span_s=0.01, end_zone=0.01):
    """The timed path: whole window + LIF + scaled least squares (what `run.sh` times)."""
    ts = uniform_period(time)
    s = np.sign(angle[-1] - angle[0])
    segs, _ = motion_segments(angle, s, ts, threshold, span_s, end_zone)
    phi, y, _ = regression(time, current, angle, L, segs)
    d = 1.0 / np.sqrt((phi * phi).sum(axis=0))
    b1, a1, c = d * np.linalg.lstsq(phi * d, y, rcond=None)[0]
    return kt / b1, kt * a1 / b1, -kt * c / ((L * ts) ** 2 * b1)
