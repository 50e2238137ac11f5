//! `Model` (a trained `doorwatch train` model), `Diagnosis` and `Diagnoses`.

use crate::data::{Operation, py_str};
use crate::errors::lib_err;
use crate::frame;
use doorwatch::diagnose::{DoorModel, Method, Scratch};
use numpy::PyArray1;
use pyo3::exceptions::{PyIndexError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rayon::prelude::*;
use std::path::PathBuf;

/// The most bytes of model JSON accepted by `Model.from_json` (64 MiB).
pub const MAX_MODEL_JSON_BYTES: usize = 64 << 20;

/// A trained model (`doorwatch train ... --out MODEL.json`): estimation settings,
/// healthy references, PCA limits and identification rules.
#[pyclass(module = "doorwatch", frozen)]
pub struct Model {
    inner: DoorModel,
}

#[pymethods]
impl Model {
    /// Loads a model file; `method` switches the identification method (one that was
    /// trained: see `methods`).
    #[staticmethod]
    #[pyo3(signature = (path, method=None))]
    fn load(py: Python<'_>, path: PathBuf, method: Option<&str>) -> PyResult<Self> {
        let inner = py.detach(|| DoorModel::load(&path)).map_err(lib_err)?;
        Self::with_method(inner, method)
    }

    /// Parses a model from its JSON text.
    #[staticmethod]
    #[pyo3(signature = (text, method=None))]
    fn from_json(text: &str, method: Option<&str>) -> PyResult<Self> {
        if text.len() > MAX_MODEL_JSON_BYTES {
            return Err(PyValueError::new_err(format!(
                "model JSON of {} bytes, at most {MAX_MODEL_JSON_BYTES} accepted",
                text.len()
            )));
        }
        Self::with_method(DoorModel::from_json(text).map_err(lib_err)?, method)
    }

    /// The model as JSON text (what `doorwatch train --out` writes).
    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Pickling (Dask, multiprocessing): the model's JSON and its method.
    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> PyResult<(Bound<'py, PyAny>, (String, String))> {
        let m = slf.get();
        let from_json = slf.get_type().getattr("from_json")?;
        Ok((
            from_json,
            (m.inner.to_json(), m.inner.method().as_str().to_string()),
        ))
    }

    /// Writes the model file (what `doorwatch train --out` writes).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.inner.save(&path)).map_err(lib_err)
    }

    /// The identification method in use.
    #[getter]
    fn method(&self) -> &'static str {
        self.inner.method().as_str()
    }

    /// The identification methods the model holds.
    #[getter]
    fn methods(&self) -> Vec<&'static str> {
        self.inner.methods().iter().map(|m| m.as_str()).collect()
    }

    /// The trained fault classes.
    #[getter]
    fn classes(&self) -> Vec<String> {
        self.inner.classes().to_vec()
    }

    /// The motor torque constant the model estimates with, N·m/A.
    #[getter]
    fn torque_constant(&self) -> f64 {
        self.inner.torque_constant()
    }

    /// Diagnoses one operation (never raises on bad data: the verdict is then
    /// `undetermined` with a `reason`).
    fn diagnose(&self, py: Python<'_>, op: Py<Operation>) -> Diagnosis {
        let d = py.detach(|| {
            self.inner
                .diagnose_with(&op.get().inner, &mut Scratch::new())
        });
        Diagnosis { inner: d }
    }

    /// Diagnoses many operations on all cores without the GIL (rayon, one scratch per
    /// worker), results in input order: the rows of `doorwatch diagnose`.
    fn diagnose_many(&self, py: Python<'_>, ops: Vec<Py<Operation>>) -> Diagnoses {
        let rows = py.detach(|| {
            ops.par_iter()
                .map_init(Scratch::new, |s, op| {
                    self.inner.diagnose_with(&op.get().inner, s)
                })
                .collect()
        });
        Diagnoses { rows }
    }

    /// Diagnoses every operation of a dataset folder, JSON Lines file or fleet archive
    /// straight from disk (the library's batch driver, as `doorwatch diagnose`: bounded
    /// memory, all cores, no GIL), in the source's order. A file that cannot be read
    /// raises `DoorwatchError`.
    fn diagnose_dataset(&self, py: Python<'_>, path: PathBuf) -> PyResult<Diagnoses> {
        let rows = py
            .detach(|| crate::stream::diagnose_source(&self.inner, &path))
            .map_err(lib_err)?;
        Ok(Diagnoses { rows })
    }

    /// Diagnoses a history (a dataset folder whose operations carry `started_at`) with
    /// per-door state, as `doorwatch diagnose` does (`--history auto`): door by door,
    /// each in time order, its `events.csv` applied, the model calibrated first from the
    /// doors' first `commissioning_ops` operations when it has no fleet calibration and
    /// `calibrate` is true. Releases the GIL and uses all cores.
    #[pyo3(signature = (path, commissioning_ops = 20, calibrate = true))]
    fn diagnose_history(
        &self,
        py: Python<'_>,
        path: PathBuf,
        commissioning_ops: usize,
        calibrate: bool,
    ) -> PyResult<crate::history::History> {
        if !(1..=10_000).contains(&commissioning_ops) {
            return Err(PyValueError::new_err(format!(
                "commissioning_ops: {commissioning_ops} is outside 1–10000"
            )));
        }
        let (rows, calibrated) =
            py.detach(|| crate::history::run(&self.inner, &path, commissioning_ops, calibrate))?;
        Ok(crate::history::History::new(rows, calibrated))
    }

    fn __repr__(&self) -> String {
        let classes: Vec<String> = self.inner.classes().iter().map(|c| py_str(c)).collect();
        format!(
            "Model(method={}, classes=[{}])",
            py_str(self.inner.method().as_str()),
            classes.join(", ")
        )
    }
}

impl Model {
    /// A trained model as the Python object.
    pub fn from_inner(inner: DoorModel) -> Self {
        Self { inner }
    }

    fn with_method(mut inner: DoorModel, method: Option<&str>) -> PyResult<Self> {
        if let Some(m) = method {
            let m: Method = m
                .parse()
                .map_err(|e| PyValueError::new_err(format!("method: {e}")))?;
            if !inner.methods().contains(&m) {
                return Err(PyValueError::new_err(format!(
                    "method: `{m}` was not trained (the model holds: {})",
                    inner
                        .methods()
                        .iter()
                        .map(|m| m.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
            inner.set_method(m);
        }
        Ok(Self { inner })
    }
}

/// The diagnosis of one operation (a row of `doorwatch diagnose`).
#[pyclass(module = "doorwatch", frozen)]
pub struct Diagnosis {
    inner: doorwatch::diagnose::Diagnosis,
}

#[pymethods]
impl Diagnosis {
    #[getter]
    fn operation_id(&self) -> &str {
        &self.inner.operation_id
    }
    #[getter]
    fn door_id(&self) -> &str {
        &self.inner.door_id
    }
    #[getter]
    fn profile_s(&self) -> f64 {
        self.inner.profile_s
    }
    /// `healthy`, `fault` or `undetermined`.
    #[getter]
    fn verdict(&self) -> &'static str {
        self.inner.verdict.as_str()
    }
    /// `normal`, a trained fault class, or `unknown` (`class` is a Python keyword).
    #[getter]
    fn class_(&self) -> &str {
        &self.inner.class
    }
    #[getter]
    fn method(&self) -> &str {
        &self.inner.method
    }
    #[getter]
    fn reason(&self) -> Option<&str> {
        self.inner.reason.as_deref()
    }
    /// J_c, alpha_c, beta_c, J_o, alpha_o, beta_o (None when not estimated).
    #[getter]
    fn params<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner
            .params
            .map(|p| PyArray1::from_slice(py, &p.to_array()))
    }
    /// The six relative offsets, same order (None when not estimated).
    #[getter]
    fn offsets<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyArray1<f64>>> {
        self.inner.offsets.map(|o| PyArray1::from_slice(py, &o))
    }
    #[getter]
    fn spe(&self) -> Option<f64> {
        self.inner.spe
    }
    #[getter]
    fn t2(&self) -> Option<f64> {
        self.inner.t2
    }
    #[getter]
    fn phi(&self) -> Option<f64> {
        self.inner.phi
    }
    /// (spe, t2, phi) limits in force.
    #[getter]
    fn limits(&self) -> (f64, f64, f64) {
        let l = &self.inner.limits;
        (l.spe, l.t2, l.phi)
    }
    #[getter]
    fn top_contributor(&self) -> Option<&str> {
        self.inner.top_contributor.as_deref()
    }
    /// (variable, contribution) pairs, Table 2 order.
    #[getter]
    fn contributions(&self) -> Vec<(String, f64)> {
        self.inner.contributions.clone()
    }
    #[getter]
    fn rules(&self) -> Vec<String> {
        self.inner.rules.clone()
    }
    /// The diagnosis as the JSON object the service answers (`--format jsonl`).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(lib_err)
    }
    fn __repr__(&self) -> String {
        format!(
            "Diagnosis(operation_id={}, verdict={}, class={})",
            py_str(&self.inner.operation_id),
            py_str(self.inner.verdict.as_str()),
            py_str(&self.inner.class)
        )
    }
}

/// The diagnoses of many operations, in input order.
#[pyclass(module = "doorwatch", frozen)]
pub struct Diagnoses {
    rows: Vec<doorwatch::diagnose::Diagnosis>,
}

#[pymethods]
impl Diagnoses {
    fn __len__(&self) -> usize {
        self.rows.len()
    }

    fn __getitem__(&self, i: isize) -> PyResult<Diagnosis> {
        let n = self.rows.len();
        let k = if i < 0 {
            n.checked_sub(i.unsigned_abs())
        } else {
            Some(i.unsigned_abs())
        };
        k.and_then(|k| self.rows.get(k))
            .map(|d| Diagnosis { inner: d.clone() })
            .ok_or_else(|| PyIndexError::new_err(format!("index {i} out of range ({n} rows)")))
    }

    /// The CSV column names of `doorwatch diagnose`.
    #[staticmethod]
    fn columns() -> Vec<String> {
        frame::column_names()
    }

    /// The columns as a dict: numpy float64 arrays (NaN for an empty CSV field) and
    /// lists of str (`""` for an empty field), in the CSV's order.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        frame::columns(py, &self.rows)
    }

    /// A pandas DataFrame with the columns of `doorwatch diagnose --format csv`.
    fn to_pandas<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pd = py.import("pandas")?;
        pd.getattr("DataFrame")?
            .call1((frame::columns(py, &self.rows)?,))
    }

    /// A pyarrow Table with the same columns.
    fn to_arrow<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let pa = py.import("pyarrow")?;
        pa.getattr("table")?
            .call1((frame::columns(py, &self.rows)?,))
    }

    fn __repr__(&self) -> String {
        format!("Diagnoses({} rows)", self.rows.len())
    }
}
