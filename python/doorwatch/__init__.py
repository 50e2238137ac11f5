"""doorwatch: condition monitoring of metro passenger doors, from Python.

The bindings of the Rust library `doorwatch` (the same code as the `doorwatch` CLI and
service, so the same numbers)::

    import doorwatch as dw
    ops = dw.read_dataset("rig/")                 # list of dw.Operation
    model = dw.Model.load("model.json")           # doorwatch train ... --out model.json
    df = model.diagnose_many(ops).to_pandas()     # columns of `doorwatch diagnose`

- `Stroke`, `Operation`, `read_dataset`: the interchange format (docs/format.md).
- `train`, `Model`, `Diagnosis`, `Diagnoses`: a trained model and its diagnoses
  (`diagnose_many` runs on all cores without the GIL).
- `estimate`: J, alpha, beta of one stroke (LIF + least squares).
- `simulate`: operations of the test rig (the door simulator), in memory.
- `PCAMonitor`: PCA fault detection (SPE, T², φ), scikit-learn-like.
- `doorwatch.dask` (imported on its own, needs dask): `diagnose_archive` of a fleet
  archive in Dask workers.

Errors of the library are raised as `DoorwatchError` (a `ValueError`) with the
library's message.
"""

from ._doorwatch import (
    Diagnoses,
    Diagnosis,
    DoorwatchError,
    Estimate,
    History,
    Model,
    Operation,
    Stroke,
    __version__,
    estimate,
    read_dataset,
    simulate,
    train,
)
from .pca import PCAMonitor

__all__ = [
    "Diagnoses",
    "Diagnosis",
    "DoorwatchError",
    "Estimate",
    "History",
    "Model",
    "Operation",
    "PCAMonitor",
    "Stroke",
    "__version__",
    "estimate",
    "read_dataset",
    "simulate",
    "train",
]
