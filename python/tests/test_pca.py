"""dw.PCAMonitor against `doorwatch pca fit` / `doorwatch pca score --format csv` on the
same tables, bit for bit."""

import csv
import io
import json

import numpy as np
import pytest

import doorwatch as dw
from conftest import run_cli

NAMES = ["a", "b", "c", "d", "e"]


def table(seed, n, shift=0.0):
    """n correlated rows (fixed seed); `shift` moves column `b` (breaking its
    correlation with `a`)."""
    rng = np.random.default_rng(seed)
    z = rng.normal(size=(n, 3))
    X = np.column_stack([z[:, 0], z[:, 0] + 0.3 * z[:, 1], z[:, 1], z[:, 2], 0.5 * z[:, 2] + 0.2 * rng.normal(size=n)])
    X[:, 1] += shift
    return X


def write_csv(path, X):
    with open(path, "w") as f:
        f.write(",".join(NAMES) + "\n")
        for row in X:
            f.write(",".join(repr(float(v)) for v in row) + "\n")


@pytest.mark.parametrize("opts", [
    {},
    {"alpha": 0.999, "components": "fixed:2", "rule": "phi"},
    {"components": "vre", "spe_limit": "box", "t2_limit": "chi2", "rule": "spe"},
])
def test_fit_and_score_equal_the_cli(tmp_path, opts):
    train, test = table(11, 300), np.vstack([table(12, 40), table(13, 20, shift=8.0)])
    write_csv(tmp_path / "train.csv", train)
    write_csv(tmp_path / "test.csv", test)
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in opts.items()]
    run_cli("pca", "fit", tmp_path / "train.csv", "--out", tmp_path / "m.json", *flags)
    rows = list(csv.DictReader(io.StringIO(
        run_cli("pca", "score", tmp_path / "m.json", tmp_path / "test.csv", "--format", "csv"))))

    mon = dw.PCAMonitor(**opts).fit(train, feature_names=NAMES)
    cli_model = json.loads((tmp_path / "m.json").read_text())
    assert mon.n_components_ == cli_model["components"]
    assert np.array_equal(mon.mean_, cli_model["mean"])
    assert np.array_equal(mon.explained_variance_, cli_model["eigenvalues"])
    assert [mon.limits_[k] for k in ("spe", "t2", "phi")] == [cli_model["limits"][k] for k in ("spe", "t2", "phi")]

    stats = mon.score_samples(test)
    fault = mon.predict(test)
    exceeded = mon.exceeded(test)
    contrib = mon.contributions(test)
    assert stats.shape == (len(test), 3) and stats.dtype == np.float64
    assert len(rows) == len(test)
    for k, r in enumerate(rows):
        assert list(stats[k]) == [float(r["spe"]), float(r["t2"]), float(r["phi"])], k
        assert bool(fault[k]) == (r["fault"] == "true")
        assert [bool(v) for v in exceeded[k]] == [r[c] == "true" for c in ("spe_exceeded", "t2_exceeded", "phi_exceeded")]
        assert mon.variables_[contrib["top"][k]] == r["top_contributor"]
        assert contrib["basis"][k] == r["basis"]
        for prefix in ("spe", "spe_rbc", "t2_rbc", "phi_rbc"):
            col = "spe_c" if prefix == "spe" else prefix
            assert list(contrib[prefix][k]) == [float(r[f"{col}_{n}"]) for n in NAMES], (k, prefix)
    # The shifted rows are faults, most of the healthy ones are not.
    assert fault[40:].mean() > 0.9 and fault[:40].mean() < 0.2


def test_model_round_trips_through_the_cli(tmp_path):
    train, test = table(21, 200), table(22, 30, shift=0.5)
    mon = dw.PCAMonitor().fit(train, feature_names=NAMES)
    (tmp_path / "m.json").write_text(mon.to_json())
    write_csv(tmp_path / "test.csv", test)
    rows = list(csv.DictReader(io.StringIO(
        run_cli("pca", "score", tmp_path / "m.json", tmp_path / "test.csv", "--format", "csv"))))
    assert [float(r["t2"]) for r in rows] == list(mon.score_samples(test)[:, 1])
    again = dw.PCAMonitor.load(tmp_path / "m.json")
    assert again.get_params() == mon.get_params()
    assert np.array_equal(again.score_samples(test), mon.score_samples(test))


def test_sklearn_surface_and_errors():
    pd = pytest.importorskip("pandas")
    X = table(31, 100)
    mon = dw.PCAMonitor(alpha=0.995)
    assert mon.get_params()["alpha"] == 0.995
    assert mon.set_params(components="fixed:2") is mon and mon.components == "fixed:2"
    with pytest.raises(ValueError, match="not fitted"):
        mon.predict(X)
    df = pd.DataFrame(X, columns=NAMES)
    mon.fit(df)
    assert list(mon.feature_names_in_) == NAMES and mon.n_features_in_ == 5
    assert mon.components_.shape == (2, 5)
    # Columns of a DataFrame are matched by name, in any order.
    assert np.array_equal(mon.score_samples(df[NAMES[::-1]]), mon.score_samples(X))
    assert 0.0 <= mon.score(X) <= 1.0
    with pytest.raises(ValueError, match="X has 4 columns"):
        mon.score_samples(X[:, :4].copy())
    with pytest.raises(ValueError, match="float64.*int64"):
        mon.score_samples(X.astype(np.int64))
    with pytest.raises(ValueError, match="invalid parameter"):
        mon.set_params(bogus=1)
    with pytest.raises(dw.DoorwatchError, match="alpha"):
        dw.PCAMonitor(alpha=2.0).fit(X)
    with pytest.raises(ValueError, match="components"):
        dw.PCAMonitor(components="most").fit(X)
    bad = X.copy()
    bad[3, 2] = np.inf
    with pytest.raises(dw.DoorwatchError, match="non-finite"):
        dw.PCAMonitor().fit(bad)
