//! Columns of a list of diagnoses, as `doorwatch diagnose --format csv` has them: one
//! numpy array per numeric column (NaN where the CSV field is empty) and one list of
//! `str` per text column (`""` where the CSV field is empty).

use doorwatch::diagnose::{Diagnosis, OperationParams};
use numpy::PyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The CSV's column names, in order.
pub fn column_names() -> Vec<String> {
    Diagnosis::csv_columns()
}

/// An ordered dict of the columns (name → numpy array or list of str).
pub fn columns<'py>(py: Python<'py>, ds: &[Diagnosis]) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    let text = |f: &dyn Fn(&Diagnosis) -> String| ds.iter().map(f).collect::<Vec<String>>();
    let num = |f: &dyn Fn(&Diagnosis) -> Option<f64>| {
        PyArray1::from_vec(py, ds.iter().map(|d| f(d).unwrap_or(f64::NAN)).collect())
    };
    out.set_item("operation_id", text(&|d| d.operation_id.clone()))?;
    out.set_item("door_id", text(&|d| d.door_id.clone()))?;
    out.set_item("profile_s", num(&|d| Some(d.profile_s)))?;
    out.set_item("verdict", text(&|d| d.verdict.as_str().to_string()))?;
    out.set_item("class", text(&|d| d.class.clone()))?;
    out.set_item("method", text(&|d| d.method.clone()))?;
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        out.set_item(*name, num(&|d| d.params.map(|p| p.to_array()[k])))?;
    }
    for (k, name) in OperationParams::NAMES.iter().enumerate() {
        out.set_item(format!("R_{name}"), num(&|d| d.offsets.map(|o| o[k])))?;
    }
    out.set_item("spe", num(&|d| d.spe))?;
    out.set_item("t2", num(&|d| d.t2))?;
    out.set_item("phi", num(&|d| d.phi))?;
    out.set_item("spe_limit", num(&|d| Some(d.limits.spe)))?;
    out.set_item("t2_limit", num(&|d| Some(d.limits.t2)))?;
    out.set_item("phi_limit", num(&|d| Some(d.limits.phi)))?;
    out.set_item(
        "top_contributor",
        text(&|d| d.top_contributor.clone().unwrap_or_default()),
    )?;
    out.set_item("rules", text(&|d| d.rules.join(" | ")))?;
    out.set_item("reason", text(&|d| d.reason.clone().unwrap_or_default()))?;
    Ok(out)
}
