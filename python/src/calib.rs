//! Calibration on arrays, compensation of N rows, the stability analysis.

use nalgebra::{UnitQuaternion, Vector3};
use numpy::{PyArray2, PyReadonlyArray2};
use peghole_admittance::stability::{self, LoopParams};
use peghole_ft_calib::{Calibration, FitOptions, Model, Sample, SampleSet, Wrench};
use pyo3::prelude::*;

use crate::{json_err, os_err, peghole_err, value_err};

/// Rows of an `(N, 6)` C-contiguous float64 array (the Python side has checked shape and NaN).
fn rows6(array: &PyReadonlyArray2<'_, f64>, name: &str) -> PyResult<Vec<[f64; 6]>> {
    let view = array.as_array();
    if view.ncols() != 6 {
        return Err(value_err(format!(
            "{name} must have shape (N, 6), got {:?}",
            view.shape()
        )));
    }
    let mut rows = Vec::with_capacity(view.nrows());
    for (i, row) in view.rows().into_iter().enumerate() {
        let r = [row[0], row[1], row[2], row[3], row[4], row[5]];
        if !r.iter().all(|v| v.is_finite()) {
            return Err(value_err(format!(
                "{name} row {i} holds a non-finite value: {r:?}"
            )));
        }
        rows.push(r);
    }
    Ok(rows)
}

/// The flange rotation of a UR pose row `[x, y, z, rx, ry, rz]` (rotation vector, rad).
fn rotation(pose: &[f64; 6]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(Vector3::new(pose[3], pose[4], pose[5]))
}

fn model(name: &str) -> PyResult<Model> {
    match name {
        "auto" => Ok(Model::Auto),
        "paper" => Ok(Model::Paper),
        "full" => Ok(Model::Full),
        other => Err(value_err(format!(
            "model must be \"auto\", \"paper\" or \"full\", got {other:?}"
        ))),
    }
}

/// Fits the calibration; returns the report as the CLI's `calibrate --json` text.
#[pyfunction]
#[pyo3(signature = (poses, wrenches, model_name, robust))]
fn calibrate_json(
    py: Python<'_>,
    poses: PyReadonlyArray2<'_, f64>,
    wrenches: PyReadonlyArray2<'_, f64>,
    model_name: &str,
    robust: bool,
) -> PyResult<String> {
    let poses = rows6(&poses, "poses")?;
    let wrenches = rows6(&wrenches, "wrenches")?;
    if poses.len() != wrenches.len() {
        return Err(value_err(format!(
            "poses and wrenches must have the same number of rows, got {} and {}",
            poses.len(),
            wrenches.len()
        )));
    }
    let options = FitOptions {
        model: model(model_name)?,
        robust,
        ..FitOptions::default()
    };
    py.detach(|| {
        let mut set = SampleSet::with_capacity(poses.len());
        for (i, (pose, wrench)) in poses.iter().zip(&wrenches).enumerate() {
            set.push(&Sample {
                base_from_flange_rotation: rotation(pose),
                wrench_raw_in_sensor: Wrench::from_array(*wrench),
            })
            .map_err(|e| value_err(format!("sample {i}: {}", crate::chain(&e))))?;
        }
        let report = peghole_ft_calib::fit_set(&set, &options)
            .map_err(|e| peghole_err("calibration failed", &e))?;
        serde_json::to_string(&report).map_err(json_err)
    })
}

/// A sensor calibration: bias, tool weight and centroid, mounting rotation, gravity direction.
#[pyclass(module = "peghole._peghole", name = "Calibration", frozen)]
pub struct PyCalibration {
    pub(crate) inner: Calibration,
}

#[pymethods]
impl PyCalibration {
    /// Parses a calibration's JSON (a `calibrate -o` file, or a report's text).
    #[staticmethod]
    fn from_json(text: &str) -> PyResult<Self> {
        let inner: Calibration = serde_json::from_str(text)
            .map_err(|e| value_err(format!("invalid calibration JSON: {e}")))?;
        Ok(Self { inner })
    }

    /// Reads the file `peghole calibrate -o FILE` wrote.
    #[staticmethod]
    fn load(path: std::path::PathBuf) -> PyResult<Self> {
        let text = std::fs::read_to_string(&path)
            .map_err(|e| os_err(format!("reading calibration {}: {e}", path.display())))?;
        serde_json::from_str(&text)
            .map(|inner| Self { inner })
            .map_err(|e| value_err(format!("invalid calibration {}: {e}", path.display())))
    }

    /// The calibration as JSON (the `calibration` of a report).
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.inner).map_err(json_err)
    }

    /// Compensated wrenches `(N, 6)` from flange poses `(N, 6)` and raw readings `(N, 6)`.
    fn compensate<'py>(
        &self,
        py: Python<'py>,
        poses: PyReadonlyArray2<'py, f64>,
        wrenches: PyReadonlyArray2<'py, f64>,
    ) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let poses = rows6(&poses, "poses")?;
        let wrenches = rows6(&wrenches, "wrenches")?;
        if poses.len() != wrenches.len() {
            return Err(value_err(format!(
                "poses and wrenches must have the same number of rows, got {} and {}",
                poses.len(),
                wrenches.len()
            )));
        }
        let out: Vec<Vec<f64>> = py.detach(|| {
            poses
                .iter()
                .zip(&wrenches)
                .map(|(p, w)| {
                    self.inner
                        .compensate(&Wrench::from_array(*w), &rotation(p))
                        .to_array()
                        .to_vec()
                })
                .collect()
        });
        if out.is_empty() {
            return Ok(PyArray2::zeros(py, [0, 6], false));
        }
        PyArray2::from_vec2(py, &out).map_err(|e| value_err(e.to_string()))
    }

    /// Tool mass, kg.
    #[getter]
    fn mass_kg(&self) -> f64 {
        self.inner.mass_kg()
    }

    /// Mounting angle θ of the sensor about the flange z axis, rad.
    #[getter]
    fn mounting_angle_rad(&self) -> f64 {
        self.inner.mounting_angle_rad()
    }
}

/// The closed-loop stability report of one admittance axis, as `stability --json` text.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn stability_json(
    py: Python<'_>,
    m: f64,
    b: f64,
    k_env: f64,
    t_r: f64,
    t_d: f64,
    t_f: f64,
    model_name: &str,
) -> PyResult<String> {
    let model: stability::Model = model_name
        .parse()
        .map_err(|e: stability::StabilityError| value_err(crate::chain(&e)))?;
    let params =
        LoopParams::new(m, b, k_env, t_r, t_d, t_f).map_err(|e| value_err(crate::chain(&e)))?;
    py.detach(|| serde_json::to_string(&stability::analyze(model, &params)).map_err(json_err))
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(calibrate_json, m)?)?;
    m.add_function(wrap_pyfunction!(stability_json, m)?)?;
    m.add_class::<PyCalibration>()?;
    Ok(())
}
