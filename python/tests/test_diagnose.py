"""dw.Model: diagnose / diagnose_many against `doorwatch diagnose --format csv` on the
same data and model, value for value (floats bit for bit)."""

import io
import threading

import numpy as np
import pandas as pd
import pytest

import doorwatch as dw
from conftest import run_cli

TEXT = ["operation_id", "door_id", "verdict", "class", "method", "top_contributor", "rules", "reason"]


def cli_frame(*args):
    text = run_cli("diagnose", *args)
    # Every field as text: the numbers are compared after Python's (correctly rounded)
    # float(), empty fields as NaN.
    return pd.read_csv(io.StringIO(text), dtype=str, keep_default_na=False)


def assert_same(df, want, extra_text=()):
    assert list(df.columns) == list(want.columns)
    assert len(df) == len(want)
    for c in want.columns:
        if c in TEXT or c in extra_text:
            assert df[c].tolist() == want[c].tolist(), c
        else:
            w = np.array([float(x) if x != "" else np.nan for x in want[c]])
            got = df[c].to_numpy(dtype=np.float64)
            assert np.array_equal(got, w, equal_nan=True), c


@pytest.mark.parametrize("dataset", ["test", "bad"])
def test_diagnose_many_equals_the_cli(data, dataset):
    model = dw.Model.load(data / "model.json")
    ops = dw.read_dataset(data / dataset)
    df = model.diagnose_many(ops).to_pandas()
    want = cli_frame(data / dataset, "--model", data / "model.json", "--format", "csv")
    assert_same(df, want)
    assert list(df.columns) == dw.Diagnoses.columns()
    verdicts = set(df["verdict"])
    assert "fault" in verdicts and "healthy" in verdicts
    if dataset == "bad":
        assert df["verdict"].iloc[0] == "undetermined" and df["reason"].iloc[0] != ""
        assert np.isnan(df["spe"].iloc[0])


@pytest.mark.parametrize("dataset", ["test", "bad"])
def test_diagnose_dataset_from_disk_equals_the_cli(data, dataset, tmp_path):
    model = dw.Model.load(data / "model.json")
    want = cli_frame(data / dataset, "--model", data / "model.json")
    assert_same(model.diagnose_dataset(data / dataset).to_pandas(), want)
    run_cli("convert", data / dataset, "--to", tmp_path / "ops.jsonl")
    assert_same(model.diagnose_dataset(tmp_path / "ops.jsonl").to_pandas(), want)
    with pytest.raises(dw.DoorwatchError, match="missing"):
        model.diagnose_dataset(tmp_path / "missing")


def test_other_method_equals_the_cli(data):
    model = dw.Model.load(data / "model.json", method="centroid")
    assert model.method == "centroid" and "signature" in model.methods
    df = model.diagnose_many(dw.read_dataset(data / "test")).to_pandas()
    want = cli_frame(data / "test", "--model", data / "model.json", "--method", "centroid")
    assert_same(df, want)


def test_diagnose_one_equals_diagnose_many(data):
    model = dw.Model.load(data / "model.json")
    ops = dw.read_dataset(data / "bad")
    many = model.diagnose_many(ops)
    assert len(many) == len(ops)
    for k, op in enumerate(ops):
        one = model.diagnose(op)
        assert one.to_json() == many[k].to_json()
    d = many[-1]
    assert many[-1].operation_id == ops[-1].operation_id
    assert d.verdict in ("healthy", "fault") and d.class_ == many.to_dict()["class"][-1]
    assert np.array_equal(d.params, [many.to_dict()[c][-1] for c in ("J_c", "alpha_c", "beta_c", "J_o", "alpha_o", "beta_o")])
    with pytest.raises(IndexError):
        many[len(ops)]


def test_diagnose_many_from_threads_gives_the_same(data):
    model = dw.Model.load(data / "model.json")
    ops = dw.read_dataset(data / "test") * 20
    want = model.diagnose_many(ops).to_dict()["spe"]
    out = [None] * 4

    def work(k):
        out[k] = model.diagnose_many(ops).to_dict()["spe"]

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(o, want, equal_nan=True) for o in out)


def test_model_errors_are_exceptions_with_the_message(data, tmp_path):
    with pytest.raises(dw.DoorwatchError, match="missing.json"):
        dw.Model.load(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(dw.DoorwatchError):
        dw.Model.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="method"):
        dw.Model.load(data / "model.json", method="nonsense")
    text = (data / "model.json").read_text()
    assert dw.Model.from_json(text).to_json() == dw.Model.load(data / "model.json").to_json()


@pytest.mark.parametrize("kw,flags", [
    ({}, []),
    ({"method": "centroid", "alpha": 0.995, "components": "fixed:3", "rule": "phi"},
     ["--method", "centroid", "--alpha", 0.995, "--components", "fixed:3", "--rule", "phi"]),
])
def test_train_equals_the_cli(data, tmp_path, kw, flags):
    run_cli("train", data / "train", "--out", tmp_path / "cli.json", *flags)
    want = (tmp_path / "cli.json").read_text()
    model = dw.train(data / "train", **kw)
    model.save(tmp_path / "py.json")
    assert (tmp_path / "py.json").read_text() == want
    # From operations in memory, with the dataset's torque constant given.
    ops = dw.read_dataset(data / "train")
    k = dw.Model.load(tmp_path / "cli.json").torque_constant
    assert dw.train(ops, torque_constant=k, **kw).to_json() + "\n" == want


def test_train_errors(data):
    with pytest.raises(TypeError, match="dataset"):
        dw.train(42)
    with pytest.raises(ValueError, match="torque_constant"):
        dw.train(data / "train", torque_constant=-1.0)
    with pytest.raises(ValueError, match="method"):
        dw.train(data / "train", method="guess")
    unlabelled = [dw.Operation(o.operation_id, o.door_id, o.profile_s, o.open, o.close)
                  for o in dw.read_dataset(data / "test")]
    with pytest.raises(dw.DoorwatchError):
        dw.train(unlabelled)


def test_diagnose_many_releases_the_gil(data):
    """Another Python thread runs while diagnose_many works: holding the GIL, no
    iteration of it could fall in the middle of the call."""
    import time

    model = dw.Model.load(data / "model.json")
    ops = dw.read_dataset(data / "test") * 500
    stamps, done = [], threading.Event()

    def spin():
        while not done.is_set():
            stamps.append(time.perf_counter())

    t = threading.Thread(target=spin)
    t.start()
    try:
        start = time.perf_counter()
        model.diagnose_many(ops)
        end = time.perf_counter()
    finally:
        done.set()
        t.join()
    lo, hi = start + 0.3 * (end - start), start + 0.7 * (end - start)
    assert end - start > 0.02, "too fast to tell"
    assert any(lo < s < hi for s in stamps)


def test_to_arrow_has_the_same_columns(data):
    pa = pytest.importorskip("pyarrow")
    model = dw.Model.load(data / "model.json")
    r = model.diagnose_many(dw.read_dataset(data / "bad"))
    t = r.to_arrow()
    assert isinstance(t, pa.Table) and t.column_names == dw.Diagnoses.columns()
    df = r.to_pandas()
    assert t.column("verdict").to_pylist() == df["verdict"].tolist()
    assert np.array_equal(t.column("spe").to_numpy(), df["spe"].to_numpy(), equal_nan=True)
