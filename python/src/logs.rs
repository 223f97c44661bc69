//! The run log's cycles as arrays.

use std::path::PathBuf;

use numpy::{PyArray1, PyArray2};
use peghole_log::read::LogFile;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::{os_err, peghole_err};

/// `path`'s cycle records as a dict of arrays (one row per cycle), with the phase names and
/// whether the file was cut off (a killed run: every complete chunk is read).
#[pyfunction]
fn read_log<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    if !path.exists() {
        return Err(os_err(format!("no log file {}", path.display())));
    }
    let (records, phase_names, truncated) = py.detach(|| {
        let file = LogFile::open(&path)
            .map_err(|e| peghole_err(&format!("reading the log {}", path.display()), &e))?;
        let records = file
            .cycles()
            .map_err(|e| peghole_err(&format!("reading the cycles of {}", path.display()), &e))?;
        let names = file
            .phase_names()
            .map_err(|e| peghole_err(&format!("reading the phases of {}", path.display()), &e))?;
        Ok::<_, PyErr>((records, names, file.truncation().is_some()))
    })?;
    let rows6 = |f: fn(&peghole_log::CycleRecord) -> [f64; 6]| -> Vec<Vec<f64>> {
        records.iter().map(|r| f(r).to_vec()).collect()
    };
    let array2 = |rows: Vec<Vec<f64>>, cols: usize| -> PyResult<Bound<'py, PyArray2<f64>>> {
        if rows.is_empty() {
            Ok(PyArray2::zeros(py, [0, cols], false))
        } else {
            PyArray2::from_vec2(py, &rows).map_err(|e| crate::value_err(e.to_string()))
        }
    };
    let out = PyDict::new(py);
    out.set_item(
        "cycle",
        PyArray1::from_vec(py, records.iter().map(|r| r.cycle).collect()),
    )?;
    out.set_item(
        "time_s",
        PyArray1::from_vec(py, records.iter().map(|r| r.time_s).collect()),
    )?;
    out.set_item(
        "phase",
        PyArray1::from_vec(py, records.iter().map(|r| r.phase).collect()),
    )?;
    out.set_item(
        "wrench_raw_in_sensor",
        array2(rows6(|r| r.wrench_raw_in_sensor), 6)?,
    )?;
    out.set_item(
        "wrench_ext_in_sensor",
        array2(rows6(|r| r.wrench_ext_in_sensor), 6)?,
    )?;
    out.set_item("wrench_filtered", array2(rows6(|r| r.wrench_filtered), 6)?)?;
    out.set_item(
        "twist_cmd_in_base",
        array2(rows6(|r| r.twist_cmd_in_base), 6)?,
    )?;
    out.set_item(
        "base_from_flange",
        array2(
            records
                .iter()
                .map(|r| r.base_from_flange.to_vec())
                .collect(),
            7,
        )?,
    )?;
    out.set_item(
        "depth_m",
        PyArray1::from_vec(py, records.iter().map(|r| r.depth_m).collect()),
    )?;
    out.set_item("phase_names", phase_names)?;
    out.set_item("truncated", truncated)?;
    Ok(out)
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(read_log, m)?)?;
    Ok(())
}
