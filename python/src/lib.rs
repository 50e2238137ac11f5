//! `doorwatch._doorwatch`: the extension module of the Python package `doorwatch`.
//!
//! Thin bindings over the `doorwatch` library: the data types (`Stroke`, `Operation`,
//! `read_dataset`), the trained model (`train`, `Model`, `Diagnosis`, `Diagnoses`) and the
//! estimator (`estimate`). Library errors become `doorwatch.DoorwatchError` (a subclass
//! of `ValueError`) with the library's message; bad arguments become `ValueError` or
//! `TypeError` naming the argument.

mod data;
mod diagnose;
mod errors;
mod estimate;
mod frame;
mod history;
mod pca;
mod sim;
mod stream;
mod train;

use pyo3::prelude::*;

#[pymodule]
fn _doorwatch(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add(
        "DoorwatchError",
        m.py().get_type::<errors::DoorwatchError>(),
    )?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<data::Stroke>()?;
    m.add_class::<data::Operation>()?;
    m.add_function(wrap_pyfunction!(data::read_dataset, m)?)?;
    m.add_function(wrap_pyfunction!(data::dataset_members, m)?)?;
    m.add_class::<diagnose::Model>()?;
    m.add_class::<diagnose::Diagnosis>()?;
    m.add_class::<diagnose::Diagnoses>()?;
    m.add_class::<history::History>()?;
    m.add_class::<estimate::Estimate>()?;
    m.add_function(wrap_pyfunction!(estimate::estimate, m)?)?;
    m.add_class::<pca::PyPcaModel>()?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(train::train, m)?)?;
    Ok(())
}
