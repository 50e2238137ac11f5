//! `_PcaModel`: the library's PCA monitoring model (fit, score, contributions) over 2-D
//! numpy arrays. The scikit-learn-like `doorwatch.PCAMonitor` (doorwatch/pca.py) wraps it.

use crate::errors::lib_err;
use doorwatch::detect::{PcaConfig, PcaModel};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2, PyUntypedArray, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The most cells (rows × columns) of one array given to fit or score (100 M).
pub const MAX_CELLS: usize = 100_000_000;

/// A 2-D float64 array as a row-major Vec and its shape; a `ValueError` naming `what`.
fn matrix(x: &Bound<'_, PyAny>, what: &str) -> PyResult<(Vec<f64>, usize, usize)> {
    let bad = |m: String| PyValueError::new_err(format!("{what}: {m}"));
    let a: PyReadonlyArray2<'_, f64> = match x.cast::<PyArray2<f64>>() {
        Ok(a) => a.try_readonly().map_err(|e| bad(e.to_string()))?,
        Err(_) => {
            return Err(match x.cast::<PyUntypedArray>() {
                Ok(u) => bad(format!(
                    "expected a 2-D float64 array, found a {}-D array of {}",
                    u.ndim(),
                    u.dtype()
                )),
                Err(_) => bad("expected a 2-D float64 numpy array".into()),
            });
        }
    };
    let (n, m) = (a.shape()[0], a.shape()[1]);
    if n.checked_mul(m).is_none_or(|c| c > MAX_CELLS) {
        return Err(bad(format!(
            "{n} × {m} values, at most {MAX_CELLS} accepted"
        )));
    }
    // `iter()` walks in logical (row-major) order whatever the strides.
    Ok((a.as_array().iter().copied().collect(), n, m))
}

fn parse<T: std::str::FromStr<Err = String>>(name: &str, v: &str) -> PyResult<T> {
    v.parse()
        .map_err(|e: String| PyValueError::new_err(format!("{name}: {e}")))
}

/// The statistics (N × 3) and the flags (N × 4) of scored rows.
type Scored<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<bool>>);

/// A fitted PCA monitoring model (internal: use `doorwatch.PCAMonitor`).
#[pyclass(module = "doorwatch", frozen, name = "_PcaModel")]
pub struct PyPcaModel {
    inner: PcaModel,
}

#[pymethods]
impl PyPcaModel {
    /// Fits on the rows of `x` (N × m healthy observations) named `names`.
    #[staticmethod]
    #[pyo3(signature = (x, names, *, components, alpha, spe_limit, t2_limit, rule, zero_variance))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        x: &Bound<'_, PyAny>,
        names: Vec<String>,
        components: &str,
        alpha: f64,
        spe_limit: &str,
        t2_limit: &str,
        rule: &str,
        zero_variance: &str,
    ) -> PyResult<Self> {
        let (data, _, m) = matrix(x, "X")?;
        if names.len() != m {
            return Err(PyValueError::new_err(format!(
                "feature_names: {} names for {m} columns",
                names.len()
            )));
        }
        let cfg = PcaConfig {
            components: parse("components", components)?,
            alpha,
            spe_limit: parse("spe_limit", spe_limit)?,
            t2_limit: parse("t2_limit", t2_limit)?,
            rule: parse("rule", rule)?,
            zero_variance: parse("zero_variance", zero_variance)?,
            ..PcaConfig::default()
        };
        let inner = py.detach(|| cfg.fit(&data, &names)).map_err(lib_err)?;
        Ok(Self { inner })
    }

    /// Parses a model from its JSON (`doorwatch pca fit --out`).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        if text.len() > crate::diagnose::MAX_MODEL_JSON_BYTES {
            return Err(PyValueError::new_err("PCA model JSON too large"));
        }
        Ok(Self {
            inner: PcaModel::from_json(text).map_err(lib_err)?,
        })
    }

    fn to_json(&self) -> String {
        self.inner.to_json()
    }

    /// Scores the rows of `x`: (stats N × 3 [spe, t2, phi], flags N × 4 [spe_exceeded,
    /// t2_exceeded, phi_exceeded, fault]).
    fn score<'py>(&self, py: Python<'py>, x: &Bound<'py, PyAny>) -> PyResult<Scored<'py>> {
        let (data, n, m) = matrix(x, "X")?;
        self.check_width(m)?;
        let stats = py
            .detach(|| self.inner.score_batch(&data))
            .map_err(lib_err)?;
        let mut s = Vec::with_capacity(n * 3);
        let mut f = Vec::with_capacity(n * 4);
        for st in &stats {
            s.extend([st.spe, st.t2, st.phi]);
            f.extend([st.spe_exceeded, st.t2_exceeded, st.phi_exceeded, st.fault]);
        }
        Ok((
            PyArray1::from_vec(py, s).reshape([n, 3])?,
            PyArray1::from_vec(py, f).reshape([n, 4])?,
        ))
    }

    /// Contributions of the rows of `x`: a dict of N × k arrays `spe`, `spe_rbc`,
    /// `t2_rbc`, `phi_rbc` (k = the model's variables), `top` (index per row) and
    /// `basis` (list of str).
    fn contributions<'py>(
        &self,
        py: Python<'py>,
        x: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let (data, n, m) = matrix(x, "X")?;
        self.check_width(m)?;
        let scores = py
            .detach(|| self.inner.score_batch_full(&data))
            .map_err(lib_err)?;
        let k = self.inner.variables().len();
        let out = PyDict::new(py);
        type Pick = fn(&doorwatch::detect::Contributions) -> &Vec<f64>;
        let picks: [(&str, Pick); 4] = [
            ("spe", |c| &c.spe),
            ("spe_rbc", |c| &c.spe_rbc),
            ("t2_rbc", |c| &c.t2_rbc),
            ("phi_rbc", |c| &c.phi_rbc),
        ];
        for (name, pick) in picks {
            let v: Vec<f64> = scores
                .iter()
                .flat_map(|s| pick(&s.contributions).iter().copied())
                .collect();
            out.set_item(name, PyArray1::from_vec(py, v).reshape([n, k])?)?;
        }
        let top: Vec<i64> = scores
            .iter()
            .map(|s| i64::try_from(s.contributions.top).unwrap_or(-1))
            .collect();
        out.set_item("top", PyArray1::from_vec(py, top))?;
        let basis: Vec<&str> = scores
            .iter()
            .map(|s| s.contributions.basis.as_str())
            .collect();
        out.set_item("basis", basis)?;
        Ok(out)
    }

    #[getter]
    fn input_variables(&self) -> Vec<String> {
        self.inner.input_variables().to_vec()
    }
    #[getter]
    fn variables(&self) -> Vec<String> {
        self.inner.variables().to_vec()
    }
    #[getter]
    fn n_train(&self) -> usize {
        self.inner.n_train()
    }
    #[getter]
    fn mean<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.mean())
    }
    #[getter]
    fn std<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.std())
    }
    #[getter]
    fn eigenvalues<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.eigenvalues())
    }
    #[getter]
    fn cumulative_variance<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, self.inner.cumulative_variance())
    }
    /// All eigenvectors as rows (k × k), row j for eigenvalue j.
    #[getter]
    fn loadings<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let l = self.inner.loadings();
        PyArray2::from_vec2(py, l).map_err(|e| PyValueError::new_err(e.to_string()))
    }
    #[getter]
    fn components(&self) -> usize {
        self.inner.components()
    }
    /// (spe, t2, phi) limits.
    #[getter]
    fn limits(&self) -> (f64, f64, f64) {
        let l = self.inner.limits();
        (l.spe, l.t2, l.phi)
    }
    #[getter]
    fn rule(&self) -> &'static str {
        self.inner.rule().as_str()
    }
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings().to_vec()
    }
    /// Variables dropped for zero variance: (name, value).
    #[getter]
    fn dropped(&self) -> Vec<(String, f64)> {
        self.inner
            .dropped()
            .iter()
            .map(|d| (d.name.clone(), d.value))
            .collect()
    }
}

impl PyPcaModel {
    fn check_width(&self, m: usize) -> PyResult<()> {
        let w = self.inner.input_variables().len();
        if m != w {
            return Err(PyValueError::new_err(format!(
                "X has {m} columns, the model was fitted on {w} ({})",
                self.inner.input_variables().join(", ")
            )));
        }
        Ok(())
    }
}
