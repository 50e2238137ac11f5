//! `train(dataset, ...)`: a diagnosis model from labelled operations, as `doorwatch train`.

use crate::data::Operation;
use crate::diagnose::Model;
use crate::errors::{DoorwatchError, lib_err, message};
use doorwatch::dataset::{ReadOptions, Source};
use doorwatch::detect::{AlarmRule, Components};
use doorwatch::diagnose::{Method, TrainConfig};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;

fn arg<E: std::fmt::Display>(name: &'static str) -> impl Fn(E) -> PyErr {
    move |e| PyValueError::new_err(format!("{name}: {e}"))
}

/// Trains a model on labelled operations: a dataset path (folder or JSON Lines; its
/// `dataset.toml` gives the torque constant) or a list of `Operation`s. The settings are
/// `doorwatch train`'s flags; `config` is the TOML text of `--config`. Runs on all
/// cores without the GIL; gives the same model as the CLI on the same data.
#[pyfunction]
#[pyo3(signature = (dataset, *, torque_constant=None, method=None, alpha=None, components=None, rule=None, config=None))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    dataset: &Bound<'_, PyAny>,
    torque_constant: Option<f64>,
    method: Option<&str>,
    alpha: Option<f64>,
    components: Option<&str>,
    rule: Option<&str>,
    config: Option<&str>,
) -> PyResult<Model> {
    let mut c = match config {
        Some(text) => TrainConfig::from_toml(text).map_err(lib_err)?,
        None => TrainConfig::default(),
    };
    if let Some(m) = method {
        c.method = m.parse::<Method>().map_err(arg("method"))?;
    }
    if let Some(a) = alpha {
        c.pca.alpha = a;
    }
    if let Some(s) = components {
        c.pca.components = s.parse::<Components>().map_err(arg("components"))?;
    }
    if let Some(s) = rule {
        c.pca.rule = s.parse::<AlarmRule>().map_err(arg("rule"))?;
    }
    if let Some(k) = torque_constant
        && !(k.is_finite() && k > 0.0)
    {
        return Err(PyValueError::new_err(format!(
            "torque_constant: {k}, expected a positive number (N m/A)"
        )));
    }
    let model = if let Ok(path) = dataset.extract::<PathBuf>() {
        py.detach(|| -> Result<_, String> {
            let msg = |e: &dyn std::error::Error| message(e);
            let opts = ReadOptions::default();
            let source = Source::open(&path, &opts).map_err(|e| msg(&e))?;
            let info = source.info().map_err(|e| msg(&e))?;
            if let Some(k) = torque_constant.or(info.torque_constant) {
                c.estimate.torque_constant = k;
            }
            let ops = source.read_all(&opts).map_err(|e| msg(&e))?.operations;
            c.fit(&ops).map_err(|e| msg(&e))
        })
        .map_err(DoorwatchError::new_err)?
    } else if let Ok(ops) = dataset.extract::<Vec<Py<Operation>>>() {
        if let Some(k) = torque_constant {
            c.estimate.torque_constant = k;
        }
        py.detach(|| {
            let ops: Vec<doorwatch::Operation> =
                ops.iter().map(|o| o.get().inner.clone()).collect();
            c.fit(&ops)
        })
        .map_err(lib_err)?
    } else {
        return Err(PyTypeError::new_err(
            "dataset: expected a path (str or os.PathLike) or a list of doorwatch.Operation",
        ));
    };
    Ok(Model::from_inner(model))
}
