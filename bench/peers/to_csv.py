#!/usr/bin/env python3
"""Writes DIR/train.csv and DIR/test.csv (header J_c,…,beta_o; %.10g) from the binary
tables DIR/train.f64 and DIR/test.f64 that bench/pca/peer.py made, so that both sides of
the from-CSV PCA comparison read the same text.

    python to_csv.py DIR
"""
import sys

import numpy as np
import pandas as pd

NAMES = ["J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o"]
d = sys.argv[1]
for f in ["train", "test"]:
    x = np.fromfile(f"{d}/{f}.f64", dtype="<f8").reshape(-1, 6)
    pd.DataFrame(x, columns=NAMES).to_csv(f"{d}/{f}.csv", index=False, float_format="%.10g")
