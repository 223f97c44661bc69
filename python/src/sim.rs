//! Scenarios, the simulated insertion and the sweep's runs.

use std::path::PathBuf;

use peghole_ft_calib::{Calibration, FitOptions};
use peghole_log::LogSink;
use peghole_scenario::{CalibSimOptions, Scenario, calib_sim, run_sim_insertion};
use peghole_spatial::pose_array;
use pyo3::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;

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

/// `insert --sim --json --no-log`'s summary (same fields; `log` is null).
#[derive(Serialize)]
struct Summary {
    command: &'static str,
    success: bool,
    outcome: &'static str,
    failure: Option<String>,
    final_depth_m: f64,
    final_tip_depth_m: f64,
    surface_depth_m: Option<f64>,
    search_time_s: f64,
    true_depth_m: Option<f64>,
    max_force_n: f64,
    max_force_time_s: f64,
    final_force_n: f64,
    max_torque_at_tip_nm: f64,
    final_tilt_deg: Option<f64>,
    max_penetration_m: Option<f64>,
    phases: Vec<peghole_task::PhaseSpan>,
    sim_time_s: f64,
    wall_time_s: f64,
    realtime_factor: f64,
    steps: u64,
    seed: u64,
    calibration: CalibrationSummary,
    log: Option<()>,
    final_pose_bits: [u64; 7],
}

#[derive(Serialize)]
struct CalibrationSummary {
    source: String,
    mounting_angle_deg: f64,
    mass_kg: f64,
    true_mounting_angle_deg: Option<f64>,
    true_mass_kg: Option<f64>,
    residual_rms_force_n: Option<f64>,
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
                let summary = CalibrationSummary {
                    source: "python".to_owned(),
                    mounting_angle_deg: c.mounting_angle_rad().to_degrees(),
                    mass_kg: c.mass_kg(),
                    true_mounting_angle_deg: None,
                    true_mass_kg: None,
                    residual_rms_force_n: None,
                };
                (c, summary)
            }
            None => {
                let s = simulated_calibration(&scenario, seed)?;
                let c = s.report.calibration.clone();
                let summary = CalibrationSummary {
                    source: "simulated".to_owned(),
                    mounting_angle_deg: c.mounting_angle_rad().to_degrees(),
                    mass_kg: c.mass_kg(),
                    true_mounting_angle_deg: Some(s.truth.theta_rad.to_degrees()),
                    true_mass_kg: Some(s.truth.mass_kg),
                    residual_rms_force_n: Some(s.report.residual_rms_force_n),
                };
                (c, summary)
            }
        };
        let run = run_sim_insertion(&scenario, seed, &calibration, &mut LogSink::default(), None)
            .map_err(|e| peghole_err("insertion aborted", &e))?;
        let r = &run.report;
        let truth = &run.diagnostics;
        let out = Summary {
            command: "insert --sim",
            success: r.success,
            outcome: r.outcome.name(),
            failure: r.failure.as_ref().map(ToString::to_string),
            final_depth_m: r.final_depth_m,
            final_tip_depth_m: r.final_tip_depth_m,
            surface_depth_m: r.surface_depth_m,
            search_time_s: r.search_time_s,
            true_depth_m: Some(truth.inserted_depth_m),
            max_force_n: r.max_force_n,
            max_force_time_s: r.max_force_time_s,
            final_force_n: r.final_force_n,
            max_torque_at_tip_nm: r.max_torque_at_tip_nm,
            final_tilt_deg: Some(truth.tilt_rad.to_degrees()),
            max_penetration_m: Some(truth.max_penetration_m),
            phases: r.phases.clone(),
            sim_time_s: r.plant_time_s,
            wall_time_s: r.wall_time_s,
            realtime_factor: r.plant_time_s / r.wall_time_s.max(1e-9),
            steps: r.steps,
            seed,
            calibration: summary,
            log: None,
            final_pose_bits: pose_array(&r.final_base_from_flange).map(f64::to_bits),
        };
        serde_json::to_string(&out).map_err(json_err)
    })
}

/// The draw ranges of a sweep (the `peghole sweep` flags).
#[derive(Clone, Copy)]
pub(crate) struct Ranges {
    pub lateral_max_mm: f64,
    pub tilt_max_deg: f64,
    pub friction_min: f64,
    pub friction_max: f64,
}

/// Run `seed`'s scenario exactly as `peghole sweep` draws it (ChaCha8 seeded `seed`).
pub(crate) fn draw(base: &Scenario, ranges: &Ranges, seed: u64) -> (Scenario, f64, f64, f64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let tau = std::f64::consts::TAU;
    let lateral = ranges.lateral_max_mm * 1e-3 * rng.random::<f64>().sqrt();
    let lateral_azimuth = tau * rng.random::<f64>();
    let tilt = ranges.tilt_max_deg.to_radians() * rng.random::<f64>();
    let tilt_azimuth = tau * rng.random::<f64>();
    let friction =
        ranges.friction_min + (ranges.friction_max - ranges.friction_min) * rng.random::<f64>();
    let mut scenario = base.clone();
    scenario.sim.initial.lateral_error_in_base_m = [
        lateral * lateral_azimuth.cos(),
        lateral * lateral_azimuth.sin(),
    ];
    scenario.sim.initial.tilt_rad = tilt;
    scenario.sim.initial.tilt_axis_azimuth_rad = tilt_azimuth;
    scenario.sim.contact.friction = friction;
    (scenario, lateral, tilt, friction)
}

#[derive(Serialize)]
struct RunResult {
    index: usize,
    seed: u64,
    lateral_error_m: f64,
    tilt_deg: f64,
    friction: f64,
    success: bool,
    outcome: &'static str,
    failure: Option<String>,
    max_force_n: f64,
    final_depth_m: f64,
    search_time_s: f64,
    sim_time_s: f64,
    wall_time_s: f64,
}

/// The runs of `peghole sweep --sim` (JSON list, index order) and the worker-thread count.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn sweep_runs_json(
    py: Python<'_>,
    scenario: &PyScenario,
    n: usize,
    seed: u64,
    lateral_max_mm: f64,
    tilt_max_deg: f64,
    friction_min: f64,
    friction_max: f64,
) -> PyResult<(String, usize)> {
    if n == 0 {
        return Err(value_err("n must be at least 1"));
    }
    for (name, value) in [
        ("lateral_max_mm", lateral_max_mm),
        ("tilt_max_deg", tilt_max_deg),
        ("friction_min", friction_min),
        ("friction_max", friction_max),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(value_err(format!(
                "{name} must be finite and >= 0, got {value}"
            )));
        }
    }
    if friction_min > friction_max {
        return Err(value_err(format!(
            "friction_min {friction_min} is larger than friction_max {friction_max}"
        )));
    }
    let ranges = Ranges {
        lateral_max_mm,
        tilt_max_deg,
        friction_min,
        friction_max,
    };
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
        let runs: Vec<PyResult<RunResult>> = (0..n)
            .into_par_iter()
            .map(|index| {
                let seed = seed.wrapping_add(index as u64);
                let (scenario, lateral, tilt, friction) = draw(&base, &ranges, seed);
                let run =
                    run_sim_insertion(&scenario, seed, &calibration, &mut LogSink::default(), None)
                        .map_err(|e| {
                            peghole_err(&format!("sweep run {index} (seed {seed})"), &e)
                        })?;
                let r = &run.report;
                Ok(RunResult {
                    index,
                    seed,
                    lateral_error_m: lateral,
                    tilt_deg: tilt.to_degrees(),
                    friction,
                    success: r.success,
                    outcome: r.outcome.name(),
                    failure: r.failure.as_ref().map(ToString::to_string),
                    max_force_n: r.max_force_n,
                    final_depth_m: r.final_depth_m,
                    search_time_s: r.search_time_s,
                    sim_time_s: r.plant_time_s,
                    wall_time_s: r.wall_time_s,
                })
            })
            .collect();
        let runs = runs.into_iter().collect::<PyResult<Vec<_>>>()?;
        Ok((
            serde_json::to_string(&runs).map_err(json_err)?,
            rayon::current_num_threads(),
        ))
    })
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyScenario>()?;
    m.add_function(wrap_pyfunction!(insert_sim_json, m)?)?;
    m.add_function(wrap_pyfunction!(sweep_runs_json, m)?)?;
    Ok(())
}
