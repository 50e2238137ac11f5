"""Golden values of doorwatch's onset-averaged prognosis (crates/doorwatch/src/door/trend.rs,
`prognosis_over_onsets`), computed independently: explicit hinge regressors per onset,
numpy least squares, scipy's normal distribution, quantiles by scipy.optimize.brentq.

    python tools/prognosis/golden.py > crates/doorwatch/tests/fixtures/prognosis/golden.txt
"""
import numpy as np
from scipy.optimize import brentq
from scipy.stats import norm


def mixture(y, sigma, limit):
    """Per onset k with >= 3 rising points: (weight, slope, slope se, g_last)."""
    n = len(y)
    i = np.arange(n, dtype=float)
    fits = []
    for k in range(n - 3):
        g = np.maximum(0.0, i - k)
        b = np.linalg.lstsq(g[:, None], y, rcond=None)[0][0]
        rss = float(((y - b * g) ** 2).sum())
        fits.append((rss, b, float((g * g).sum()), g[-1]))
    rss = np.array([f[0] for f in fits])
    s = max(sigma, np.sqrt(rss.min() / (n - 2)))
    w = np.exp(-(rss - rss.min()) / (2 * s * s))
    keep = w > 1e-12
    w = w[keep] / w[keep].sum()
    b = np.array([f[1] for f in fits])[keep]
    se = s / np.sqrt(np.array([f[2] for f in fits])[keep])
    g = np.array([f[3] for f in fits])[keep]
    return w, b, se, g


def prognosis(y, sigma, limit, c):
    w, b, se, g = mixture(np.asarray(y, dtype=float), sigma, limit)
    cdf = lambda x: float((w * norm.cdf((b - limit / (x + g)) / se)).sum())
    rising = float((w * norm.cdf(b / se)).sum())
    if rising < 0.5 + c / 2:
        return None  # not rising at confidence c: no prognosis

    def q(p):
        if rising < p:
            return float("inf")
        if cdf(0.0) >= p:
            return 0.0
        return brentq(lambda x: cdf(x) - p, 0.0, 1e9, xtol=1e-10, rtol=1e-14)

    return q(0.5), q(0.5 - c / 2), q(0.5 + c / 2)


if __name__ == "__main__":
    i = np.arange(40, dtype=float)
    y = 0.03 * np.maximum(0.0, i - 30.0) + 0.03 * np.sin(1.7 * i)
    med, lo, hi = prognosis(y, 0.03, 1.0, 0.9)
    print("# ops_to_limit ops_lo ops_hi (tools/prognosis/golden.py)")
    print(f"{med:.12g} {lo:.12g} {hi:.12g}")
