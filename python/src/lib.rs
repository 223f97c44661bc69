//! The `peghole._peghole` extension module: peghole's Rust crates for Python.
//!
//! Every function here takes and returns plain values, numpy arrays or JSON text; the Python
//! package (`python/peghole/`) checks argument shapes, turns JSON into dicts and documents the
//! API. Every call that takes time runs with the GIL released (`Python::detach`).

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;

mod calib;
mod emu;
mod env;
mod logs;
mod sim;

pyo3::create_exception!(
    _peghole,
    PegholeError,
    pyo3::exceptions::PyException,
    "A peghole operation failed (a fit refused, a run that could not start); the message names why."
);

/// `err` and its causes, outermost first, joined as `anyhow` prints them (`a: b: c`).
pub(crate) fn chain(err: &dyn std::error::Error) -> String {
    let mut text = err.to_string();
    let mut source = err.source();
    while let Some(s) = source {
        text.push_str(": ");
        text.push_str(&s.to_string());
        source = s.source();
    }
    text
}

/// A peghole error as `PegholeError` with its whole cause chain.
pub(crate) fn peghole_err(context: &str, err: &dyn std::error::Error) -> PyErr {
    PegholeError::new_err(format!("{context}: {}", chain(err)))
}

/// Bad input as `ValueError`.
pub(crate) fn value_err(message: impl Into<String>) -> PyErr {
    PyValueError::new_err(message.into())
}

/// A JSON encoding failure (an invariant: our report types always encode).
pub(crate) fn json_err(err: serde_json::Error) -> PyErr {
    PyRuntimeError::new_err(format!("cannot encode the result as JSON: {err}"))
}

/// An I/O failure as `OSError`.
pub(crate) fn os_err(message: String) -> PyErr {
    PyOSError::new_err(message)
}

#[pymodule]
fn _peghole(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PegholeError", m.py().get_type::<PegholeError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    calib::register(m)?;
    sim::register(m)?;
    logs::register(m)?;
    env::register(m)?;
    emu::register(m)?;
    Ok(())
}
