"""dw.read_dataset, dw.Stroke and dw.Operation against the CLI's JSON Lines form of the
same dataset (`doorwatch convert`), value for value."""

import json

import numpy as np
import pytest

import doorwatch as dw
from conftest import run_cli


def test_read_dataset_equals_the_cli_jsonl(data, tmp_path):
    out = tmp_path / "ops.jsonl"
    run_cli("convert", data / "test", "--to", out)
    want = [json.loads(l) for l in out.read_text().splitlines() if l.strip()]
    ops = dw.read_dataset(data / "test")
    assert len(ops) == len(want) == 12
    for op, w in zip(ops, want):
        assert isinstance(op, dw.Operation)
        assert op.operation_id == w["operation_id"]
        assert op.door_id == w["door_id"]
        assert op.profile_s == w["profile_s"]
        assert op.label == w.get("label")
        for d in ("open", "close"):
            s = getattr(op, d)
            assert isinstance(s, dw.Stroke)
            for col in ("time_s", "current_a", "voltage_v", "angle_rad"):
                a = getattr(s, col)
                assert a.dtype == np.float64
                assert np.array_equal(a, np.asarray(w["strokes"][d][col], dtype=np.float64))
            assert len(s) == len(w["strokes"][d]["time_s"])


def test_read_dataset_of_the_jsonl_form_is_the_same(data, tmp_path):
    out = tmp_path / "ops.jsonl"
    run_cli("convert", data / "test", "--to", out)
    a, b = dw.read_dataset(data / "test"), dw.read_dataset(out)
    assert [o.operation_id for o in a] == [o.operation_id for o in b]
    assert all(np.array_equal(x.close.angle_rad, y.close.angle_rad) for x, y in zip(a, b))


def test_read_dataset_error_is_the_library_message(tmp_path):
    (tmp_path / "manifest.csv").write_text("operation_id,door_id\n")
    with pytest.raises(dw.DoorwatchError, match="manifest.csv"):
        dw.read_dataset(tmp_path)
    with pytest.raises(dw.DoorwatchError):
        dw.read_dataset(tmp_path / "missing")


def columns(n=60):
    t = np.arange(n) * 1e-3
    return t, np.sin(t), np.full(n, 24.0), t * 2.0


def test_stroke_from_numpy_and_lists():
    t, i, v, a = columns()
    s = dw.Stroke(t, i, v, a)
    assert len(s) == 60 and np.array_equal(s.current_a, i) and s.sample_period == pytest.approx(1e-3)
    # A strided view and plain lists are accepted too (copied).
    s2 = dw.Stroke(np.repeat(t, 2)[::2], list(i), v.tolist(), a)
    assert np.array_equal(s2.time_s, t) and np.array_equal(s2.current_a, i)


@pytest.mark.parametrize("k,name", [(0, "time_s"), (1, "current_a"), (2, "voltage_v"), (3, "angle_rad")])
def test_stroke_wrong_dtype_names_the_column(k, name):
    cols = list(columns())
    cols[k] = cols[k].astype(np.int64)
    with pytest.raises(ValueError, match=f"column `{name}`.*float64.*int64"):
        dw.Stroke(*cols)
    cols[k] = np.zeros((60, 2))
    with pytest.raises(ValueError, match=f"column `{name}`.*2-D"):
        dw.Stroke(*cols)
    cols[k] = "text"
    with pytest.raises(ValueError, match=f"column `{name}`"):
        dw.Stroke(*cols)


def test_stroke_wrong_length_and_non_finite_name_the_column():
    t, i, v, a = columns()
    with pytest.raises(ValueError, match="`voltage_v` has 59 samples but `time_s` has 60"):
        dw.Stroke(t, i, v[:59], a)
    bad = a.copy()
    bad[7] = np.nan
    with pytest.raises(ValueError, match="sample 7: `angle_rad` is NaN"):
        dw.Stroke(t, i, v, bad)
    with pytest.raises(ValueError, match="at least 50"):
        dw.Stroke(*(c[:10] for c in columns()))
    with pytest.raises(ValueError, match="does not increase"):
        dw.Stroke(t[::-1].copy(), i, v, a)


def test_operation_from_strokes():
    s = dw.Stroke(*columns())
    op = dw.Operation("op1", "D1", 3.0, s, s, label="normal", started_at="2026-01-02T03:04:05Z")
    assert (op.operation_id, op.door_id, op.profile_s, op.label) == ("op1", "D1", 3.0, "normal")
    assert op.started_at.startswith("2026-01-02T03:04:05")
    assert np.array_equal(op.close.angle_rad, s.angle_rad)
    with pytest.raises(ValueError, match="profile_s"):
        dw.Operation("op1", "D1", -1.0, s, s)
    with pytest.raises(ValueError, match="started_at"):
        dw.Operation("op1", "D1", 3.0, s, s, started_at="yesterday")


def test_reprs_are_python_style():
    s = dw.Stroke(*columns())
    op = dw.Operation("it's", "D1", 3.0, s, s, label="normal")
    assert repr(op) == ("Operation(operation_id='it\\'s', door_id='D1', profile_s=3, "
                        "label='normal', open=60 samples, close=60 samples)")
    assert "label=None" in repr(dw.Operation("a", "D1", 3.0, s, s))
    t = columns()[0]
    assert repr(s) == f"Stroke(60 samples, {float(t[-1] - t[0])!r} s)"


def test_stroke_columns_are_read_only_views_that_keep_the_stroke_alive():
    t, i, v, a = columns()
    s = dw.Stroke(t, i, v, a)
    x, y = s.angle_rad, s.angle_rad
    assert np.shares_memory(x, y) and not np.shares_memory(x, a)
    assert not x.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        x[0] = 1.0
    with pytest.raises(ValueError):
        x.setflags(write=True)
    del s, y
    assert np.array_equal(x, a)
    c = dw.simulate(1, seed=4)[0].close.current_a   # the operation and stroke are gone
    assert c.dtype == np.float64 and np.isfinite(c).all() and len(c) > 50
