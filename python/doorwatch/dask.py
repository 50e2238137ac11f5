"""Fleet archives on Dask: `diagnose_archive` runs doorwatch's diagnosis in Dask
workers, one task per dataset, and returns a Dask DataFrame of the diagnoses with the
columns (and the leading ``dataset`` column) of `doorwatch diagnose ARCHIVE`.

Needs ``dask[dataframe]`` (and ``distributed`` for a cluster); the workers must import
the same ``doorwatch`` package (the same environment).
"""

from __future__ import annotations

import glob as _glob
import os
from pathlib import Path
from typing import Any, Optional, Union

from ._doorwatch import Diagnoses, History, Model, dataset_members

_GLOB = set("*?[")


def members(path_or_glob: Union[str, os.PathLike]) -> list[tuple[str, str]]:
    """The datasets to diagnose as ``(name, path)``: a fleet archive's members (named as
    the CLI names them, relative to the archive), a single dataset (named after its
    folder or file), or every match of a glob pattern (each a dataset or an archive,
    sorted; named by the match, plus ``/member`` inside an archive)."""
    text = os.fspath(path_or_glob)
    if _GLOB & set(text):
        out = []
        for match in sorted(_glob.glob(text)):
            for name, p in dataset_members(match):
                out.append((f"{match}/{name}" if name else match, os.fspath(p)))
        return out
    return [(name or Path(text).name, os.fspath(p)) for name, p in dataset_members(text)]


def _meta(history: bool = False):
    import pandas as pd

    text = pd.Series(["x"]).dtype
    cols = ["dataset"] + (History.columns() if history else Diagnoses.columns())
    numeric = set(Diagnoses.columns()[6:-3]) | {"profile_s"}
    if history:
        numeric |= set(History.columns()[len(Diagnoses.columns()) + 2:])
    return pd.DataFrame({c: pd.Series([], dtype="float64" if c in numeric else text) for c in cols})


def _diagnose_member(name: str, path: str, model: Model, history: bool = False):
    """One partition: every operation of one dataset, in its order (read and diagnosed
    in the worker by the library's batch driver); with `history`, the dataset is a
    history diagnosed with per-door state (its doors together, each in time order)."""
    if history:
        df = model.diagnose_history(path).to_pandas()
    else:
        df = model.diagnose_dataset(path).to_pandas()
    df.insert(0, "dataset", [name] * len(df))
    return df


def diagnose_archive(
    path_or_glob: Union[str, os.PathLike],
    model: Union[Model, str, os.PathLike],
    client: Optional[Any] = None,
    method: Optional[str] = None,
    history: bool = False,
):
    """A Dask DataFrame of the diagnoses of every operation of a fleet archive (a folder
    of dataset folders, JSON Lines and Parquet files), a single dataset, or a glob of them.

    One partition per dataset, in the archive's order, its operations in their order:
    the rows of `doorwatch diagnose ARCHIVE --model MODEL`, row for row. The model (a
    `Model` or a model file) is sent to the workers once: scattered to every worker
    with `client`, else one task of the graph. Nothing runs until `.compute()`.

    With ``history=True`` every dataset is a history (a folder whose operations carry
    ``started_at``): each partition is one history diagnosed with per-door state — a
    door's operations stay together and in time order, because a door's state depends
    on its past — with the history columns of `doorwatch diagnose HISTORY`.
    """
    import dask
    import dask.dataframe as dd

    if not isinstance(model, Model):
        model = Model.load(model, method=method)
    elif method is not None:
        model = Model.from_json(model.to_json(), method=method)
    parts = members(path_or_glob)
    if not parts:
        raise ValueError(f"{os.fspath(path_or_glob)}: no datasets")
    if client is not None:
        shared = client.scatter(model, broadcast=True, hash=False)
    else:
        shared = dask.delayed(model, pure=True)
    task = dask.delayed(_diagnose_member, pure=True)
    return dd.from_delayed([task(name, p, shared, history) for name, p in parts],
                           meta=_meta(history), verify_meta=False)
