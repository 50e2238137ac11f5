"""dw.estimate against `doorwatch estimate` (csv) on the same strokes, bit for bit."""

import csv
import io

import numpy as np
import pytest

import doorwatch as dw
from conftest import run_cli

FLOATS = ["J", "alpha", "beta", "se_J", "se_alpha", "se_beta", "residual_rms", "r2",
          "condition", "sample_period_s", "start_s", "end_s"]


@pytest.mark.parametrize("window", ["whole", "paper", "0.5..2.5"])
def test_estimate_equals_the_cli(data, window):
    rows = list(csv.DictReader(io.StringIO(
        run_cli("estimate", data / "bad", "--window", window, "--torque-constant", "0.2024"))))
    ops = {o.operation_id: o for o in dw.read_dataset(data / "bad")}
    assert len(rows) == 2 * len(ops)
    errors = 0
    for r in rows:
        stroke = getattr(ops[r["operation_id"]], r["direction"])
        if r["error"]:
            errors += 1
            with pytest.raises(dw.DoorwatchError):
                dw.estimate(stroke, torque_constant=0.2024, window=window)
            continue
        e = dw.estimate(stroke, torque_constant=0.2024, window=window)
        diag = e.diagnostics()
        got = {"J": e.J, "alpha": e.alpha, "beta": e.beta, "se_J": e.se_J,
               "se_alpha": e.se_alpha, "se_beta": e.se_beta, **diag}
        for c in FLOATS:
            assert got[c] == float(r[c]), (r["operation_id"], r["direction"], c)
        assert diag["rows"] == int(r["rows"]) and diag["lif_window"] == int(r["lif_window"])
        assert e.identifiable == (r["identifiable"] == "true")
        assert diag["solver"] == r["solver"] and diag["window"] == r["window"]
    # The still opening stroke of bad/ cannot be estimated, whatever the window.
    assert errors >= 1


def test_estimate_settings_are_checked(data):
    s = dw.read_dataset(data / "test")[0].open
    with pytest.raises(ValueError, match="window"):
        dw.estimate(s, window="sometimes")
    with pytest.raises(ValueError, match="solver"):
        dw.estimate(s, solver="guess")
    with pytest.raises(dw.DoorwatchError):
        dw.estimate(s, torque_constant=-1.0)
    a = dw.estimate(s, solver="rls", forgetting=1.0)
    b = dw.estimate(s)
    assert a.J == pytest.approx(b.J, rel=1e-6)
