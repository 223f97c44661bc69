//! Scenarios, the simulated insertion and the sweep (their JSON is peghole-scenario's, as the
//! CLI's).

use std::path::PathBuf;

use peghole_ft_calib::{Calibration, FitOptions};
use peghole_scenario::{
    CalibSimOptions, CalibrationSummary, InsertSummary, Scenario, SweepBound, SweepRanges,
    SweepRun, SweepSummary, calib_sim, run_sim_insertion, sweep_run,
};
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::{json_err, os_err, peghole_err, value_err};

/// A scenario: `[cell]`, `[sim]`, `[controller]`, `[task]` (see `peghole insert --print-scenario`).
#[pyclass(module = "peghole._peghole", name = "Scenario")]
#[derive(Clone)]
pub struct PyScenario {
    pub(crate) inner: Scenario,
}

fn scenario_err(context: &str, e: &peghole_scenario::ScenarioError) -> PyErr {
    value_err(format!("{context}: {}", crate::chain(e)))
}

/// The table at `path`'s parent and the last key, creating nothing.
fn lookup<'a>(root: &'a mut toml::Value, path: &str) -> PyResult<&'a mut toml::Value> {
    let mut node = root;
    for key in path.split('.') {
        node = match node {
            toml::Value::Table(table) => table.get_mut(key),
            toml::Value::Array(items) => key.parse::<usize>().ok().and_then(|i| items.get_mut(i)),
            _ => None,
        }
        .ok_or_else(|| {
            pyo3::exceptions::PyKeyError::new_err(format!(
                "scenario has no key {path:?} (at {key:?}); see Scenario.default().to_toml()"
            ))
        })?;
    }
    Ok(node)
}

impl PyScenario {
    fn value(&self) -> PyResult<toml::Value> {
        let text = self
            .inner
            .to_toml()
            .map_err(|e| scenario_err("encoding the scenario", &e))?;
        toml::from_str(&text).map_err(|e| value_err(format!("re-reading the scenario: {e}")))
    }
}

#[pymethods]
impl PyScenario {
    /// The built-in scenario (`peghole insert --sim --print-scenario`).
    #[staticmethod]
    fn default() -> Self {
        Self {
            inner: Scenario::default(),
        }
    }

    /// Reads a scenario file (TOML); unknown keys are errors.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        if !path.exists() {
            return Err(os_err(format!("no scenario file {}", path.display())));
        }
        Scenario::load(&path)
            .map(|inner| Self { inner })
            .map_err(|e| scenario_err(&format!("loading {}", path.display()), &e))
    }

    /// Parses a scenario from TOML text.
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        Scenario::from_toml_str(text)
            .map(|inner| Self { inner })
            .map_err(|e| scenario_err("parsing the scenario", &e))
    }

    /// The scenario as TOML text.
    fn to_toml(&self) -> PyResult<String> {
        self.inner
            .to_toml()
            .map_err(|e| scenario_err("encoding the scenario", &e))
    }

    /// The value at a dotted key (`"sim.contact.friction"`), as JSON text.
    fn get_json(&self, key: &str) -> PyResult<String> {
        let mut value = self.value()?;
        let node = lookup(&mut value, key)?;
        serde_json::to_string(node).map_err(json_err)
    }

    /// Sets the value at a dotted key from JSON text; the whole scenario is checked again.
    fn set_json(&mut self, key: &str, json: &str) -> PyResult<()> {
        let mut value = self.value()?;
        let new: toml::Value = serde_json::from_str(json)
            .map_err(|e| value_err(format!("{key}: cannot be a scenario value: {e}")))?;
        let node = lookup(&mut value, key)?;
        let same_kind = std::mem::discriminant(node) == std::mem::discriminant(&new)
            || matches!(
                (&*node, &new),
                (toml::Value::Float(_), toml::Value::Integer(_))
            );
        if !same_kind {
            return Err(value_err(format!(
                "{key} holds a {}, got a {}",
                node.type_str(),
                new.type_str()
            )));
        }
        *node = match (&*node, new) {
            (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
            (_, v) => v,
        };
        let text = toml::to_string(&value).map_err(|e| value_err(format!("{key}: {e}")))?;
        self.inner = Scenario::from_toml_str(&text)
            .map_err(|e| scenario_err(&format!("setting {key}"), &e))?;
        Ok(())
    }

    /// Writes the scenario as TOML to `path`.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        let text = self.to_toml()?;
        std::fs::write(&path, text)
            .map_err(|e| os_err(format!("cannot write {}: {e}", path.display())))
    }
}

/// The simulated calibration every simulated run compensates with (as `insert --sim` and
/// `sweep --sim` do): the pose plan driven in a fresh cell seeded `seed`.
pub(crate) fn simulated_calibration(
    scenario: &Scenario,
    seed: u64,
) -> PyResult<peghole_scenario::SimCalibration> {
    let mut sim = peghole_sim::Sim::new(&scenario.sim_config(), seed)
        .map_err(|e| peghole_err("building the simulated cell", &e))?;
    calib_sim::calibrate(
        &mut sim,
        &CalibSimOptions::default(),
        &FitOptions::default(),
        |_, _| {},
    )
    .map_err(|e| peghole_err("simulated calibration", &e))
}

/// One simulated insertion; the summary as `insert --sim --json --no-log` prints it.
#[pyfunction]
#[pyo3(signature = (scenario, seed, calibration=None))]
fn insert_sim_json(
    py: Python<'_>,
    scenario: &PyScenario,
    seed: u64,
    calibration: Option<&crate::calib::PyCalibration>,
) -> PyResult<String> {
    let scenario = scenario.inner.clone();
    let file_calibration: Option<Calibration> = calibration.map(|c| c.inner.clone());
    py.detach(move || {
        let (calibration, summary) = match file_calibration {
            Some(c) => {
                let summary = CalibrationSummary::given("python".to_owned(), &c);
                (c, summary)
            }
            None => {
                let s = simulated_calibration(&scenario, seed)?;
                let summary = CalibrationSummary::simulated(&s);
                (s.report.calibration, summary)
            }
        };
        let run = run_sim_insertion(&scenario, seed, &calibration, &mut (), None)
            .map_err(|e| peghole_err("insertion aborted", &e))?;
        let out = InsertSummary::<()>::new(
            "insert --sim",
            &run.report,
            Some(&run.diagnostics),
            summary,
            None,
            seed,
        );
        serde_json::to_string(&out).map_err(json_err)
    })
}

/// `peghole sweep --sim --json` for a base scenario: the runs and the summary, as JSON text.
/// The ranges are checked by peghole-scenario's `SweepRanges::new`, as the CLI's flags are;
/// a bad one raises `ValueError` naming the keyword argument.
#[pyfunction]
#[pyo3(signature = (
    scenario, n, seed, lateral_max_mm, tilt_max_deg, friction_min, friction_max,
    stiffness_n_per_m=None, clearance_um=None, tool_mass_kg=None,
))]
#[allow(clippy::too_many_arguments)]
fn sweep_json(
    py: Python<'_>,
    scenario: &PyScenario,
    n: usize,
    seed: u64,
    lateral_max_mm: f64,
    tilt_max_deg: f64,
    friction_min: f64,
    friction_max: f64,
    stiffness_n_per_m: Option<[f64; 2]>,
    clearance_um: Option<[f64; 2]>,
    tool_mass_kg: Option<[f64; 2]>,
) -> PyResult<String> {
    if n == 0 {
        return Err(value_err("n must be at least 1"));
    }
    let ranges = SweepRanges::new(
        lateral_max_mm,
        tilt_max_deg,
        [friction_min, friction_max],
        stiffness_n_per_m,
        clearance_um,
        tool_mass_kg,
    )
    .map_err(|e| value_err(e.message(SweepBound::argument)))?;
    let base = scenario.inner.clone();
    py.detach(move || {
        // As `peghole sweep` does: its cell is built from the `[sim]` table as it stands.
        let mut sim = peghole_sim::Sim::new(&base.sim, seed)
            .map_err(|e| peghole_err("building the simulated cell", &e))?;
        let calibration = calib_sim::calibrate(
            &mut sim,
            &CalibSimOptions::default(),
            &FitOptions::default(),
            |_, _| {},
        )
        .map_err(|e| peghole_err("simulated calibration", &e))?
        .report
        .calibration;
        // As the CLI's `wall_time_s`: the runs, not the calibration before them.
        let started = std::time::Instant::now();
        let runs: Vec<PyResult<SweepRun>> = (0..n)
            .into_par_iter()
            .map(|index| {
                sweep_run(&base, &ranges, &calibration, seed, index)
                    .map_err(|e| crate::PegholeError::new_err(crate::chain(&e)))
            })
            .collect();
        let runs = runs.into_iter().collect::<PyResult<Vec<_>>>()?;
        let summary = SweepSummary::new(
            &base,
            seed,
            runs,
            Some(started.elapsed().as_secs_f64()),
            Some(rayon::current_num_threads()),
            None,
        );
        serde_json::to_string(&summary).map_err(json_err)
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_function(wrap_pyfunction!(insert_sim_json, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_json, m)?)?;
    Ok(())
}
