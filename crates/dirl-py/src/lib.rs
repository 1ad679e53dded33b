//! `dirl._core`: the thin PyO3 binding of the dirl crates. Each module here only converts
//! between Python and Rust types and registers classes; the logic lives in the pure Rust crates.

use pyo3::prelude::*;

mod debug;
mod errors;
mod replay;
mod sim;

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    sim::register(m)?;
    replay::register(m)?;
    debug::register(m)?;
    Ok(())
}
