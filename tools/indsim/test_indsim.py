#!/usr/bin/env python3
"""Self-test of indsim: format, determinism, fault scaling, and an independent
least-squares check that truth.csv describes the recorded signals.

Run with the project's Python (numpy + scipy):

    .venv/bin/python tools/indsim/test_indsim.py        # or $DOORWATCH_PYTHON
    .venv/bin/python tools/indsim/test_indsim.py -v     # unittest options work

The least-squares check does not use indsim's code: it smooths and differentiates the
recorded angle with Savitzky-Golay filters (scipy), smooths the current with the same
filter, and solves Ke i = J theta'' + alpha theta' + beta d over the moving part of the
stroke (speed above 20 % of its peak, 4 %..96 % of the travel).
"""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
import tempfile
import tomllib
import unittest

try:
    import numpy as np
    from scipy.signal import savgol_filter
except ImportError as e:  # pragma: no cover
    sys.exit(
        f"test_indsim.py needs numpy and scipy ({e}); run it with the project's Python: "
        ".venv/bin/python tools/indsim/test_indsim.py (or $DOORWATCH_PYTHON)"
    )

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import indsim  # noqa: E402
from test_fleet import FleetTest, TempDirCase  # noqa: E402,F401  (FleetTest: indsim --fleet)
from test_physics import PhysicsTest  # noqa: E402,F401  (physics variants)

# The paper's Table 4, typed in again here (independently of indsim.py).
T4_NORMAL = {"J_c": 0.00643, "alpha_c": 0.0056, "beta_c": 1.272,
             "J_o": 0.00785, "alpha_o": 0.0038, "beta_o": 1.28}
T4_FAULT = {
    "roller": {"J_c": 0.00741, "alpha_c": 0.0080, "beta_c": 1.681,
               "J_o": 0.00771, "alpha_o": 0.0067, "beta_o": 1.63},
    "nut": {"J_c": 0.00844, "alpha_c": 0.0041, "beta_c": 1.370,
            "J_o": 0.00443, "alpha_o": 0.0039, "beta_o": 1.31},
}

# Least-squares tolerances on |estimate/truth - 1| (the largest error over the strokes
# checked; measured values are in README.md). Ideal sensors and no unmodelled effects:
# only the derivative filter's error remains. Default sensors, no unmodelled effects:
# noise and quantization. Default everything, healthy strokes: the unmodelled effects
# (breakaway, locking section, seals, track waviness) bias the fit, mostly J and alpha.
TOL_IDEAL = {"J": 0.002, "alpha": 0.004, "beta": 0.0006}
TOL_SENSORS = {"J": 0.008, "alpha": 0.03, "beta": 0.004}
TOL_DEFAULT = {"J": 0.05, "alpha": 0.12, "beta": 0.02}
# Documented fault signatures at severity 1 (README.md), N m at the motor shaft.
ROLLER_BUMP, ROLLER_PERIOD = 0.16, math.pi * 0.040  # bump every roller circumference
NUT_RIPPLE, NUT_PERIOD = 0.03, 0.05  # sinusoid once per spindle turn (one lead)
MOTOR_RIPPLE, MOTOR_PERIOD = 0.02, 0.05 / 1.5  # once per motor revolution (belt 1.5:1)
KAPPA = 2 * math.pi * 1.5 / 0.05  # motor rad per m of leaf travel (1.5:1 belt, 50 mm lead)


def run_indsim(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, os.path.join(HERE, "indsim.py"), *args],
        capture_output=True, text=True, check=False,
    )


def generate(out: str, *args: str) -> None:
    r = run_indsim("--out", out, "--quiet", *args)
    if r.returncode != 0:
        raise AssertionError(f"indsim failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")


def generate_all(jobs: list[tuple]) -> None:
    """Run several indsim generations side by side."""
    procs = [
        (out, subprocess.Popen(
            [sys.executable, os.path.join(HERE, "indsim.py"), "--out", out, "--quiet", *args],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        for out, *args in jobs
    ]
    failed = []
    for out, p in procs:
        so, se = p.communicate()
        if p.returncode != 0:
            failed.append(f"{out}: exit {p.returncode}\n{so}\n{se}")
    if failed:
        raise AssertionError("indsim failed:\n" + "\n".join(failed))


def read_csv(path: str) -> tuple[list[str], list[dict]]:
    with open(path, newline="") as f:
        header = f.readline().rstrip("\n")
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return header.split(","), rows


def load_stroke(path: str) -> np.ndarray:
    return np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)


def ls_fit(t, i, theta, d, ke, window_s=0.041):
    """Independent estimate of (J, alpha, beta) from one stroke (see module docstring).

    Returns the estimate, the mask of samples used, and the residual
    Ke i - (J theta'' + alpha theta' + beta d) with the estimated parameters.
    """
    h = t[1] - t[0]
    window = 2 * int(round(window_s / h / 2)) + 1
    w = savgol_filter(theta, window, 3, deriv=1, delta=h)
    acc = savgol_filter(theta, window, 3, deriv=2, delta=h)
    ism = savgol_filter(i, window, 3)
    travel = theta[-1] - theta[0]
    prog = (theta - theta[0]) / travel
    fwd = d * w
    sel = (fwd > 0.2 * fwd.max()) & (prog > 0.04) & (prog < 0.96)
    a = np.column_stack([acc[sel], w[sel], np.full(sel.sum(), d)])
    x, *_ = np.linalg.lstsq(a, ke * ism[sel], rcond=None)
    resid = ke * ism - (acc * x[0] + w * x[1] + d * x[2])
    return x, sel, resid


class Dataset:
    def __init__(self, path):
        self.path = path
        self.manifest_header, self.manifest = read_csv(os.path.join(path, "manifest.csv"))
        self.truth_header, truth = read_csv(os.path.join(path, "truth.csv"))
        self.answers_header, answers = read_csv(os.path.join(path, "answers.csv"))
        self.truth = {(r["operation_id"], r["direction"]): r for r in truth}
        self.answers = {r["operation_id"]: r for r in answers}
        with open(os.path.join(path, "dataset.toml"), "rb") as f:
            self.toml = tomllib.load(f)

    def strokes(self, label=None):
        for r in self.manifest:
            if label is None or self.answers[r["operation_id"]]["label"] == label:
                yield r

    def fit(self, row, window_s=0.041):
        a = load_stroke(os.path.join(self.path, row["file"]))
        tr = self.truth[(row["operation_id"], row["direction"])]
        d = 1.0 if row["direction"] == "open" else -1.0
        x, _, _ = ls_fit(a[:, 0], a[:, 1], a[:, 3], d, float(tr["Ke"]), window_s)
        true = np.array([float(tr["J"]), float(tr["alpha"]), float(tr["beta"])])
        return x / true - 1.0


class IndsimTest(TempDirCase):
    @classmethod
    def setUpClass(cls):
        cls.make_dirs("a", "a2", "b", "c", "d", "e", "f")
        common = ("--seed", "11", "--operations", "4", "--profiles", "2.5,3.0")
        generate_all([
            (cls.a, *common),
            (cls.a2, *common),
            # no variation, ideal sensors: exact truth scaling, clean fault signatures
            (cls.b, "--seed", "12", "--operations", "12", "--profiles", "3.0",
             "--mix", "normal=1,roller=1,nut=1,motor_wear=1",
             "--variation", "0", "--doors", "1", "--ideal-sensors"),
            # ideal sensors, nothing unmodelled
            (cls.c, "--seed", "13", "--operations", "2", "--profiles", "2.5",
             "--mix", "normal=1,nut=1", "--ideal-sensors", "--unmodelled", "0"),
            # default sensors, nothing unmodelled
            (cls.d, "--seed", "14", "--operations", "2", "--profiles", "2.5",
             "--mix", "normal=1,roller=1", "--unmodelled", "0"),
            # 256 us sampling, hidden labels
            (cls.e, "--seed", "15", "--operations", "1", "--profiles", "2.5",
             "--sample-period", "256us", "--labels", "hidden", "--mix", "normal=1"),
            # another seed
            (cls.f, "--seed", "99", "--operations", "1", "--profiles", "2.5", "--mix", "normal=1"),
        ])

    # ---------------------------------------------------------------- format
    def test_headers_exact(self):
        ds = Dataset(self.a)
        self.assertEqual(ds.manifest_header,
                         "operation_id,door_id,direction,profile_s,label,file".split(","))
        self.assertEqual(ds.truth_header, "operation_id,direction,J,alpha,beta,Ke".split(","))
        self.assertEqual(ds.answers_header, "operation_id,label,severity".split(","))
        for r in ds.manifest:
            with open(os.path.join(self.a, r["file"])) as f:
                self.assertEqual(f.readline(), "time_s,current_a,voltage_v,angle_rad\n")
        self.assertIsInstance(ds.toml["torque_constant"], float)
        self.assertTrue(ds.toml["source"].startswith("indsim "))

    def test_operations_are_open_close_pairs(self):
        for path in (self.a, self.e):
            ds = Dataset(path)
            by_op = {}
            for r in ds.manifest:
                by_op.setdefault(r["operation_id"], []).append(r)
            self.assertEqual(set(by_op), set(ds.answers))
            for op, rows in by_op.items():
                self.assertEqual(sorted(r["direction"] for r in rows), ["close", "open"], op)
                for key in ("door_id", "profile_s", "label"):
                    self.assertEqual(len({r[key] for r in rows}), 1, (op, key))
                self.assertEqual({(op, r["direction"]) for r in rows},
                                 {k for k in ds.truth if k[0] == op})
                label = rows[0]["label"]
                if path == self.e:
                    self.assertEqual(label, "")
                else:
                    self.assertEqual(label, ds.answers[op]["label"])

    def test_stroke_files(self):
        for path, period in ((self.a, 1e-3), (self.e, 256e-6)):
            ds = Dataset(path)
            for r in ds.manifest:
                fname = os.path.join(path, r["file"])
                with open(fname) as f:
                    lines = f.read().splitlines()[1:]
                for k, line in enumerate(lines):
                    fields = line.split(",")
                    self.assertEqual(len(fields), 4, (fname, k))
                    for s in fields:  # shortest round-trip formatting, no -0.0
                        self.assertEqual(repr(float(s)), s, (fname, k))
                        self.assertNotEqual(s, "-0.0", (fname, k))
                    # time stamps are exactly k * period
                    self.assertEqual(fields[0], repr(k * round(period * 1e9) / 1e9))
                a = load_stroke(fname)
                net = a[-1, 3] - a[0, 3]
                if r["direction"] == "open":
                    self.assertGreater(net, 100.0)  # ~129 rad of motor travel
                else:
                    self.assertLess(net, -100.0)
                self.assertGreater(a[-1, 0], float(r["profile_s"]))
                self.assertLess(a[-1, 0], float(r["profile_s"]) + 0.5)

    # ---------------------------------------------------------------- determinism
    def test_same_seed_same_bytes(self):
        files = []
        for root, _, names in os.walk(self.a):
            files += [os.path.relpath(os.path.join(root, n), self.a) for n in names]
        self.assertGreater(len(files), 12)
        for rel in files:
            with open(os.path.join(self.a, rel), "rb") as f1, \
                    open(os.path.join(self.a2, rel), "rb") as f2:
                self.assertEqual(f1.read(), f2.read(), rel)
        self.assertEqual(sorted(os.listdir(os.path.join(self.a, "strokes"))),
                         sorted(os.listdir(os.path.join(self.a2, "strokes"))))

    def test_other_seed_other_bytes(self):
        with open(os.path.join(self.f, "strokes", "000001-open.csv"), "rb") as f:
            other = f.read()
        ds = Dataset(self.a)
        for r in ds.manifest:
            with open(os.path.join(self.a, r["file"]), "rb") as f:
                self.assertNotEqual(f.read(), other)

    def test_batch_does_not_change_a_stroke(self):
        args = indsim.build_parser().parse_args(
            ["--out", "x", "--seed", "5", "--operations", "3", "--profiles", "2.5"])
        cfg = indsim.config_from_args(args, [])
        ops = indsim.plan(cfg, indsim.make_fleet(cfg.fleet_seed, cfg.doors, cfg.variation))
        specs = indsim.stroke_specs(ops, cfg)
        together = indsim.simulate(specs, cfg)
        alone = indsim.simulate(specs[3:4], cfg)
        for x, y in zip(together[3], alone[0]):
            self.assertEqual(x.tobytes(), y.tobytes())

    # ---------------------------------------------------------------- fault scaling
    def test_truth_scaling_matches_table4(self):
        ds = Dataset(self.b)
        base = {}
        for (op, direction), r in ds.truth.items():
            if ds.answers[op]["label"] == "normal":
                vals = tuple(float(r[k]) for k in ("J", "alpha", "beta"))
                base.setdefault(direction, set()).add(vals)
        self.assertEqual({k: len(v) for k, v in base.items()}, {"open": 1, "close": 1})
        base = {k: v.pop() for k, v in base.items()}
        # the healthy values are Table 4 referred through the 1.5:1 belt plus the motor
        n = 1.5
        for direction, suffix in (("close", "c"), ("open", "o")):
            j, a, b = base[direction]
            self.assertAlmostEqual(j, 0.00039 + T4_NORMAL["J_" + suffix] / n**2, places=15)
            self.assertAlmostEqual(a, 0.00006 + T4_NORMAL["alpha_" + suffix] / n**2, places=15)
            self.assertAlmostEqual(b, 0.012 + T4_NORMAL["beta_" + suffix] / n, places=13)
        checked = 0
        for (op, direction), r in ds.truth.items():
            label = ds.answers[op]["label"]
            if label not in T4_FAULT:
                continue
            s = float(ds.answers[op]["severity"])
            self.assertTrue(0.5 <= s <= 1.0)
            suffix = "c" if direction == "close" else "o"
            for name, b0 in zip(("J", "alpha", "beta"), base[direction]):
                key = f"{name}_{suffix}"
                ratio = T4_FAULT[label][key] / T4_NORMAL[key]
                self.assertAlmostEqual(float(r[name]) / b0, 1 + s * (ratio - 1), places=12)
                checked += 1
        self.assertGreaterEqual(checked, 2 * 3 * 4)

    # ---------------------------------------------------------------- physics
    def _check_ls(self, path, tol, labels):
        ds = Dataset(path)
        worst = np.zeros(3)
        n = 0
        for r in ds.strokes():
            if ds.answers[r["operation_id"]]["label"] not in labels:
                continue
            err = np.abs(ds.fit(r))
            worst = np.maximum(worst, err)
            n += 1
            for k, name in enumerate(("J", "alpha", "beta")):
                self.assertLess(err[k], tol[name],
                                f"{path} op {r['operation_id']} {r['direction']} {name}")
        self.assertGreater(n, 0)
        return worst

    def test_ls_recovers_truth_ideal(self):
        self._check_ls(self.c, TOL_IDEAL, ("normal", "roller", "nut"))

    def test_ls_recovers_truth_sensors(self):
        self._check_ls(self.d, TOL_SENSORS, ("normal", "nut"))

    def test_ls_recovers_truth_default_healthy(self):
        self._check_ls(self.a, TOL_DEFAULT, ("normal",))
        self._check_ls(self.e, TOL_DEFAULT, ("normal",))

    def test_fault_signatures(self):
        """Roller bumps recur every roller circumference, nut ripple every spindle turn,
        motor-wear ripple every motor revolution.

        With ideal sensors and no variation, the least-squares residual is the
        unmodelled torque. The residual of a faulty stroke minus that of a healthy stroke
        of the same door, averaged synchronously over the documented period, shows the
        documented signature; averaged over unrelated periods it does not.
        """
        ds = Dataset(self.b)
        grid = np.linspace(0.05, 0.6, 2048)  # leaf travel from the stroke start, m

        def residual(row):
            a = load_stroke(os.path.join(self.b, row["file"]))
            d = 1.0 if row["direction"] == "open" else -1.0
            ke = float(ds.truth[(row["operation_id"], row["direction"])]["Ke"])
            _, sel, r = ls_fit(a[:, 0], a[:, 1], a[:, 3], d, ke, window_s=0.011)
            s = d * (a[sel, 3] - a[0, 3]) / KAPPA
            return np.interp(grid, s, r[sel])

        def folded_range(sig, period, nb=48):
            phase = np.floor((grid % period) / period * nb).astype(int)
            prof = np.array([sig[phase == b].mean() for b in range(nb)])
            return prof.max() - prof.min()

        rows = {}
        for r in ds.strokes():
            rows.setdefault((ds.answers[r["operation_id"]]["label"], r["direction"]), []).append(r)
        checked = 0
        for direction in ("open", "close"):
            healthy = residual(rows[("normal", direction)][0])
            for label, period, amp, ratio in (("roller", ROLLER_PERIOD, ROLLER_BUMP, 0.4),
                                              ("nut", NUT_PERIOD, 2 * NUT_RIPPLE, 0.7),
                                              ("motor_wear", MOTOR_PERIOD, 2 * MOTOR_RIPPLE, 0.7)):
                for row in rows[(label, direction)]:
                    s = float(ds.answers[row["operation_id"]]["severity"])
                    diff = residual(row) - healthy
                    diff -= np.polyval(np.polyfit(grid, diff, 2), grid)
                    right = folded_range(diff, period)
                    wrong = max(folded_range(diff, 0.77 * period),
                                folded_range(diff, 1.31 * period))
                    self.assertGreater(right, ratio * s * amp, (label, direction))
                    self.assertGreater(right, 2.5 * wrong, (label, direction))
                    checked += 1
        self.assertEqual(checked, 18)

    # ---------------------------------------------------------------- CLI
    def test_cli_errors_are_clear(self):
        with tempfile.TemporaryDirectory() as out:
            cases = [
                (["--severity", "1:0.5"], "--severity"),
                (["--severity", "abc"], "LO:HI"),
                (["--sample-period", "fast"], "--sample-period"),
                (["--profiles", "2.5,9"], "--profiles"),
                (["--mix", "normal=1,bogus=2"], "unknown class 'bogus'"),
                (["--faults", "roller,cracks"], "unknown fault 'cracks'"),
            ]
            for extra, needle in cases:
                r = run_indsim("--out", out, "--seed", "1", *extra)
                self.assertEqual(r.returncode, 2, (extra, r.stderr))
                self.assertIn(needle, r.stderr, extra)
            with open(os.path.join(out, "notes.txt"), "w") as f:
                f.write("mine\n")
            r = run_indsim("--out", out, "--seed", "1")
            self.assertEqual(r.returncode, 2)
            self.assertIn("not empty", r.stderr)
            r = run_indsim("--out", out, "--seed", "1", "--force")
            self.assertEqual(r.returncode, 2)
            self.assertIn("notes.txt", r.stderr)
            with open(os.path.join(out, "notes.txt")) as f:
                self.assertEqual(f.read(), "mine\n")

    def test_help_teaches(self):
        r = run_indsim("--help")
        self.assertEqual(r.returncode, 0)
        for needle in ("--preset", "train", "--severity", "0.15:0.4", "manifest.csv",
                       "truth.csv", "Table 4", "same bytes"):
            self.assertIn(needle, r.stdout)


if __name__ == "__main__":
    unittest.main()
