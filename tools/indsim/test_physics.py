"""Self-test of indsim's physics variants (run by test_indsim.py, which imports it).

The draws are deterministic, differ between seeds, stay within the documented family
(ranges typed in again here from physics.py's docstring) and cover every structure;
apply() sets the design constants and reset() restores them; `--variant S` writes
physics.json and the variant's torque constant, and `--physics physics.json` gives the
same bytes.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import tomllib
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import indsim  # noqa: E402
import physics  # noqa: E402

SEEDS = range(200)


def _indsim(*args):
    return subprocess.run([sys.executable, os.path.join(HERE, "indsim.py"), "--quiet", *args],
                          capture_output=True, text=True, check=False)


class PhysicsTest(unittest.TestCase):
    def test_draws_deterministic_and_distinct(self):
        self.assertEqual(physics.draw(5), physics.draw(5))
        self.assertNotEqual(physics.draw(5), physics.draw(6))
        self.assertEqual(json.loads(json.dumps(physics.draw(7))), physics.draw(7))

    def test_draws_within_family(self):
        draws = [physics.draw(s) for s in SEEDS]
        for p in draws:
            self.assertEqual(physics.check(p), [], p["variant"])
            for k in ("kt_scale", "ra_scale", "la_scale"):
                self.assertTrue(0.7 <= p[k] <= 1.3)
            for g in p["gains"].values():
                self.assertTrue(0.5 <= g <= 1.5)
            self.assertTrue(256 <= p["encoder_cpr"] <= 4096)
            self.assertTrue(0.5 <= p["noise_scale"] <= 3.0)
            self.assertTrue(0.003 <= p["roller_width_m"] <= 0.012)
            h1, h2 = p["nut_harmonics"]
            self.assertTrue(h1 in (1, 2) and h1 < h2 <= 4)
        for key, values in (("control", {"cascade", "voltage"}), ("antiwindup", {"backcalc", "clamp"}),
                            ("profile", {"scurve", "trapezoid"}), ("friction", {"karnopp", "tanh"})):
            self.assertEqual({p[key] for p in draws}, values, key)
        cprs = {p["encoder_cpr"] for p in draws}
        self.assertTrue(256 in cprs and 4096 in cprs)
        self.assertEqual({tuple(p["nut_harmonics"]) for p in draws}, {(1, 2), (1, 3), (1, 4), (2, 3), (2, 4)})

    def test_check_rejects(self):
        p = physics.draw(1)
        for key, value in (("kt_scale", 1.5), ("encoder_cpr", 100), ("control", "pid")):
            q = dict(p, **{key: value})
            self.assertTrue(any(key in b for b in physics.check(q)), key)

    def test_apply_and_reset(self):
        p = physics.draw(3)
        kt, cpr, gains = indsim.KT_NOM, indsim.ENCODER_CPR, dict(indsim.GAINS)
        try:
            physics.apply(indsim, p)
            self.assertAlmostEqual(indsim.KT_NOM, kt * p["kt_scale"], places=15)
            self.assertEqual(indsim.ENCODER_CPR, p["encoder_cpr"])
            self.assertAlmostEqual(indsim.ENC_Q, 2 * math.pi / p["encoder_cpr"], places=15)
            self.assertEqual(indsim.CONTROL, p["control"])
            self.assertEqual(indsim.PHYSICS, p)
            with self.assertRaises(indsim.UsageError):
                physics.apply(indsim, dict(p, noise_scale=9.0))
        finally:
            physics.reset(indsim)
        self.assertEqual((indsim.KT_NOM, indsim.ENCODER_CPR, indsim.GAINS), (kt, cpr, gains))
        self.assertIsNone(indsim.PHYSICS)

    def test_variant_cli(self):
        with tempfile.TemporaryDirectory() as root:
            a, b = os.path.join(root, "a"), os.path.join(root, "b")
            common = ("--seed", "1", "--operations", "1", "--mix", "normal=1", "--profiles", "2.5")
            r = _indsim("--out", a, "--variant", "4", *common)
            self.assertEqual(r.returncode, 0, r.stderr)
            with open(os.path.join(a, "physics.json")) as f:
                p = json.load(f)
            self.assertEqual(p, physics.draw(4))
            with open(os.path.join(a, "dataset.toml"), "rb") as f:
                self.assertAlmostEqual(tomllib.load(f)["torque_constant"], 0.165 * p["kt_scale"], places=12)
            r = _indsim("--out", b, "--physics", os.path.join(a, "physics.json"), *common)
            self.assertEqual(r.returncode, 0, r.stderr)
            for name in ("manifest.csv", "truth.csv", "physics.json", "strokes/000001-open.csv"):
                with open(os.path.join(a, name), "rb") as f, open(os.path.join(b, name), "rb") as g:
                    self.assertEqual(f.read(), g.read(), name)
            bad = os.path.join(root, "bad.json")
            with open(bad, "w") as f:
                json.dump(dict(p, encoder_cpr=3), f)
            r = _indsim("--out", os.path.join(root, "c"), "--physics", bad, *common)
            self.assertEqual(r.returncode, 2)
            self.assertIn("encoder_cpr", r.stderr)


if __name__ == "__main__":
    unittest.main()
