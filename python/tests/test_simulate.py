"""dw.simulate against `doorwatch simulate` with the same settings and seed: the same
operations, bit for bit."""

import numpy as np
import pytest

import doorwatch as dw
from conftest import run_cli

COLS = ("time_s", "current_a", "voltage_v", "angle_rad")


def same(a, b):
    assert [o.operation_id for o in a] == [o.operation_id for o in b]
    for x, y in zip(a, b):
        assert (x.door_id, x.profile_s, x.label) == (y.door_id, y.profile_s, y.label)
        for d in ("open", "close"):
            for c in COLS:
                assert np.array_equal(getattr(getattr(x, d), c), getattr(getattr(y, d), c)), (x.operation_id, d, c)


@pytest.mark.parametrize("kw,flags", [
    ({"seed": 3}, ["--seed", 3]),
    ({"seed": 4, "mix": "normal=2,lubrication=1", "severity": "0.5..1", "doors": "2",
      "profiles": [3.0], "sample_period": "256us"},
     ["--seed", 4, "--mix", "normal=2,lubrication=1", "--severity", "0.5..1", "--doors", 2,
      "--profiles", "3", "--sample-period", "256us"]),
    ({"seed": 5, "no_noise": True, "shuffle": False}, ["--seed", 5, "--no-noise", "--grouped"]),
])
def test_simulate_equals_the_cli(tmp_path, kw, flags):
    run_cli("simulate", "--out", tmp_path / "sim", "-n", 6, *flags)
    ops = dw.simulate(6, **kw)
    assert len(ops) == 6 and all(isinstance(o, dw.Operation) for o in ops)
    same(ops, dw.read_dataset(tmp_path / "sim"))


def test_simulate_is_deterministic_and_checks_its_settings():
    a, b = dw.simulate(3, seed=9), dw.simulate(3, seed=9)
    same(a, b)
    assert not np.array_equal(a[0].open.current_a, dw.simulate(3, seed=10)[0].open.current_a)
    with pytest.raises(ValueError, match="operations"):
        dw.simulate(0)
    with pytest.raises(ValueError, match="mix"):
        dw.simulate(3, mix="rust=1=2")
    with pytest.raises(ValueError, match="profiles"):
        dw.simulate(3, profiles=[60.0])
    with pytest.raises(ValueError, match="sample_period"):
        dw.simulate(3, sample_period="fast")
    with pytest.raises(dw.DoorwatchError):
        dw.simulate(3, config="[door]\nno_such_key = 1\n")
