//! `dirl._core.ReplayRing` (issue 4): a thin binding of `dirl_replay::ReplayRing`.
//! Only conversion and validation of numpy arrays, and the GIL released (`py.detach`) around
//! every insert, sample, save and load. The logic and its docs live in `crates/dirl-replay`.
//!
//! Speed notes: arrays that already have the right dtype, shape and layout (the common case)
//! are checked without calling into Python, so that the GIL is held for as little as possible
//! and two inserting threads overlap. `sample()` without `out=` reuses the arrays of its
//! previous result when nothing refers to them any more (fresh multi-megabyte arrays cost a
//! page fault for every 4 KiB on first touch, more than the gather itself).

use std::path::PathBuf;
use std::sync::{Mutex, TryLockError};

use dirl_replay::{self as core, Batch, Lane, ObsDtype, ObsElement, ReplayError, SampleOut};
use numpy::prelude::*;
use numpy::{Element, IxDyn, PyArray1, PyArrayDyn, PyReadwriteArrayDyn, PyUntypedArray};
use pyo3::exceptions::{PyOSError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::sync::PyOnceLock;
use pyo3::types::{PyDict, PyString, PyTuple};

/// Independent writer lanes (`stream=` of `add_batch`): one per concurrently inserting thread.
const LANES: usize = 16;

/// Inserts of fewer observation bytes (obs + next_obs) than this keep the GIL (see `add_typed`).
const DETACH_MIN_BYTES: usize = 64 << 10;

fn to_py(e: ReplayError) -> PyErr {
    match e {
        ReplayError::Dtype { .. } => PyTypeError::new_err(e.to_string()),
        ReplayError::Io(_) => PyOSError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

fn shape_str(dims: &[String]) -> String {
    if dims.len() == 1 { format!("({},)", dims[0]) } else { format!("({})", dims.join(", ")) }
}

/// What dtype an input array must have.
#[derive(Clone, Copy)]
enum Want {
    /// Exactly this numpy dtype name (observations: no silent conversion).
    Exact(&'static str),
    /// Any real number dtype, converted to float32.
    Float32,
    /// bool, or integers converted with `!= 0`.
    Bool,
}

/// `obj` as a C-contiguous numpy array of the wanted dtype with shape `(n, *row)`
/// (`n` = None: any leading size), or a ValueError/TypeError naming the problem.
fn prep<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    want: Want,
    n: Option<usize>,
    row: &[usize],
) -> PyResult<Bound<'py, PyUntypedArray>> {
    let py = obj.py();
    let np = py.import("numpy")?;
    let mut a = np.call_method1("asarray", (obj,))?;
    let dt = a.getattr("dtype")?;
    let name: String = dt.getattr("name")?.extract()?;
    let kind: String = dt.getattr("kind")?.extract()?;
    match want {
        Want::Exact(d) if name != d => {
            return Err(PyTypeError::new_err(format!("{what} has dtype {name}, expected {d}")));
        }
        Want::Exact(_) => {}
        Want::Float32 => match kind.as_str() {
            "f" | "i" | "u" => a = a.call_method1("astype", ("float32",))?,
            _ => return Err(PyTypeError::new_err(format!("{what} has dtype {name}, expected float32"))),
        },
        Want::Bool => match kind.as_str() {
            "b" => {}
            "i" | "u" => a = np.call_method1("not_equal", (&a, 0))?,
            _ => return Err(PyTypeError::new_err(format!("{what} has dtype {name}, expected bool"))),
        },
    }
    let a = np.call_method1("ascontiguousarray", (&a,))?;
    let arr = a.cast::<PyUntypedArray>()?.clone();
    let shape = arr.shape();
    let ok = shape.len() == row.len() + 1 && n.is_none_or(|n| shape[0] == n) && shape[1..] == *row;
    if !ok {
        let got: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
        let mut exp = vec![n.map_or("N".to_string(), |n| n.to_string())];
        exp.extend(row.iter().map(|d| d.to_string()));
        return Err(PyValueError::new_err(format!(
            "{what} has shape {}, expected {}",
            shape_str(&got),
            shape_str(&exp)
        )));
    }
    Ok(arr)
}

/// `obj` if it already is a C-contiguous array of `T` with shape `(n, *row)` (`n` = None:
/// any leading size): the common case, checked without calling into Python.
fn exact<'py, T: Element>(obj: &Bound<'py, PyAny>, n: Option<usize>, row: &[usize]) -> Option<Bound<'py, PyUntypedArray>> {
    let a = obj.cast::<PyArrayDyn<T>>().ok()?;
    let shape = a.shape();
    let ok = a.is_c_contiguous() && shape.len() == row.len() + 1 && n.is_none_or(|n| shape[0] == n) && shape[1..] == *row;
    ok.then(|| a.as_untyped().clone())
}

/// An input array: `exact` if it is one, else converted (or rejected) by `prep`.
fn input<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    want: Want,
    n: Option<usize>,
    row: &[usize],
) -> PyResult<Bound<'py, PyUntypedArray>> {
    match exact::<T>(obj, n, row) {
        Some(a) => Ok(a),
        None => prep(obj, what, want, n, row),
    }
}

/// Keys of the dict `sample` returns, in the order of `Spare`.
const KEYS: [&str; 7] = ["obs", "actions", "rewards", "next_obs", "terminated", "truncated", "indices"];

/// The arrays of the latest `sample()` result made without `out=`, to be reused.
type Spare = [Py<PyAny>; 7];

fn slice_err(what: &str) -> impl Fn(numpy::BorrowError) -> PyErr + '_ {
    move |e| PyValueError::new_err(format!("{what}: {e}"))
}

/// A fixed-capacity, lock-free replay ring of transitions (see `docs/replay.md`).
///
/// `ReplayRing(capacity, obs_shape, obs_dtype, action_dim=3, seed=0)`: `capacity` slots,
/// each observation stored once (one slot per transition plus one per episode start).
#[pyclass(frozen, name = "ReplayRing", module = "dirl._core")]
pub struct PyReplayRing {
    ring: core::ReplayRing,
    lanes: Box<[Mutex<Lane>]>,
    /// See `sample_typed`.
    spare: Mutex<Option<Spare>>,
}

impl PyReplayRing {
    fn wrap(ring: core::ReplayRing) -> Self {
        Self { ring, lanes: (0..LANES).map(|_| Mutex::new(Lane::new())).collect(), spare: Mutex::new(None) }
    }

    fn obs_want(&self) -> Want {
        Want::Exact(self.ring.dtype().name())
    }

    #[allow(clippy::too_many_arguments)]
    fn add_typed<T: ObsElement + Element>(
        &self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
        truncated: &Bound<'_, PyAny>,
        next_obs: &Bound<'_, PyAny>,
        stream: usize,
    ) -> PyResult<()> {
        let shape = self.ring.obs_shape();
        let obs = input::<T>(obs, "obs", self.obs_want(), None, shape)?;
        let n = obs.shape()[0];
        let next_obs = input::<T>(next_obs, "next_obs", self.obs_want(), Some(n), shape)?;
        let actions = input::<f32>(actions, "actions", Want::Float32, Some(n), &[self.ring.action_dim()])?;
        let rewards = input::<f32>(rewards, "rewards", Want::Float32, Some(n), &[])?;
        let terminated = input::<bool>(terminated, "terminated", Want::Bool, Some(n), &[])?;
        let truncated = input::<bool>(truncated, "truncated", Want::Bool, Some(n), &[])?;
        if n > self.ring.capacity() {
            return Err(PyValueError::new_err(format!(
                "a batch of {n} transitions is larger than the ring's capacity {}",
                self.ring.capacity()
            )));
        }
        let o = obs.cast::<PyArrayDyn<T>>()?.try_readonly().map_err(slice_err("obs"))?;
        let no = next_obs.cast::<PyArrayDyn<T>>()?.try_readonly().map_err(slice_err("next_obs"))?;
        let a = actions.cast::<PyArrayDyn<f32>>()?.try_readonly().map_err(slice_err("actions"))?;
        let r = rewards.cast::<PyArrayDyn<f32>>()?.try_readonly().map_err(slice_err("rewards"))?;
        let te = terminated.cast::<PyArrayDyn<bool>>()?.try_readonly().map_err(slice_err("terminated"))?;
        let tr = truncated.cast::<PyArrayDyn<bool>>()?.try_readonly().map_err(slice_err("truncated"))?;
        let nc = |e: numpy::AsSliceError| PyValueError::new_err(e.to_string());
        let batch = Batch {
            obs: o.as_slice().map_err(nc)?,
            actions: a.as_slice().map_err(nc)?,
            rewards: r.as_slice().map_err(nc)?,
            terminated: te.as_slice().map_err(nc)?,
            truncated: tr.as_slice().map_err(nc)?,
            next_obs: no.as_slice().map_err(nc)?,
        };
        let (ring, lane) = (&self.ring, &self.lanes[stream]);
        let insert = || match lane.try_lock() {
            Ok(mut l) => ring.add_batch(&mut l, &batch),
            Err(TryLockError::Poisoned(p)) => ring.add_batch(&mut p.into_inner(), &batch),
            // Another thread is on this lane: insert without linking (correct, never waits;
            // costs one extra frame per env).
            Err(TryLockError::WouldBlock) => ring.add_batch(&mut Lane::new(), &batch),
        };
        // Releasing the GIL hands it to a waiting thread (a wake-up and a context switch):
        // worth it only when the copy is long enough for another thread to use the time.
        // An insert never waits for anything that needs the GIL, so holding it is safe.
        let bytes = 2 * std::mem::size_of_val(batch.obs);
        if bytes >= DETACH_MIN_BYTES { py.detach(insert) } else { insert() }
        .map_err(to_py)?;
        Ok(())
    }

    /// Fills `out` (or, without `out`, the arrays of the previous result if nothing else
    /// refers to them any more, else new ones) with a batch of `batch_size`.
    fn sample_typed<'py, T: ObsElement + Element>(
        &self,
        py: Python<'py>,
        batch_size: usize,
        out: Option<Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let b = batch_size;
        let keys = keys(py);
        let Some(d) = out else {
            let arrays = match self.take_spare::<T>(py, b)? {
                Some(spare) => spare.map(|a| a.into_bound(py)),
                None => self.new_arrays::<T>(py, b),
            };
            {
                // SAFETY: every array in `arrays` is one of ours that nothing else refers
                // to (new, or checked by `take_spare`: no other reference, no weak one, so
                // no view and no borrow either, and not shared with a Python thread while
                // the GIL is released), C-contiguous, writeable and of the right dtype
                // and shape: no other instance aliases its data while the slices live.
                // Skipping numpy's borrow registry (two hash-map updates an array) is
                // what this buys.
                let mut so = unsafe { unaliased_out::<T>(&arrays)? };
                let ring = &self.ring;
                py.detach(|| ring.sample_into(&mut so)).map_err(to_py)?;
            }
            let d = PyDict::new(py);
            for (k, a) in keys.iter().zip(&arrays) {
                d.set_item(k.bind(py), a)?;
            }
            *self.spare.lock().unwrap_or_else(|e| e.into_inner()) = Some(arrays.map(Bound::unbind));
            return Ok(d);
        };
        let get = |i: usize| -> PyResult<Bound<'py, PyAny>> {
            d.get_item(keys[i].bind(py))?.ok_or_else(|| PyValueError::new_err(format!("out has no key {:?}", KEYS[i])))
        };
        let (shape, ad) = (self.ring.obs_shape(), self.ring.action_dim());
        let dt = self.ring.dtype().name();
        let mut o = out_array::<T>(&get(0)?, "obs", dt, b, shape)?;
        let mut a = out_array::<f32>(&get(1)?, "actions", "float32", b, &[ad])?;
        let mut r = out_array::<f32>(&get(2)?, "rewards", "float32", b, &[])?;
        let mut no = out_array::<T>(&get(3)?, "next_obs", dt, b, shape)?;
        let mut te = out_array::<bool>(&get(4)?, "terminated", "bool", b, &[])?;
        let mut tr = out_array::<bool>(&get(5)?, "truncated", "bool", b, &[])?;
        let mut ix = out_array::<i64>(&get(6)?, "indices", "int64", b, &[])?;
        {
            let nc = |e: numpy::AsSliceError| PyValueError::new_err(e.to_string());
            let mut so = SampleOut {
                obs: o.as_slice_mut().map_err(nc)?,
                actions: a.as_slice_mut().map_err(nc)?,
                rewards: r.as_slice_mut().map_err(nc)?,
                next_obs: no.as_slice_mut().map_err(nc)?,
                terminated: te.as_slice_mut().map_err(nc)?,
                truncated: tr.as_slice_mut().map_err(nc)?,
                indices: ix.as_slice_mut().map_err(nc)?,
            };
            let ring = &self.ring;
            py.detach(|| ring.sample_into(&mut so)).map_err(to_py)?;
        }
        drop((o, no, a, r, te, tr, ix));
        Ok(d)
    }

    /// Zeroed arrays for a batch of `b`, in the order of `KEYS` (zeroed, so no
    /// uninitialised memory is ever seen by Rust or Python; only paid when the previous
    /// result's arrays are still in use).
    fn new_arrays<'py, T: ObsElement + Element>(&self, py: Python<'py>, b: usize) -> [Bound<'py, PyAny>; 7] {
        let mut dims = vec![b];
        dims.extend_from_slice(self.ring.obs_shape());
        let ad = self.ring.action_dim();
        [
            PyArrayDyn::<T>::zeros(py, IxDyn(&dims), false).into_any(),
            numpy::PyArray2::<f32>::zeros(py, [b, ad], false).into_any(),
            PyArray1::<f32>::zeros(py, b, false).into_any(),
            PyArrayDyn::<T>::zeros(py, IxDyn(&dims), false).into_any(),
            PyArray1::<bool>::zeros(py, b, false).into_any(),
            PyArray1::<bool>::zeros(py, b, false).into_any(),
            PyArray1::<i64>::zeros(py, b, false).into_any(),
        ]
    }

    /// The previous result's arrays if they can be handed out again: nothing else refers to
    /// them (no reference but ours, no weak reference: no one can see them change) and they
    /// still have the dtype, shape, layout and writeability of a batch of `b`.
    fn take_spare<T: ObsElement + Element>(&self, py: Python<'_>, b: usize) -> PyResult<Option<Spare>> {
        let Some(spare) = self.spare.lock().unwrap_or_else(|e| e.into_inner()).take() else {
            return Ok(None);
        };
        for a in &spare {
            // SAFETY: `a` is a live object (we hold a strong reference) and the GIL is held.
            let refs = unsafe { pyo3::ffi::Py_REFCNT(a.as_ptr()) };
            if refs != 1 {
                return Ok(None);
            }
        }
        let shape = self.ring.obs_shape();
        let ad = [self.ring.action_dim()];
        let rows: [&[usize]; 7] = [shape, &ad, &[], shape, &[], &[], &[]];
        let fits = |i: usize| {
            let a = spare[i].bind(py);
            let same_layout = match i {
                0 | 3 => exact::<T>(a, Some(b), rows[i]),
                1 | 2 => exact::<f32>(a, Some(b), rows[i]),
                4 | 5 => exact::<bool>(a, Some(b), rows[i]),
                _ => exact::<i64>(a, Some(b), rows[i]),
            };
            // Not borrowed elsewhere: a borrow holds a reference, and ours is the only one.
            same_layout.is_some_and(|u| unobserved_and_writeable(&u))
        };
        Ok((0..7).all(fits).then_some(spare))
    }
}

/// Whether no weak reference to `a` exists (its weak reference list is empty, what
/// `weakref.getweakrefcount` reads) and numpy lets it be written (its WRITEABLE flag): read
/// from the array object without calling into Python.
fn unobserved_and_writeable(a: &Bound<'_, PyUntypedArray>) -> bool {
    // SAFETY: `a` is a live numpy array (we hold a reference) and the GIL is held.
    let fields = unsafe { &(*a.as_array_ptr()).fields };
    fields.weakreflist.is_null() && fields.flags & numpy::npyffi::NPY_ARRAY_WRITEABLE != 0
}

/// `KEYS` as interned Python strings, made once (a key built from a `&str` each call costs
/// a string allocation and a hash).
fn keys(py: Python<'_>) -> &[Py<PyString>; 7] {
    static INTERNED: PyOnceLock<[Py<PyString>; 7]> = PyOnceLock::new();
    INTERNED.get_or_init(py, || KEYS.map(|k| PyString::intern(py, k).unbind()))
}

/// Mutable slices of the arrays of a batch (in the order of `KEYS`), without numpy's
/// borrow checks.
///
/// # Safety
/// Each array must be a C-contiguous, writeable numpy array of the dtype its field wants
/// (`T` for the observations), and no other `PyArray` instance nor any Python or native
/// code may read or write its data while the returned slices live.
unsafe fn unaliased_out<'a, T: Element>(arrays: &'a [Bound<'_, PyAny>; 7]) -> PyResult<SampleOut<'a, T>> {
    let nc = |e: numpy::AsSliceError| PyValueError::new_err(e.to_string());
    // SAFETY: each `as_slice_mut` needs that no other instance aliases the array's data and
    // nothing modifies it meanwhile, which is this function's own precondition.
    unsafe {
        Ok(SampleOut {
            obs: arrays[0].cast::<PyArrayDyn<T>>()?.as_slice_mut().map_err(nc)?,
            actions: arrays[1].cast::<PyArrayDyn<f32>>()?.as_slice_mut().map_err(nc)?,
            rewards: arrays[2].cast::<PyArrayDyn<f32>>()?.as_slice_mut().map_err(nc)?,
            next_obs: arrays[3].cast::<PyArrayDyn<T>>()?.as_slice_mut().map_err(nc)?,
            terminated: arrays[4].cast::<PyArrayDyn<bool>>()?.as_slice_mut().map_err(nc)?,
            truncated: arrays[5].cast::<PyArrayDyn<bool>>()?.as_slice_mut().map_err(nc)?,
            indices: arrays[6].cast::<PyArrayDyn<i64>>()?.as_slice_mut().map_err(nc)?,
        })
    }
}

/// `out[k]` as a writeable `(b, *row)` array of `T`, or an error naming the problem.
fn out_array<'py, T: Element>(
    a: &Bound<'py, PyAny>,
    k: &'static str,
    dtype: &'static str,
    b: usize,
    row: &[usize],
) -> PyResult<PyReadwriteArrayDyn<'py, T>> {
    let u = match exact::<T>(a, Some(b), row) {
        Some(u) => u,
        None => {
            let u = a.cast::<PyUntypedArray>().map_err(|_| PyTypeError::new_err(format!("out[{k:?}] is not a numpy array")))?;
            let p = prep(u, k, Want::Exact(dtype), Some(b), row)?;
            if !p.is(u) {
                return Err(PyValueError::new_err(format!("out[{k:?}] must be a C-contiguous array of the right dtype")));
            }
            p
        }
    };
    u.cast::<PyArrayDyn<T>>()?.try_readwrite().map_err(|e| PyValueError::new_err(format!("out[{k:?}]: {e}")))
}

#[pymethods]
impl PyReplayRing {
    #[new]
    #[pyo3(signature = (capacity, obs_shape, obs_dtype, action_dim = 3, seed = 0))]
    fn new(
        py: Python<'_>,
        capacity: i64,
        obs_shape: Vec<i64>,
        obs_dtype: &Bound<'_, PyAny>,
        action_dim: i64,
        seed: u64,
    ) -> PyResult<Self> {
        let name: String = py.import("numpy")?.call_method1("dtype", (obs_dtype,))?.getattr("name")?.extract()?;
        let dtype = ObsDtype::from_name(&name)
            .ok_or_else(|| PyTypeError::new_err(format!("obs_dtype {name} is not supported, expected uint8 or float32")))?;
        if capacity < 2 {
            return Err(PyValueError::new_err(format!("capacity must be at least 2, got {capacity}")));
        }
        if action_dim < 1 {
            return Err(PyValueError::new_err(format!("action_dim must be positive, got {action_dim}")));
        }
        if obs_shape.is_empty() || obs_shape.iter().any(|&d| d < 1) {
            return Err(PyValueError::new_err(format!("obs_shape must be non-empty with positive dimensions, got {obs_shape:?}")));
        }
        let shape: Vec<usize> = obs_shape.iter().map(|&d| d as usize).collect();
        let ring = py
            .detach(|| core::ReplayRing::new(capacity as usize, &shape, dtype, action_dim as usize, seed))
            .map_err(to_py)?;
        Ok(Self::wrap(ring))
    }

    /// Inserts one step of N envs: obs (N, *obs_shape), actions (N, action_dim),
    /// rewards (N,), terminated (N,), truncated (N,), next_obs (N, *obs_shape). next_obs of an
    /// episode's last step must be its true final observation. `stream` picks the writer
    /// lane (use one per concurrently inserting thread; 0..16).
    #[pyo3(signature = (obs, actions, rewards, terminated, truncated, next_obs, stream = 0))]
    #[allow(clippy::too_many_arguments)]
    fn add_batch(
        &self,
        py: Python<'_>,
        obs: &Bound<'_, PyAny>,
        actions: &Bound<'_, PyAny>,
        rewards: &Bound<'_, PyAny>,
        terminated: &Bound<'_, PyAny>,
        truncated: &Bound<'_, PyAny>,
        next_obs: &Bound<'_, PyAny>,
        stream: usize,
    ) -> PyResult<()> {
        if stream >= LANES {
            return Err(PyValueError::new_err(format!("stream must be in 0..{LANES}, got {stream}")));
        }
        match self.ring.dtype() {
            ObsDtype::U8 => self.add_typed::<u8>(py, obs, actions, rewards, terminated, truncated, next_obs, stream),
            ObsDtype::F32 => self.add_typed::<f32>(py, obs, actions, rewards, terminated, truncated, next_obs, stream),
        }
    }

    /// `batch_size` transitions drawn uniformly with replacement: a dict of numpy arrays
    /// `obs`, `actions`, `rewards`, `next_obs`, `terminated` (bool), `truncated` (bool),
    /// `indices` (ring slots). `out`: a dict from an earlier call to refill in place.
    #[pyo3(signature = (batch_size, out = None))]
    fn sample<'py>(
        &self,
        py: Python<'py>,
        batch_size: i64,
        out: Option<Bound<'py, PyDict>>,
    ) -> PyResult<Bound<'py, PyDict>> {
        if batch_size < 1 {
            return Err(PyValueError::new_err(format!("batch_size must be positive, got {batch_size}")));
        }
        if self.ring.is_empty() {
            return Err(PyValueError::new_err("cannot sample from an empty replay ring (len() == 0)"));
        }
        match self.ring.dtype() {
            ObsDtype::U8 => self.sample_typed::<u8>(py, batch_size as usize, out),
            ObsDtype::F32 => self.sample_typed::<f32>(py, batch_size as usize, out),
        }
    }

    fn __len__(&self) -> usize {
        self.ring.len()
    }

    /// Writes the ring to `path` (see the crate docs for the format).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.ring.save(&path)).map_err(to_py)
    }

    /// Reads a ring written by `save`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Self> {
        Ok(Self::wrap(py.detach(|| core::ReplayRing::load(&path)).map_err(to_py)?))
    }

    #[getter]
    fn capacity(&self) -> usize {
        self.ring.capacity()
    }
    #[getter]
    fn obs_shape<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        PyTuple::new(py, self.ring.obs_shape())
    }
    #[getter]
    fn obs_dtype(&self) -> &'static str {
        self.ring.dtype().name()
    }
    #[getter]
    fn action_dim(&self) -> usize {
        self.ring.action_dim()
    }
    #[getter]
    fn seed(&self) -> u64 {
        self.ring.seed()
    }
    /// Bytes of slot storage held by the ring.
    #[getter]
    fn nbytes(&self) -> usize {
        self.ring.memory_bytes()
    }
    /// Slots ever written (transitions plus extra frames of episode starts).
    #[getter]
    fn slots_written(&self) -> u64 {
        self.ring.slots_written()
    }

    fn __repr__(&self) -> String {
        format!(
            "ReplayRing(capacity={}, obs_shape={}, obs_dtype='{}', action_dim={}, len={})",
            self.ring.capacity(),
            shape_str(&self.ring.obs_shape().iter().map(|d| d.to_string()).collect::<Vec<_>>()),
            self.ring.dtype().name(),
            self.ring.action_dim(),
            self.ring.len()
        )
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyReplayRing>()?;
    Ok(())
}
