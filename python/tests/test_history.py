"""Model.diagnose_history (per-door state) against `doorwatch diagnose` on the same
fleet history (the CLI runs a dataset with `started_at` as a history), value for value;
the same with the calibration first pass off; and doorwatch.dask with history=True."""

import numpy as np
import pytest

import doorwatch as dw
from conftest import run_cli
from test_diagnose import assert_same, cli_frame

TEXT_HISTORY = ["started_at", "door_state"]


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    root = tmp_path_factory.mktemp("fleet")
    run_cli("simulate", "--fleet", "--out", root / "a", "--seed", 4, "--trains", 1,
            "--doors-per-train", 3, "--days", 10)
    run_cli("simulate", "--fleet", "--out", root / "b", "--seed", 5, "--trains", 1,
            "--doors-per-train", 3, "--days", 8)
    return root


@pytest.mark.parametrize("calibrate", [True, False])
def test_diagnose_history_equals_the_cli(data, fleet, calibrate):
    model = dw.Model.load(data / "model.json")
    h = model.diagnose_history(fleet / "a", calibrate=calibrate)
    assert h.calibrated == calibrate
    df = h.to_pandas()
    flags = [] if calibrate else ["--calibrate", "off"]
    want = cli_frame(fleet / "a", "--model", data / "model.json", "--format", "csv", *flags)
    assert list(df.columns) == dw.History.columns()
    assert_same(df, want, extra_text=TEXT_HISTORY)
    # Door by door (each door's rows together), each door in time order, commissioning
    # first; with the fleet calibration every door goes on to monitoring, without it a
    # door is accepted only where the rig model's own limits hold it: later, if at all.
    doors = df["door_id"].tolist()
    assert [d for k, d in enumerate(doors) if k == 0 or doors[k - 1] != d] == sorted(set(doors), key=doors.index)
    for _, g in df.groupby("door_id", sort=False):
        assert g["started_at"].is_monotonic_increasing
        assert g["door_state"].iloc[0] == "commissioning"
    if calibrate:
        assert set(df.loc[df["door_state"] == "monitoring", "door_id"]) == set(doors)
        off = model.diagnose_history(fleet / "a", calibrate=False).to_pandas()
        assert (off["door_state"] == "monitoring").sum() < (df["door_state"] == "monitoring").sum()


def test_bad_arguments_and_a_non_history_are_clear_errors(data, fleet):
    model = dw.Model.load(data / "model.json")
    with pytest.raises(ValueError, match="commissioning_ops"):
        model.diagnose_history(fleet / "a", commissioning_ops=0)
    with pytest.raises(dw.DoorwatchError):
        model.diagnose_history(fleet / "nothing-here")


def test_dask_history_partitions_equal_the_cli_per_history(data, fleet):
    pytest.importorskip("dask.dataframe")
    import doorwatch.dask as dwd

    ddf = dwd.diagnose_archive(str(fleet / "*"), data / "model.json", history=True)
    assert ddf.npartitions == 2
    df = ddf.compute(scheduler="threads")
    assert list(df.columns) == ["dataset"] + dw.History.columns()
    for name in ["a", "b"]:
        part = df[df["dataset"] == f"{fleet}/{name}"].drop(columns="dataset").reset_index(drop=True)
        want = cli_frame(fleet / name, "--model", data / "model.json", "--format", "csv")
        assert_same(part, want, extra_text=TEXT_HISTORY)
        assert np.isfinite(part["health_index"].to_numpy(dtype=float)).any()
