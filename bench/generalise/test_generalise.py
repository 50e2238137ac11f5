#!/usr/bin/env python3
"""The test-suite version of the generalisation benchmark (issue 14), < 60 s.

1. The figure code on hand-made `doorwatch evaluate` JSON: smallest cell and its place,
   Average row, false alarms, the share of untrained faults answered `unknown`, the
   median errors, the failure list.
2. End to end (needs a doorwatch binary: $DOORWATCH or --doorwatch PATH): `generalise.py
   --quick` on 2 physics variants with tiny sets, then checks that every figure was
   computed and lies in its range, and that the markdown summary has its sections.

    DOORWATCH=target/release/doorwatch .venv/bin/python bench/generalise/test_generalise.py
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import figures  # noqa: E402
import dwsim  # noqa: E402
import generalise  # noqa: E402


def evaluation(table7, average, counts, truth, trained, healthy=200, false_alarms=3):
    return {
        "primary": "signature", "classes": truth, "trained_classes": trained, "settings": [2.5, 3.0],
        "detection": {"healthy": healthy, "false_alarms": false_alarms, "faulty": 10, "missed": 1,
                      "false_alarm_rate": 100.0 * false_alarms / healthy},
        "per_method": [{"method": "paper", "table7": [[0.0] * len(truth)] * 2, "average": [0.0] * len(truth),
                        "confusion": {}},
                       {"method": "signature", "table7": table7, "average": average,
                        "confusion": {"truth": truth, "predicted": trained + ["unknown", "undetermined"],
                                      "counts": counts}}],
    }


class FiguresTest(unittest.TestCase):
    def test_table7_figures(self):
        e = evaluation([[100.0, 96.0, 100.0], [98.0, 100.0, 90.0]], [99.0, 98.0, 95.0],
                       [[1, 0, 0, 0, 0]] * 3, ["normal", "roller", "nut"], ["normal", "roller", "nut"])
        f = figures.table7_figures(e)
        self.assertEqual((f["cell"], f["cell_at"]), (90.0, "nut 3 s"))
        self.assertEqual(f["average_min"], 95.0)
        self.assertAlmostEqual(f["false_alarm_pct"], 1.5)

    def test_unknown_share(self):
        truth = ["normal", "lubrication", "obstruction"]
        e = evaluation([[100.0, None, None]] * 2, [100.0, None, None],
                       [[20, 0, 0, 0, 0], [1, 0, 0, 18, 1], [0, 2, 0, 20, 0]], truth, ["normal", "roller", "nut"])
        u = figures.unknown_share(e)
        self.assertEqual((u["unknown"], u["n"]), (38, 42))
        self.assertAlmostEqual(u["pct"], 100.0 * 38 / 42)
        self.assertEqual(u["per_class"]["lubrication"], {"unknown": 18, "n": 20, "pct": 90.0})

    def test_median_errors_and_failures(self):
        strokes = [{"err_J": 0.01, "err_alpha": -0.04, "err_beta": 0.002},
                   {"err_J": -0.03, "err_alpha": 0.02, "err_beta": -0.004},
                   {"error": "too short", "err_J": None, "err_alpha": None, "err_beta": None}]
        m = figures.median_errors(strokes)
        self.assertAlmostEqual(m["J"], 2.0)
        self.assertAlmostEqual(m["alpha"], 3.0)
        self.assertEqual((m["strokes"], m["failed"]), (2, 1))
        rec = {"incipient": {"cell": 90.0, "cell_at": "nut 2.5 s", "average_min": 97.0},
               "standard": {"cell": 99.0, "cell_at": "normal 4 s"}, "false_alarm_pct": 1.5,
               "unknown": {"pct": 96.0},
               "estimate": {"doorwatch": {"J": 1.0, "alpha": 3.0, "beta": 0.5},
                            "reference": {"J": 1.0, "alpha": 2.0, "beta": 0.5}}}
        fails = figures.failures(rec)
        self.assertEqual(len(fails), 4, fails)
        self.assertTrue(fails[0].startswith("incipient_cell 90.0 < 94 (nut 2.5 s: faulty"), fails[0])
        self.assertIn("alpha 3.00 % vs 2.00 %", fails[-1])


# The untrained fault classes of the protocol's unknown set (--faults of generalise.FULL).
UNTRAINED = set(generalise.FULL["unknown"][generalise.FULL["unknown"].index("--faults") + 1].split(","))


class EndToEndTest(unittest.TestCase):
    def test_quick_run(self):
        dw = os.environ.get("DOORWATCH")
        if not dw or not os.access(dw, os.X_OK):
            self.skipTest("set DOORWATCH to a doorwatch binary for the end-to-end run")
        with tempfile.TemporaryDirectory(prefix="generalise-") as work:
            md = os.path.join(work, "summary.md")
            rc = generalise.main(["--doorwatch", dw, "--work", work, "--quick", "--markdown", md])
            self.assertEqual(rc, 0)
            with open(os.path.join(work, "results.jsonl")) as f:
                results = [json.loads(line) for line in f]
            self.assertEqual([r["variant"] for r in results], [1, 2])
            for r in results:
                for s in ("standard", "incipient"):
                    self.assertTrue(0.0 <= r[s]["cell"] <= 100.0, r)
                    self.assertGreater(r[s]["healthy"], 0)
                self.assertTrue(0.0 <= r["false_alarm_pct"] <= 100.0)
                self.assertGreater(r["unknown"]["n"], 0)
                self.assertEqual(set(r["unknown"]["per_class"]), UNTRAINED)
                self.assertTrue(0.0 <= r["unknown"]["pct"] <= 100.0)
                for side in ("doorwatch", "reference"):
                    e = r["estimate"][side]
                    self.assertEqual(e["strokes"], 4)
                    self.assertTrue(all(math.isfinite(e[k]) and e[k] >= 0 for k in ("J", "alpha", "beta")))
                self.assertIsInstance(r["failures"], list)
            with open(md) as f:
                text = f.read()
            for needle in ("## Distribution over variants", "## Per variant", "## Which variants fail",
                           "untrained faults answered `unknown`"):
                self.assertIn(needle, text)

    def test_quick_run_on_doorwatch_variants(self):
        dw = os.environ.get("DOORWATCH")
        if not dw or not os.access(dw, os.X_OK):
            self.skipTest("set DOORWATCH to a doorwatch binary for the end-to-end run")
        # Two draws differ, the same draw is the same TOML (seeded).
        self.assertEqual(dwsim.variant(3), dwsim.variant(3))
        self.assertNotEqual(dwsim.variant(3)[0], dwsim.variant(4)[0])
        with tempfile.TemporaryDirectory(prefix="generalise-dw-") as work:
            md = os.path.join(work, "summary.md")
            rc = generalise.main(["--doorwatch", dw, "--work", work, "--quick", "--simulator", "doorwatch",
                                  "--markdown", md])
            self.assertEqual(rc, 0)
            with open(os.path.join(work, "results.jsonl")) as f:
                results = [json.loads(line) for line in f]
            self.assertEqual([r["variant"] for r in results], [1, 2])
            for r in results:
                self.assertEqual(r["protocol"]["simulator"], "doorwatch")
                self.assertGreater(r["standard"]["healthy"], 0)
                self.assertEqual(set(r["unknown"]["per_class"]), {"lubrication", "obstruction", "motor"})
                self.assertEqual(r["estimate"]["doorwatch"]["strokes"], 4)
            # The variant's settings reached the simulator.
            with open(os.path.join(work, "v001", "train", "dataset.toml")) as f:
                lines = dwsim.variant(1)[1]["encoder_cpr"] // 4
                self.assertIn(f"{lines} encoder lines", f.read())


if __name__ == "__main__":
    if "--doorwatch" in sys.argv:
        k = sys.argv.index("--doorwatch")
        os.environ["DOORWATCH"] = sys.argv[k + 1]
        del sys.argv[k:k + 2]
    unittest.main()
