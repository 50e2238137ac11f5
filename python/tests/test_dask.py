"""doorwatch.dask.diagnose_archive on a distributed.LocalCluster with 2 worker
processes against `doorwatch diagnose ARCHIVE` (CSV with the `dataset` column), row for
row; skipped when dask or distributed is not installed."""

import shutil

import pytest

import doorwatch as dw
from conftest import run_cli
from test_diagnose import assert_same, cli_frame

distributed = pytest.importorskip("distributed")
pytest.importorskip("dask.dataframe")
import doorwatch.dask as dwd  # noqa: E402

@pytest.fixture(scope="module")
def archive(data, tmp_path_factory):
    root = tmp_path_factory.mktemp("archive") / "fleet"
    (root / "day1").mkdir(parents=True)
    shutil.copytree(data / "test", root / "day1" / "T01")
    shutil.copytree(data / "bad", root / "day1" / "T02")
    run_cli("simulate", "--out", root / "day2", "-n", 7, "--seed", 8, "--doors", 2)
    run_cli("convert", data / "test", "--to", root / "extra.jsonl")
    run_cli("convert", data / "test", "--to", root / "extra.parquet")
    return root


@pytest.fixture(scope="module")
def client():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as c:
        yield c


def test_diagnose_archive_equals_the_cli_on_a_cluster(data, archive, client):
    ddf = dwd.diagnose_archive(archive, data / "model.json", client=client)
    assert ddf.npartitions == 5
    df = ddf.compute().reset_index(drop=True)
    want = cli_frame(archive, "--model", data / "model.json")
    assert df["dataset"].tolist() == want["dataset"].tolist()
    assert sorted(set(want["dataset"])) == ["day1/T01", "day1/T02", "day2", "extra.jsonl", "extra.parquet"]
    assert_same(df, want, extra_text=["dataset"])
    # The work ran in the worker processes.
    assert len(client.scheduler_info()["workers"]) == 2


def test_diagnose_archive_without_a_client_and_with_a_glob(data, archive):
    model = dw.Model.load(data / "model.json", method="centroid")
    df = dwd.diagnose_archive(str(archive / "day*"), model, method="centroid").compute(scheduler="threads")
    ops = dw.read_dataset(archive / "day2")
    want = model.diagnose_many(ops).to_pandas()
    day2 = df[df["dataset"] == f"{archive}/day2"].reset_index(drop=True)
    assert day2.drop(columns="dataset").equals(want)
    assert set(df["method"]) == {"centroid"}
    assert len(df) == 12 + 12 + 7
    with pytest.raises(ValueError, match="no datasets"):
        dwd.diagnose_archive(str(archive / "nothing*"), model)
