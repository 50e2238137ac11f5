//! `Stroke`, `Operation` and `read_dataset`: the interchange format's data types.

use crate::errors::lib_err;
use doorwatch::dataset::{ReadOptions, Source};
use numpy::ndarray::ArrayView1;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;

/// The most samples a stroke built from Python may have (10 M: 4 columns of 80 MB).
pub const MAX_STROKE_SAMPLES: usize = 10_000_000;

/// A Python-style repr of a string (`'text'`, quotes and backslashes escaped).
pub fn py_str(s: &str) -> String {
    format!("'{}'", s.replace('\\', "\\\\").replace('\'', "\\'"))
}

/// One column from a 1-D float64 numpy array or a sequence of floats; a `ValueError`
/// naming the column otherwise.
fn column(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<Vec<f64>> {
    let bad = |what: String| PyValueError::new_err(format!("column `{name}`: {what}"));
    let v = if let Ok(a) = obj.cast::<PyArray1<f64>>() {
        let ro = a
            .try_readonly()
            .map_err(|e| bad(format!("cannot read the array ({e})")))?;
        if ro.len() > MAX_STROKE_SAMPLES {
            return Err(bad(format!(
                "{} samples, at most {MAX_STROKE_SAMPLES} allowed",
                ro.len()
            )));
        }
        // Contiguous or strided: one copy into the library's buffer.
        ro.as_array().to_vec()
    } else if let Ok(a) = obj.cast::<PyUntypedArray>() {
        return Err(bad(format!(
            "expected a 1-D float64 array, found a {}-D array of {}",
            a.ndim(),
            a.dtype()
        )));
    } else {
        if obj.len().is_ok_and(|n| n > MAX_STROKE_SAMPLES) {
            return Err(bad(format!("at most {MAX_STROKE_SAMPLES} samples allowed")));
        }
        obj.extract::<Vec<f64>>().map_err(|_| {
            bad(format!(
                "expected a 1-D float64 numpy array or a sequence of floats, found {}",
                obj.get_type()
                    .name()
                    .map_or_else(|_| "?".to_string(), |n| n.to_string())
            ))
        })?
    };
    Ok(v)
}

/// A read-only numpy view of one of `owner`'s columns: no copy; the array keeps the
/// stroke alive (it is the array's base).
fn view<'py>(owner: &Bound<'py, Stroke>, col: &[f64]) -> Bound<'py, PyArray1<f64>> {
    let v = ArrayView1::from(col);
    // SAFETY: `Stroke` is frozen: its vectors are never modified nor reallocated while
    // it lives, and it lives as long as the array, whose base it is.
    let a = unsafe { PyArray1::borrow_from_array(&v, owner.clone().into_any()) };
    let ro = a.readwrite().make_nonwriteable();
    (*ro).clone()
}

/// One stroke (an opening or a closing) of a door: four columns of equal length.
///
/// `Stroke(time_s, current_a, voltage_v, angle_rad)` takes 1-D float64 numpy arrays (or
/// sequences of floats), copied once, and checks the format's rules: equal lengths, at least 50
/// samples, finite values, strictly increasing time. A `ValueError` names the column
/// (and the sample) that breaks one. The attributes are read-only numpy arrays over the stroke's memory (no copy).
#[pyclass(module = "doorwatch", frozen)]
#[derive(Clone)]
pub struct Stroke {
    pub inner: doorwatch::Stroke,
}

#[pymethods]
impl Stroke {
    #[new]
    fn new(
        time_s: &Bound<'_, PyAny>,
        current_a: &Bound<'_, PyAny>,
        voltage_v: &Bound<'_, PyAny>,
        angle_rad: &Bound<'_, PyAny>,
    ) -> PyResult<Self> {
        let inner = doorwatch::Stroke {
            time_s: column(time_s, "time_s")?,
            current_a: column(current_a, "current_a")?,
            voltage_v: column(voltage_v, "voltage_v")?,
            angle_rad: column(angle_rad, "angle_rad")?,
        };
        inner
            .validate(doorwatch::Operation::MIN_SAMPLES)
            .map_err(PyValueError::new_err)?;
        Ok(Self { inner })
    }

    /// Time from the start of the stroke, s. (read-only, without a copy)
    #[getter]
    fn time_s<'py>(slf: &Bound<'py, Self>) -> Bound<'py, PyArray1<f64>> {
        view(slf, &slf.get().inner.time_s)
    }

    /// Motor current, A. (read-only, without a copy)
    #[getter]
    fn current_a<'py>(slf: &Bound<'py, Self>) -> Bound<'py, PyArray1<f64>> {
        view(slf, &slf.get().inner.current_a)
    }

    /// Armature voltage, V. (read-only, without a copy)
    #[getter]
    fn voltage_v<'py>(slf: &Bound<'py, Self>) -> Bound<'py, PyArray1<f64>> {
        view(slf, &slf.get().inner.voltage_v)
    }

    /// Encoder shaft angle, rad. (read-only, without a copy)
    #[getter]
    fn angle_rad<'py>(slf: &Bound<'py, Self>) -> Bound<'py, PyArray1<f64>> {
        view(slf, &slf.get().inner.angle_rad)
    }

    /// Mean sample period, s (None with fewer than 2 samples).
    #[getter]
    fn sample_period(&self) -> Option<f64> {
        self.inner.sample_period()
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    fn __repr__(&self) -> String {
        format!(
            "Stroke({} samples, {} s)",
            self.inner.len(),
            self.inner.time_s.last().copied().unwrap_or(0.0)
                - self.inner.time_s.first().copied().unwrap_or(0.0)
        )
    }
}

/// One operation of a door: an opening and a closing stroke with the same id.
///
/// `Operation(operation_id, door_id, profile_s, open, close, label=None,
/// started_at=None, ambient_c=None)`; `started_at` is RFC 3339 text.
#[pyclass(module = "doorwatch", frozen)]
pub struct Operation {
    pub inner: doorwatch::Operation,
}

#[pymethods]
impl Operation {
    #[new]
    #[pyo3(signature = (operation_id, door_id, profile_s, open, close, label=None, started_at=None, ambient_c=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        operation_id: String,
        door_id: String,
        profile_s: f64,
        open: &Stroke,
        close: &Stroke,
        label: Option<String>,
        started_at: Option<&str>,
        ambient_c: Option<f64>,
    ) -> PyResult<Self> {
        let started_at = started_at
            .map(doorwatch::dataset::parse_time)
            .transpose()
            .map_err(|e| PyValueError::new_err(format!("`started_at`: {e}")))?;
        let inner = doorwatch::Operation {
            operation_id,
            door_id,
            profile_s,
            label,
            started_at,
            ambient_c,
            strokes: doorwatch::Strokes {
                open: open.inner.clone(),
                close: close.inner.clone(),
            },
        };
        inner.validate().map_err(PyValueError::new_err)?;
        Ok(Self { inner })
    }

    /// The operation's id.
    #[getter]
    fn operation_id(&self) -> &str {
        &self.inner.operation_id
    }

    /// The door's id.
    #[getter]
    fn door_id(&self) -> &str {
        &self.inner.door_id
    }

    /// EDCU open/close time setting, s.
    #[getter]
    fn profile_s(&self) -> f64 {
        self.inner.profile_s
    }

    /// `normal`, a fault name, or None when unknown.
    #[getter]
    fn label(&self) -> Option<&str> {
        self.inner.label.as_deref()
    }

    /// Start time (RFC 3339 text), if recorded.
    #[getter]
    fn started_at(&self) -> Option<String> {
        self.inner.started_at.map(doorwatch::dataset::format_time)
    }

    /// Ambient temperature, °C, if recorded.
    #[getter]
    fn ambient_c(&self) -> Option<f64> {
        self.inner.ambient_c
    }

    /// The opening stroke.
    #[getter]
    fn open(&self) -> Stroke {
        Stroke {
            inner: self.inner.strokes.open.clone(),
        }
    }

    /// The closing stroke.
    #[getter]
    fn close(&self) -> Stroke {
        Stroke {
            inner: self.inner.strokes.close.clone(),
        }
    }

    fn __repr__(&self) -> String {
        let label = self
            .inner
            .label
            .as_deref()
            .map_or_else(|| "None".to_string(), py_str);
        format!(
            "Operation(operation_id={}, door_id={}, profile_s={}, label={label}, \
             open={} samples, close={} samples)",
            py_str(&self.inner.operation_id),
            py_str(&self.inner.door_id),
            self.inner.profile_s,
            self.inner.strokes.open.len(),
            self.inner.strokes.close.len()
        )
    }
}

/// Reads every operation of a dataset folder or a JSON Lines file (in the source's
/// order, in parallel, without the GIL). A bad file raises `DoorwatchError` naming the
/// file, the line and the column.
#[pyfunction]
pub fn read_dataset(py: Python<'_>, path: PathBuf) -> PyResult<Vec<Operation>> {
    let ops = py
        .detach(|| {
            let opts = ReadOptions::default();
            Source::open(&path, &opts).and_then(|s| s.read_all(&opts))
        })
        .map_err(lib_err)?
        .operations;
    Ok(ops.into_iter().map(|inner| Operation { inner }).collect())
}

/// The datasets of a source, as `doorwatch diagnose` names them: `[(name, path)]`, for a
/// fleet archive (a folder of datasets) its members in name order with their paths
/// relative to the archive (`/`-separated), for a single dataset (folder or JSON Lines)
/// `[("", path)]`.
#[pyfunction]
pub fn dataset_members(py: Python<'_>, path: PathBuf) -> PyResult<Vec<(String, PathBuf)>> {
    py.detach(|| {
        let opts = ReadOptions::default();
        let source = Source::open(&path, &opts)?;
        Ok(match source.as_archive() {
            Some(a) => a
                .members()
                .iter()
                .map(|m| (m.name().to_string(), m.source().path().to_path_buf()))
                .collect(),
            None => vec![(String::new(), path.clone())],
        })
    })
    .map_err(|e: doorwatch::dataset::DatasetError| lib_err(e))
}
