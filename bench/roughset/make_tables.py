#!/usr/bin/env python3
"""Writes the benchmark decision tables (tables/*.csv), shared by the Rust criterion
benchmark (crates/doorwatch/benches/identify.rs) and the Python peers (peers.py).

200 objects x 12 condition attributes, values 1..3, a decision in 3 classes that
depends on a few attributes plus noise; the `inconsistent_*` tables then copy 10 % of
the rows over others with a different decision. Standard library only; seeded.
"""
import os
import random

HERE = os.path.dirname(os.path.abspath(__file__))


def table(seed, n=200, m=12, inconsistent=False):
    rng = random.Random(seed)
    rows = [[rng.randint(1, 3) for _ in range(m)] for _ in range(n)]
    d = [(r[0] + 2 * r[1] + r[2] * r[3] + rng.randint(0, 1)) % 3 for r in rows]
    if inconsistent:
        for _ in range(n // 10):
            x, y = rng.randrange(n), rng.randrange(n)
            if x != y:
                rows[y] = list(rows[x])
                d[y] = (d[x] + 1) % 3
    return rows, d


def main():
    os.makedirs(os.path.join(HERE, "tables"), exist_ok=True)
    for name, seed, inc in [
        ("consistent_1", 1, False),
        ("consistent_2", 2, False),
        ("inconsistent_1", 3, True),
        ("inconsistent_2", 4, True),
    ]:
        rows, d = table(seed, inconsistent=inc)
        with open(os.path.join(HERE, "tables", name + ".csv"), "w") as f:
            f.write(",".join(f"a{k}" for k in range(12)) + ",d\n")
            for r, dd in zip(rows, d):
                f.write(",".join(map(str, r)) + f",{dd}\n")
        print("wrote", name)


if __name__ == "__main__":
    main()
