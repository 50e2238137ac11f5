"""Self-test of indsim --fleet (run by test_indsim.py, which imports this TestCase).

A tiny fleet is simulated (2 doors x 2 days x 4 operations, three times: twice the same,
once --no-ambient); the planning (doors, temperature, faults, events) is checked on a
larger fleet without simulating any stroke. The laws are typed in again here from
README.md.
"""

from __future__ import annotations

import csv
import datetime as dt
import math
import os
import re
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import fleet  # noqa: E402

RFC3339_Z = re.compile(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$")
KINDS = {"maintenance", "replacement", "inspection"}


def _run(out, *args):
    return subprocess.Popen(
        [sys.executable, os.path.join(HERE, "indsim.py"), "--fleet", "--out", out, "--quiet", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _rows(path):
    with open(path, newline="") as f:
        header = f.readline().rstrip("\n")
    with open(path, newline="") as f:
        return header, list(csv.DictReader(f))


def _time(text):
    return dt.datetime.strptime(text, "%Y-%m-%dT%H:%M:%SZ")


def _plan(**over):
    args = fleet.build_parser().parse_args(["--out", "/nonexistent", "--seed", "5", *over.pop("argv", [])])
    cfg = fleet.config_from_args(args, [])
    doors = fleet.make_doors(cfg)
    return cfg, doors, fleet.plan_fleet(cfg, doors)


class TempDirCase(unittest.TestCase):
    """A TestCase whose class owns a temporary folder with named subfolder paths."""

    tmp: tempfile.TemporaryDirectory
    PREFIX = "indsim-"

    @classmethod
    def make_dirs(cls, *names: str) -> None:
        cls.tmp = tempfile.TemporaryDirectory(prefix=cls.PREFIX)
        for name in names:
            setattr(cls, name, os.path.join(cls.tmp.name, name))

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()


class FleetTest(TempDirCase):
    @classmethod
    def setUpClass(cls):
        cls.make_dirs("a", "a2", "n")
        common = ("--seed", "3", "--trains", "1", "--doors-per-train", "2", "--days", "2",
                  "--ops-per-day", "4", "--profiles", "2.5", "--growth", "2:3",
                  "--repair-after", "2:2", "--fault-fraction", "0.5",
                  "--maintenance-fraction", "1", "--inspection-fraction", "1")
        procs = [_run(cls.a, *common), _run(cls.a2, *common), _run(cls.n, *common, "--no-ambient")]
        for p in procs:
            so, se = p.communicate()
            if p.returncode != 0:
                raise AssertionError(f"indsim --fleet failed: {so}\n{se}")

    def test_fleet_files_and_headers(self):
        h, man = _rows(os.path.join(self.a, "manifest.csv"))
        self.assertEqual(h, "operation_id,door_id,direction,profile_s,label,file,started_at,ambient_c")
        hn, man_n = _rows(os.path.join(self.n, "manifest.csv"))
        self.assertEqual(hn, "operation_id,door_id,direction,profile_s,label,file,started_at")
        self.assertEqual(_rows(os.path.join(self.a, "events.csv"))[0], "door_id,at,kind,note")
        self.assertEqual(_rows(os.path.join(self.a, "answers.csv"))[0], "operation_id,label,severity")
        self.assertEqual(len(man), 2 * 2 * 2 * 4)
        # --no-ambient only drops the column: every other byte is the same
        self.assertEqual([{k: v for k, v in r.items() if k != "ambient_c"} for r in man], man_n)
        for name in ("truth.csv", "answers.csv", "events.csv", "strokes/000001-open.csv"):
            with open(os.path.join(self.a, name), "rb") as f, open(os.path.join(self.n, name), "rb") as g:
                self.assertEqual(f.read(), g.read(), name)

    def test_fleet_same_seed_same_bytes(self):
        for name in ("manifest.csv", "truth.csv", "answers.csv", "events.csv", "indsim.json",
                     "strokes/000003-close.csv"):
            with open(os.path.join(self.a, name), "rb") as f, open(os.path.join(self.a2, name), "rb") as g:
                self.assertEqual(f.read(), g.read(), name)

    def test_fleet_manifest_time_and_ambient(self):
        _, man = _rows(os.path.join(self.a, "manifest.csv"))
        by_op = {}
        for r in man:
            by_op.setdefault(r["operation_id"], []).append(r)
            self.assertRegex(r["door_id"], r"^T\d\d-D\d+$")
            self.assertRegex(r["started_at"], RFC3339_Z)
            self.assertRegex(r["ambient_c"], r"^-?\d+\.\d$")
            self.assertNotEqual(r["ambient_c"], "-0.0")
            self.assertTrue(-10.0 <= float(r["ambient_c"]) <= 30.0)
        last, last_door = None, {}
        for op in sorted(by_op, key=int):
            rows = by_op[op]
            self.assertEqual(sorted(r["direction"] for r in rows), ["close", "open"])
            for key in ("door_id", "started_at", "ambient_c", "profile_s"):
                self.assertEqual(len({r[key] for r in rows}), 1, (op, key))
            t = _time(rows[0]["started_at"])
            if last is not None:  # operation ids run in time order
                self.assertGreaterEqual(t, last)
            prev = last_door.get(rows[0]["door_id"])
            if prev is not None:
                self.assertGreaterEqual((t - prev).total_seconds(), 30)
            last, last_door[rows[0]["door_id"]] = t, t

    def test_fleet_answers_and_events(self):
        _, man = _rows(os.path.join(self.a, "manifest.csv"))
        _, ans = _rows(os.path.join(self.a, "answers.csv"))
        _, events = _rows(os.path.join(self.a, "events.csv"))
        door_of = {r["operation_id"]: r["door_id"] for r in man}
        time_of = {r["operation_id"]: _time(r["started_at"]) for r in man}
        for r in ans:
            sev = float(r["severity"])
            self.assertTrue(0.0 <= sev <= 1.0)
            self.assertEqual(r["label"] == "normal", sev == 0.0, r)
        faulty = [r for r in ans if r["label"] != "normal"]
        self.assertTrue(faulty, "the tiny fleet has a faulty door")
        self.assertIn("1.0", {r["severity"] for r in faulty})
        for e in events:
            self.assertIn(e["kind"], KINDS)
            self.assertRegex(e["at"], RFC3339_Z)
            self.assertIn(e["door_id"], set(door_of.values()))
        repairs = [e for e in events if e["kind"] == "replacement"]
        self.assertTrue(repairs)
        for e in repairs:  # the fault is gone after its repair, present just before it
            at = _time(e["at"])
            ops = sorted((time_of[r["operation_id"]], r) for r in ans if door_of[r["operation_id"]] == e["door_id"])
            before = [r for t, r in ops if t < at]
            after = [r for t, r in ops if t > at]
            self.assertEqual(before[-1]["severity"], "1.0")
            self.assertTrue(all(r["label"] == "normal" for r in after))

    def test_fleet_laws(self):
        # alpha: Vogel, exp(B/(T + 95) - B/115), B such that -10 degC gives 1 + cold_alpha
        b = math.log(1.4) / (1 / 85 - 1 / 115)
        self.assertAlmostEqual(fleet.vogel_b(0.4), b, places=9)
        for t in (-10.0, 0.0, 20.0, 30.0):
            self.assertAlmostEqual(float(fleet.alpha_factor(t, b)), math.exp(b / (t + 95) - b / 115), places=12)
            self.assertAlmostEqual(float(fleet.beta_factor(t, 0.045)), 1 + 0.0015 * (20 - t), places=12)
        self.assertAlmostEqual(float(fleet.alpha_factor(-10.0, b)), 1.4, places=12)
        self.assertLess(float(fleet.alpha_factor(30.0, b)), 1.0)

    def test_fleet_plan(self):
        cfg, doors, (ops, extra, events, temps) = _plan(argv=["--trains", "4", "--doors-per-train", "6",
                                                           "--days", "30", "--ops-per-day", "6",
                                                           "--start", "2026-01-05T00:00:00Z"])
        # door spread: alpha and beta log sd about 20 %, J about 5 %, alpha and beta correlated
        la = np.log([fd.door.params[4] for fd in doors])
        lb = np.log([fd.door.params[5] for fd in doors])
        lj = np.log([fd.door.params[3] for fd in doors])
        self.assertTrue(0.12 < la.std() < 0.30, la.std())
        self.assertTrue(0.12 < lb.std() < 0.30, lb.std())
        self.assertTrue(0.025 < lj.std() < 0.08, lj.std())
        self.assertGreater(np.corrcoef(la, lb)[0, 1], 0.2)
        # temperature: within the range, winter, daily swing, mechanism lags the ambient
        minutes, amb, mech = temps
        self.assertTrue(amb.min() >= -10.0 and amb.max() <= 30.0)
        self.assertLess(amb.mean(), 5.0)
        self.assertGreater(amb.max() - amb.min(), 10.0)
        self.assertLess(np.abs(np.diff(mech)).max(), np.abs(np.diff(amb)).max())
        # cold operations have more viscous friction: per door, healthy, log alpha vs temperature
        slopes = []
        for fd in doors:
            sel = [(e["mech_c"], op.params[4]) for op, e in zip(ops, extra)
                   if op.door is fd.door and op.label == "normal"]
            t, a = np.array(sel).T
            slopes.append(np.polyfit(t, np.log(a), 1)[0])
        self.assertTrue(all(s < 0 for s in slopes), slopes)
        # faults: half the doors, growth 20..60 operations, linear, repaired after 5..20
        faulty = [fd for fd in doors if fd.fault]
        self.assertEqual(len(faulty), 12)
        self.assertEqual({fd.fault for fd in faulty}, {"roller", "nut"})
        for fd in faulty:
            self.assertTrue(20 <= fd.growth <= 60)
            sev = [op.severity for op, e in zip(ops, extra) if op.door is fd.door]
            on = [k for k, s in enumerate(sev) if s > 0]
            self.assertEqual(on[0], fd.onset)
            self.assertGreaterEqual(fd.onset, 30)
            self.assertAlmostEqual(sev[on[0] + 1] - sev[on[0]], 1.0 / fd.growth)
            full = [k for k in on if sev[k] == 1.0]
            self.assertTrue(5 <= len(full) <= 20, len(full))
            self.assertEqual(on[-1] + 1, fd.repair)
        kinds = {e[2] for e in events}
        self.assertEqual(kinds, KINDS)
        healthy_maint = [e for e in events if e[2] == "maintenance"]
        self.assertTrue(all(not next(fd for fd in doors if fd.door.door_id == e[0]).fault for e in healthy_maint))

    def test_fleet_adjustment_only_at_maintenance(self):
        events = [(5, "inspection", ""), (10, "maintenance", ""), (12, "inspection", ""), (20, "replacement", "")]
        adj = fleet.adjustments(events, np.random.default_rng(1))
        self.assertEqual([at for at, _ in adj], [0, 10, 20])
        one = (1.0,) * 6
        self.assertEqual(fleet.adjustment_at(adj, 9), one)
        self.assertNotEqual(fleet.adjustment_at(adj, 10), one)
        self.assertEqual(fleet.adjustment_at(adj, 15), fleet.adjustment_at(adj, 10))
        self.assertNotEqual(fleet.adjustment_at(adj, 20), fleet.adjustment_at(adj, 19))
        f = fleet.adjustment_at(adj, 10)
        self.assertEqual((f[0], f[1], f[2]), (f[3], f[4], f[5]))  # both directions alike
        self.assertTrue(all(abs(math.log(x)) < 0.2 for x in f))

    def test_fleet_seed_changes_fleet(self):
        _, d1, _ = _plan()
        _, d2, _ = _plan(argv=["--fleet-seed", "8"])
        self.assertNotEqual(d1[0].door.params, d2[0].door.params)
        self.assertEqual([fd.door.door_id for fd in d1][:5], ["T01-D1", "T01-D2", "T01-D3", "T01-D4", "T02-D1"])

    def test_fleet_cli_errors(self):
        with tempfile.TemporaryDirectory() as out:
            for extra, needle in ((["--trains", "0"], "--trains"), (["--growth", "9:3"], "--growth"),
                                  (["--start", "tomorrow"], "--start"),
                                  (["--fault-classes", "cracks"], "--fault-classes")):
                p = _run(out, "--seed", "1", *extra)
                _, se = p.communicate()
                self.assertEqual(p.returncode, 2, extra)
                self.assertIn(needle, se)


if __name__ == "__main__":
    unittest.main()
