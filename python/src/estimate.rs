//! `estimate(stroke, ...)`: J, α, β of one stroke (LIF + least squares).

use crate::data::Stroke;
use crate::errors::lib_err;
use doorwatch::estimate::{EstimateConfig, Estimator, Scratch, Solver, Window};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The estimate of one stroke: `J` (kg·m², per unit torque constant when
/// `torque_constant=1`), `alpha`, `beta`, their standard errors, `identifiable`, and the
/// estimator's diagnostics (`diagnostics()`): the values `doorwatch estimate` prints.
#[pyclass(module = "doorwatch", frozen)]
pub struct Estimate {
    inner: doorwatch::estimate::StrokeEstimate,
}

#[pymethods]
impl Estimate {
    /// Inertia J.
    #[getter(J)]
    fn j(&self) -> f64 {
        self.inner.params.j
    }
    /// Viscous friction α.
    #[getter]
    fn alpha(&self) -> f64 {
        self.inner.params.alpha
    }
    /// Coulomb friction β.
    #[getter]
    fn beta(&self) -> f64 {
        self.inner.params.beta
    }
    /// Standard error of J (block sandwich).
    #[getter(se_J)]
    fn se_j(&self) -> f64 {
        self.inner.diagnostics.se_j
    }
    #[getter]
    fn se_alpha(&self) -> f64 {
        self.inner.diagnostics.se_alpha
    }
    #[getter]
    fn se_beta(&self) -> f64 {
        self.inner.diagnostics.se_beta
    }
    /// True when the window identifies the three parameters (condition ≤ max_condition).
    #[getter]
    fn identifiable(&self) -> bool {
        self.inner.diagnostics.identifiable
    }
    /// The diagnostics as a dict: rows, residual_rms, r2, condition, lif_window,
    /// sample_period_s, start_s, end_s, solver, window, orientation, peak_speed, segments.
    fn diagnostics<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = &self.inner.diagnostics;
        let out = PyDict::new(py);
        out.set_item("rows", d.rows)?;
        out.set_item("residual_rms", d.residual_rms)?;
        out.set_item("r2", d.r2)?;
        out.set_item("condition", d.condition)?;
        out.set_item("identifiable", d.identifiable)?;
        out.set_item("lif_window", d.lif_window)?;
        out.set_item("sample_period_s", d.sample_period_s)?;
        out.set_item("start_s", d.start_s)?;
        out.set_item("end_s", d.end_s)?;
        out.set_item("solver", d.solver.as_str())?;
        out.set_item("window", d.window.to_string())?;
        out.set_item("orientation", d.orientation)?;
        out.set_item("peak_speed", d.peak_speed)?;
        out.set_item("segments", d.segments)?;
        Ok(out)
    }
    fn __repr__(&self) -> String {
        let p = &self.inner.params;
        format!(
            "Estimate(J={}, alpha={}, beta={}, identifiable={})",
            p.j,
            p.alpha,
            p.beta,
            if self.inner.diagnostics.identifiable {
                "True"
            } else {
                "False"
            }
        )
    }
}

/// Estimates J, α, β of one stroke. The settings are `doorwatch estimate`'s flags
/// (defaults: the library's; `torque_constant` 1.0 gives parameters per unit torque
/// constant). A stroke that cannot be estimated raises `DoorwatchError` with the reason.
#[pyfunction]
#[pyo3(signature = (stroke, *, torque_constant=1.0, window="whole", solver="ls", lif_window=None, lif_span_s=None, forgetting=None, max_condition=None))]
#[allow(clippy::too_many_arguments)]
pub fn estimate(
    py: Python<'_>,
    stroke: &Stroke,
    torque_constant: f64,
    window: &str,
    solver: &str,
    lif_window: Option<usize>,
    lif_span_s: Option<f64>,
    forgetting: Option<f64>,
    max_condition: Option<f64>,
) -> PyResult<Estimate> {
    let mut cfg = EstimateConfig {
        torque_constant,
        ..EstimateConfig::default()
    };
    cfg.window = window
        .parse::<Window>()
        .map_err(|e| PyValueError::new_err(format!("window: {e}")))?;
    cfg.solver = solver
        .parse::<Solver>()
        .map_err(|e| PyValueError::new_err(format!("solver: {e}")))?;
    if lif_window.is_some() {
        cfg.lif_window = lif_window;
    }
    if let Some(v) = lif_span_s {
        cfg.lif_span_s = v;
    }
    if let Some(v) = forgetting {
        cfg.forgetting = v;
    }
    if let Some(v) = max_condition {
        cfg.max_condition = v;
    }
    let est = Estimator::new(cfg).map_err(lib_err)?;
    let r = py
        .detach(|| est.estimate(&stroke.inner, &mut Scratch::new()))
        .map_err(lib_err)?;
    Ok(Estimate { inner: r })
}
