//! `_core._debug_panic(where)`: a Rust panic on demand, for tests/test_panics.py only (dirl
//! never calls it). The binding validates every input before it reaches the Rust crates, so
//! there is no natural way to make them panic; this shows what happens if one ever does, in
//! each place a panic could start: the Python thread with the GIL held, the same thread with
//! the GIL released (as every long call runs), a worker thread of a rayon pool (as
//! `VecEnv.step` steps the cars) and rayon's global pool (as `ReplayRing.sample` gathers large
//! batches). In each case PyO3 raises `pyo3_runtime.PanicException` (a `BaseException`, not
//! an `Exception`) in the calling Python thread: rayon carries a worker's panic back to the
//! thread that waits for it, and the release profile unwinds (no `panic = "abort"`).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

const WHERES: [&str; 4] = ["here", "detached", "pool", "global"];

fn boom(where_: &str) -> ! {
    panic!("dirl debug panic ({where_})")
}

#[pyfunction]
#[pyo3(name = "_debug_panic")]
fn debug_panic(py: Python<'_>, r#where: &str) -> PyResult<()> {
    match r#where {
        "here" => boom("here"),
        "detached" => py.detach(|| boom("detached")),
        "pool" => {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(2)
                .thread_name(|i| format!("dirl-debug-{i}"))
                .build()
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            py.detach(|| {
                pool.install(|| {
                    (0..64u32).into_par_iter().for_each(|i| {
                        if i == 37 {
                            boom("pool")
                        }
                    })
                })
            });
            Ok(())
        }
        "global" => {
            let _ = py.detach(|| rayon::join(|| std::hint::black_box(1), || -> i32 { boom("global") }));
            Ok(())
        }
        other => Err(PyValueError::new_err(format!("where must be one of {WHERES:?}, got {other:?}"))),
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(debug_panic, m)?)
}
