//! `simulate(...)`: operations of the test rig (the physical door simulator), in memory,
//! the same as `doorwatch simulate` writes with the same settings and seed.

use crate::data::Operation;
use crate::errors::lib_err;
use doorwatch::sim::{
    PlanOptions, SimConfig, Simulator, door_ids, operation_seed, parse_duration, parse_mix,
    parse_severity,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

/// A `ValueError` naming the argument.
fn arg(name: &'static str) -> impl Fn(String) -> PyErr {
    move |e| PyValueError::new_err(format!("{name}: {e}"))
}

/// The most operations one `simulate` call makes (they are held in memory).
pub const MAX_SIMULATE_OPERATIONS: usize = 100_000;

/// Simulates `operations` door operations (an opening and a closing stroke each) on
/// all cores without the GIL; the same operations, bit for bit, as
/// `doorwatch simulate -n N --seed S ...` writes. The settings are its flags:
/// `profiles` (s), `mix` (`"normal=1,roller=1,nut=1"`), `severity` (`"1"` or
/// `"0.5..1"`), `doors` (a number or comma-separated ids), `door_prefix`,
/// `sample_period` (`"1ms"`, `"256us"`, seconds), `no_noise`, `spread`, `shuffle`
/// (False = `--grouped`), `config` (the TOML text of `--config`).
#[pyfunction]
#[pyo3(signature = (operations=120, *, seed=1, profiles=None, mix=None, severity="1", doors="1", door_prefix="T01-D", sample_period=None, no_noise=false, spread=None, shuffle=true, config=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    py: Python<'_>,
    operations: usize,
    seed: u64,
    profiles: Option<Vec<f64>>,
    mix: Option<&str>,
    severity: &str,
    doors: &str,
    door_prefix: &str,
    sample_period: Option<&str>,
    no_noise: bool,
    spread: Option<f64>,
    shuffle: bool,
    config: Option<&str>,
) -> PyResult<Vec<Operation>> {
    if operations == 0 || operations > MAX_SIMULATE_OPERATIONS {
        return Err(PyValueError::new_err(format!(
            "operations: {operations}, expected 1 to {MAX_SIMULATE_OPERATIONS}"
        )));
    }
    let mut cfg = match config {
        Some(text) => SimConfig::from_toml(text).map_err(lib_err)?,
        None => SimConfig::default(),
    };
    if let Some(t) = sample_period {
        cfg.sensors.sample_period_s = parse_duration(t).map_err(arg("sample_period"))?;
    }
    if let Some(f) = spread {
        cfg.variation.spread = f;
    }
    if no_noise {
        cfg.sensors.current_noise_a = 0.0;
        cfg.sensors.current_lsb_a = 0.0;
        cfg.sensors.voltage_noise_v = 0.0;
        cfg.sensors.voltage_lsb_v = 0.0;
    }
    let defaults = PlanOptions::default();
    let plan = PlanOptions {
        operations,
        profiles: profiles.unwrap_or(defaults.profiles),
        mix: match mix {
            Some(m) => parse_mix(m).map_err(arg("mix"))?,
            None => defaults.mix,
        },
        severity: parse_severity(severity).map_err(arg("severity"))?,
        doors: door_ids(doors, door_prefix).map_err(arg("doors"))?,
        seed,
        shuffle,
    };
    let sim = Simulator::new(cfg).map_err(lib_err)?;
    for p in &plan.profiles {
        doorwatch::sim::Profile::new(&sim.config().edcu, sim.config().door.stroke_m, *p)
            .map_err(|e| PyValueError::new_err(format!("profiles: {p}: {e}")))?;
    }
    let specs = plan.build().map_err(lib_err)?;
    let ops: Result<Vec<_>, _> = py.detach(|| {
        (0..specs.len())
            .into_par_iter()
            .map(|k| {
                sim.simulate_operation(&specs[k], operation_seed(seed, k as u64))
                    .map(|(op, _, _)| op)
            })
            .collect()
    });
    Ok(ops
        .map_err(lib_err)?
        .into_iter()
        .map(|inner| Operation { inner })
        .collect())
}
