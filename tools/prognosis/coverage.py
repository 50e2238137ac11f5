"""How well a prognosis made at the first alarm predicts the crossing that follows, on
simulated linear degradations of a health index (noise sigma, onset at operation 30,
first alarm = first point over a detection threshold, limit 1): the onset-averaged
prognosis of doorwatch (golden.py's independent implementation) against the best-onset
straight extrapolation it replaced. Prints, per slope: the median of predicted/actual,
the share within +-25 %, and the share of 90 % intervals that cover the actual crossing.

    python tools/prognosis/coverage.py            # the figures in door/trend.rs
"""
import numpy as np
from scipy.stats import norm

from golden import prognosis as averaged


def best_onset(y, sigma, limit, c=0.9):
    n = len(y)
    i = np.arange(n, dtype=float)
    best = None
    for k in range(n - 3):
        g = np.maximum(0.0, i - k)
        sgg = (g * g).sum()
        b = (g @ y) / sgg
        rss = ((y - b * g) ** 2).sum()
        if best is None or rss < best[0]:
            best = (rss, b, sgg, g[-1])
    rss, b, sgg, gl = best
    if b <= 0:
        return np.inf, 0.0, np.inf
    se = max(sigma, np.sqrt(rss / (n - 2))) / np.sqrt(sgg)
    z = norm.ppf(0.5 + c / 2)
    gap = limit - b * gl
    return gap / b, gap / (b + z * se), (gap / (b - z * se) if b - z * se > 0 else np.inf)


def run(rng, b, sigma=0.035, onset=30, thr=0.15, window=60, after=0, trials=300):
    out = {"best onset": [], "averaged": []}
    for _ in range(trials):
        i = np.arange(200)
        y = b * np.maximum(0, i - onset) + rng.normal(0, sigma, 200)
        first = next(j for j in range(20, 200) if y[j] > thr) + after
        actual = onset + 1.0 / b - first
        w = y[max(0, first - window + 1): first + 1]
        for name, f in (("best onset", best_onset), ("averaged", averaged)):
            r = f(w, sigma, 1.0, 0.9)
            p, lo, hi = r if r is not None else (np.inf, 0.0, np.inf)
            out[name].append((p / actual, lo <= actual <= hi))
    for name, v in out.items():
        v = np.array(v, dtype=float)
        print(f"slope {b:<6} +{after:<2} ops  {name:<10}  median ratio {np.median(v[:, 0]):.2f}"
              f"  within 25 % {np.mean(abs(v[:, 0] - 1) <= 0.25):.2f}  90 % interval covers {v[:, 1].mean():.2f}")


if __name__ == "__main__":
    rng = np.random.default_rng(2)
    for b in (0.016, 0.032, 0.064):
        run(rng, b)
    run(rng, 0.032, after=10)
