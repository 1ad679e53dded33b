//! Rust errors -> Python exceptions. Track problems raise `dirl.TrackError` (a `ValueError`),
//! bad arguments `ValueError`; the message always names the problem.

use pyo3::create_exception;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use dirl_sim::SimError;

create_exception!(_core, TrackError, PyValueError, "A track file or name that could not be loaded.");

pub fn to_py(e: SimError) -> PyErr {
    match e {
        SimError::Track { .. } => TrackError::new_err(e.to_string()),
        SimError::InvalidArgument(m) => PyValueError::new_err(m),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("TrackError", m.py().get_type::<TrackError>())
}
