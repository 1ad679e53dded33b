//! `dirl._core.Track`, `load_track`, `list_tracks` and `VecEnv`: conversion between numpy and
//! the simulator core, with the GIL released while Rust works.

use std::sync::Arc;

use numpy::ndarray::{Array1, Array2};
use numpy::{IntoPyArray, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use dirl_render::batch::{ViewLook, check_strength, render_batch};
use dirl_render::{BatchRenderer, Camera, RenderConfig};
use dirl_sim::env::{EnvConfig, EnvInfo, StartMode, DEFAULT_STALL_SPEED_KMH, DEFAULT_STALL_TIME};
use dirl_sim::reward::{RewardKind, RewardParams};
use dirl_sim::sensors::{RANGE_FINDERS, SENSOR_COUNT, SENSOR_NAMES};
use dirl_sim::track::{self, Track};
use dirl_sim::vec_env::{StepOutputs, VecEnv};

use crate::errors::to_py;

/// A loaded track: `name`, `length` (m), `width` (m), `closure_gap` (m), `centerline()`.
#[pyclass(name = "Track", module = "dirl._core", frozen)]
pub struct PyTrack {
    pub inner: Arc<Track>,
}

#[pymethods]
impl PyTrack {
    #[getter]
    fn name(&self) -> &str {
        &self.inner.name
    }
    /// Where the track came from: a file path or `builtin:<name>`.
    #[getter]
    fn source(&self) -> &str {
        &self.inner.source
    }
    #[getter]
    fn length(&self) -> f64 {
        self.inner.length()
    }
    #[getter]
    fn width(&self) -> f64 {
        self.inner.width()
    }
    #[getter]
    fn closure_gap(&self) -> f64 {
        self.inner.closure_gap()
    }
    /// Centre-line points (x, y, z) about every `spacing_m` metres, float64 (M, 3).
    #[pyo3(signature = (spacing_m = 2.0))]
    fn centerline<'py>(&self, py: Python<'py>, spacing_m: f64) -> PyResult<Bound<'py, numpy::PyArray2<f64>>> {
        if !(spacing_m.is_finite() && spacing_m >= 0.01) {
            return Err(PyValueError::new_err(format!("spacing_m must be a number >= 0.01, got {spacing_m}")));
        }
        let pts = self.inner.centerline(spacing_m);
        let n = pts.len();
        let flat: Vec<f64> = pts.into_iter().flatten().collect();
        Ok(Array2::from_shape_vec((n, 3), flat).expect("n x 3").into_pyarray(py))
    }
    /// Distance to the next curve (m) at each distance `s` along the track: 0 in a curve,
    /// capped at 200.
    fn d1(&self, s: f64) -> f64 {
        self.inner.d1(s)
    }
    /// (x, y, z, heading, curvature, bank) of the centre line at distance `s`.
    fn pose_at(&self, s: f64) -> (f64, f64, f64, f64, f64, f64) {
        let p = self.inner.pose_at(s);
        (p.x, p.y, p.z, p.heading, p.curvature, p.bank)
    }
    fn __repr__(&self) -> String {
        format!(
            "Track(name={:?}, length={:.2}, width={}, closure_gap={:.3})",
            self.inner.name,
            self.inner.length(),
            self.inner.width(),
            self.inner.closure_gap()
        )
    }
}

fn load(py: Python<'_>, name_or_path: &str) -> PyResult<Arc<Track>> {
    let name = name_or_path.to_string();
    py.detach(move || Track::load(&name)).map(Arc::new).map_err(to_py)
}

/// Loads a built-in track by name, an installed TORCS track by name, or a TORCS track file.
#[pyfunction]
pub fn load_track(py: Python<'_>, name_or_path: &Bound<'_, PyAny>) -> PyResult<PyTrack> {
    Ok(PyTrack { inner: load(py, &path_like(name_or_path)?)? })
}

/// Names of the built-in tracks, then of installed TORCS tracks.
#[pyfunction]
pub fn list_tracks() -> Vec<String> {
    track::list_tracks()
}

fn path_like(obj: &Bound<'_, PyAny>) -> PyResult<String> {
    if let Ok(s) = obj.extract::<String>() {
        return Ok(s);
    }
    let os = obj.py().import("os")?;
    match os.call_method1("fspath", (obj,)) {
        Ok(p) => p.extract::<String>().map_err(|_| PyTypeError::new_err("track path must be text, not bytes")),
        Err(_) => Err(PyTypeError::new_err(format!(
            "track must be a name, a path or a dirl.Track, not {}",
            obj.get_type().name()?
        ))),
    }
}

fn track_arg(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Arc<Track>> {
    if let Ok(t) = obj.cast::<PyTrack>() {
        return Ok(t.get().inner.clone());
    }
    load(py, &path_like(obj)?)
}

fn seed_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<u64>> {
    let Some(obj) = obj else { return Ok(None) };
    if obj.is_none() {
        return Ok(None);
    }
    if obj.is_instance_of::<pyo3::types::PyBool>() {
        return Err(PyTypeError::new_err("seed must be an int or None, not bool"));
    }
    // Accept Python ints and numpy integers (anything with __index__).
    let idx = obj
        .call_method0("__index__")
        .map_err(|_| PyTypeError::new_err(format!("seed must be an int or None, not {}", obj.get_type().name().map(|n| n.to_string()).unwrap_or_default())))?;
    let v: i128 = idx.extract().map_err(|_| PyValueError::new_err("seed is too large"))?;
    if !(0..=u64::MAX as i128).contains(&v) {
        return Err(PyValueError::new_err(format!("seed must be in 0..2**64, got {v}")));
    }
    Ok(Some(v as u64))
}

/// A batch of cars on one track (`track`) or on several (`tracks`, with `track_of` the track
/// index of each car; round-robin by default), stepped in parallel with the GIL released.
///
/// `step(actions)` takes float (N, 3) actions (steer in [-1, 1], throttle and brake in
/// [0, 1]; values outside are clipped, NaN and inf are rejected) and returns
/// `(obs, reward, terminated, truncated, info)` with `obs = {"sensors": float32 (N, K)}` and
/// `info` a dict of arrays. Auto-reset is gymnasium's NEXT_STEP mode.
#[pyclass(name = "VecEnv", module = "dirl._core")]
pub struct PyVecEnv {
    inner: VecEnv,
    reward_name: &'static str,
    /// One per track of the batch (`inner.configs()` in the same order).
    tracks: Vec<Arc<Track>>,
    render: Option<RenderState>,
}

/// The renderer of a batch with images, and its scratch buffers.
struct RenderState {
    renderer: BatchRenderer,
    cameras: Vec<Camera>,
    speed_bar: bool,
    visual: Option<Visual>,
}

/// Per-car visual randomisation: each car's look is drawn from (the batch's seed, the car,
/// its episode count) and held for the episode.
struct Visual {
    strength: f32,
    /// Episodes each car has started since the batch was last seeded.
    episodes: Vec<u64>,
    /// Cars whose episode ended on the last step (auto-reset on the next).
    ended: Vec<bool>,
    looks: Vec<ViewLook>,
}

impl Visual {
    fn new(strength: f32, n: usize, seed: u64) -> Self {
        let mut v = Visual { strength, episodes: vec![0; n], ended: vec![false; n], looks: Vec::with_capacity(n) };
        v.redraw(seed);
        v
    }

    fn redraw(&mut self, seed: u64) {
        let s = self.strength;
        self.looks.clear();
        self.looks.extend(self.episodes.iter().enumerate().map(|(i, &e)| ViewLook::draw(seed, i as u64, e, s)));
    }

    /// A reset of every car: a new seed starts the count again, no seed counts one more episode.
    fn reset(&mut self, seed: u64, reseeded: bool) {
        for e in &mut self.episodes {
            *e = if reseeded { 0 } else { *e + 1 };
        }
        self.ended.fill(false);
        self.redraw(seed);
    }

    /// After a step: the cars it auto-reset (those whose episode ended on the step before)
    /// start a new episode with a new look; then it notes which cars this step ended.
    fn after_step(&mut self, seed: u64, terminated: &[bool], truncated: &[bool]) {
        for (i, (ended, (t, u))) in self.ended.iter_mut().zip(terminated.iter().zip(truncated)).enumerate() {
            if *ended {
                self.episodes[i] += 1;
                self.looks[i] = ViewLook::draw(seed, i as u64, self.episodes[i], self.strength);
            }
            *ended = *t || *u;
        }
    }

    /// Car `i` starts a new episode outside a step (`place`).
    fn new_episode(&mut self, i: usize, seed: u64) {
        self.ended[i] = false;
        self.episodes[i] += 1;
        self.looks[i] = ViewLook::draw(seed, i as u64, self.episodes[i], self.strength);
    }
}

impl RenderState {
    /// Renders every car's view (GIL released by the caller).
    fn images(&mut self, inner: &VecEnv) -> Result<Vec<u8>, dirl_render::RenderError> {
        let mut out = Vec::new();
        let looks = self.visual.as_ref().map(|v| v.looks.as_slice());
        render_batch(inner, &mut self.renderer, &mut self.cameras, looks, self.speed_bar, &mut out)?;
        Ok(out)
    }
}

/// `visual_randomization`: None or False (off), True (strength 1) or a number in (0, 1].
fn visual_arg(obj: Option<&Bound<'_, PyAny>>) -> PyResult<Option<f32>> {
    let Some(obj) = obj else { return Ok(None) };
    if obj.is_none() {
        return Ok(None);
    }
    if let Ok(b) = obj.cast::<pyo3::types::PyBool>() {
        return Ok(b.is_true().then_some(1.0));
    }
    let v: f64 = obj.extract().map_err(|_| {
        PyTypeError::new_err(format!(
            "visual_randomization must be None, a bool or a number in (0, 1], not {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        ))
    })?;
    check_strength(v).map_err(|e| PyValueError::new_err(format!("visual_randomization: {e}")))?;
    Ok(Some(v as f32))
}

/// `RenderConfig::before_gl`: `dirl._llvm_scope.before_gl()` loads the installed libraries that
/// carry an LLVM of their own (triton's) before Mesa's GL driver puts the system's LLVM in the
/// global symbol scope (docs/rendering.md, "Beside PyTorch"). It never raises; if it cannot run
/// at all, Python reports that as an unraisable exception and rendering goes on.
fn load_llvm_users_before_gl() {
    Python::attach(|py| {
        if let Err(e) = py.import("dirl._llvm_scope").and_then(|m| m.call_method0("before_gl")) {
            e.write_unraisable(py, None);
        }
    });
}

fn render_err(e: dirl_render::RenderError) -> PyErr {
    pyo3::exceptions::PyRuntimeError::new_err(format!("rendering failed: {e}"))
}

struct Outputs {
    sensors: Vec<f32>,
    rewards: Vec<f32>,
    terminated: Vec<bool>,
    truncated: Vec<bool>,
    infos: Vec<EnvInfo>,
}

impl Outputs {
    fn new(n: usize) -> Self {
        Outputs {
            sensors: vec![0.0; n * SENSOR_COUNT],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            infos: vec![EnvInfo::default(); n],
        }
    }
    fn views(&mut self) -> StepOutputs<'_> {
        StepOutputs {
            sensors: &mut self.sensors,
            rewards: &mut self.rewards,
            terminated: &mut self.terminated,
            truncated: &mut self.truncated,
            infos: &mut self.infos,
        }
    }
}

fn info_dict<'py>(py: Python<'py>, infos: &[EnvInfo], track_of: &[usize]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("track", Array1::from_iter(track_of.iter().map(|&k| k as i32)).into_pyarray(py))?;
    let col = |f: &dyn Fn(&EnvInfo) -> f32| Array1::from_iter(infos.iter().map(f)).into_pyarray(py);
    d.set_item("lap", Array1::from_iter(infos.iter().map(|i| i.lap as i32)).into_pyarray(py))?;
    d.set_item("lap_time", col(&|i| i.lap_time as f32))?;
    d.set_item("dist_raced", col(&|i| i.dist_raced as f32))?;
    d.set_item("crashed", Array1::from_iter(infos.iter().map(|i| i.crashed)).into_pyarray(py))?;
    d.set_item("off_track", Array1::from_iter(infos.iter().map(|i| i.off_track)).into_pyarray(py))?;
    d.set_item("backwards", Array1::from_iter(infos.iter().map(|i| i.backwards)).into_pyarray(py))?;
    d.set_item("stalled", Array1::from_iter(infos.iter().map(|i| i.stalled)).into_pyarray(py))?;
    d.set_item("steps", Array1::from_iter(infos.iter().map(|i| i.steps as i32)).into_pyarray(py))?;
    Ok(d)
}

impl PyVecEnv {
    fn obs_dict<'py>(&self, py: Python<'py>, sensors: Vec<f32>, images: Option<Vec<u8>>) -> PyResult<Bound<'py, PyDict>> {
        let n = self.inner.num_envs();
        let d = PyDict::new(py);
        d.set_item("sensors", Array2::from_shape_vec((n, SENSOR_COUNT), sensors).expect("n x K").into_pyarray(py))?;
        if let (Some(img), Some(r)) = (images, self.render.as_ref()) {
            let (h, w) = (r.renderer.height() as usize, r.renderer.width() as usize);
            let arr = numpy::ndarray::Array4::from_shape_vec((n, 3, h, w), img).expect("n x 3 x h x w");
            d.set_item("image", arr.into_pyarray(py))?;
        }
        Ok(d)
    }

    /// Reads `actions` as a flat float32 vector of N x 3 values, checking dtype and shape.
    fn read_actions(&self, actions: &Bound<'_, PyAny>) -> PyResult<Vec<f32>> {
        let n = self.inner.num_envs();
        let np = actions.py().import("numpy")?;
        let arr = if actions.hasattr("dtype")? {
            actions.clone()
        } else {
            np.call_method1("asarray", (actions,)).map_err(|e| PyTypeError::new_err(format!("actions must be an array of floats: {e}")))?
        };
        let dtype = arr.getattr("dtype")?;
        let kind: String = dtype.getattr("kind")?.extract()?;
        if kind != "f" {
            return Err(PyTypeError::new_err(format!(
                "actions must have a float dtype (float32), got {}",
                dtype.str()?
            )));
        }
        let arr = np.call_method1("ascontiguousarray", (arr, "float32"))?;
        let arr: PyReadonlyArray2<f32> = arr.extract().map_err(|_| {
            let shape = arr.getattr("shape").and_then(|s| s.str().map(|s| s.to_string())).unwrap_or_default();
            PyValueError::new_err(format!("actions must have shape ({n}, 3), got {shape}"))
        })?;
        if arr.shape() != [n, 3] {
            let shape: Vec<String> = arr.shape().iter().map(|d| d.to_string()).collect();
            return Err(PyValueError::new_err(format!("actions must have shape ({n}, 3), got ({})", shape.join(", "))));
        }
        Ok(arr.as_slice()?.to_vec())
    }
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (track = None, num_envs = 1, seed = None, reward = "eq7", max_steps = 10_000, threads = None,
        substeps = 4, random_start = false, perturb = 0.0, start_speed = 0.0, range_finder_angles = None,
        image = true, image_size = (64, 64), hfov = 65.0, render_backend = None, appearance_seed = None,
        speed_bar = true, expert_speed = 1.0, stall_time = DEFAULT_STALL_TIME, stall_speed = DEFAULT_STALL_SPEED_KMH,
        action_repeat = 1, tracks = None, track_of = None, visual_randomization = None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        track: Option<&Bound<'_, PyAny>>,
        num_envs: i64,
        seed: Option<&Bound<'_, PyAny>>,
        reward: &str,
        max_steps: i64,
        threads: Option<i64>,
        substeps: i64,
        random_start: bool,
        perturb: f64,
        start_speed: f64,
        range_finder_angles: Option<Vec<f64>>,
        image: bool,
        image_size: (i64, i64),
        hfov: f64,
        render_backend: Option<String>,
        appearance_seed: Option<&Bound<'_, PyAny>>,
        speed_bar: bool,
        expert_speed: f64,
        stall_time: f64,
        stall_speed: f64,
        action_repeat: i64,
        tracks: Option<Vec<Bound<'_, PyAny>>>,
        track_of: Option<Vec<i64>>,
        visual_randomization: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Self> {
        if !(expert_speed.is_finite() && (0.2..=1.5).contains(&expert_speed)) {
            return Err(PyValueError::new_err(format!("expert_speed must be in [0.2, 1.5], got {expert_speed}")));
        }
        if num_envs < 1 {
            return Err(PyValueError::new_err(format!("num_envs must be at least 1, got {num_envs}")));
        }
        if max_steps < 1 || max_steps > u32::MAX as i64 {
            return Err(PyValueError::new_err(format!("max_steps must be in 1..2**32, got {max_steps}")));
        }
        if !(1..=100).contains(&substeps) {
            return Err(PyValueError::new_err(format!("substeps must be in 1..=100, got {substeps}")));
        }
        if !(1..=100).contains(&action_repeat) {
            return Err(PyValueError::new_err(format!("action_repeat must be in 1..=100, got {action_repeat}")));
        }
        if let Some(t) = threads
            && !(1..=1024).contains(&t)
        {
            return Err(PyValueError::new_err(format!("threads must be in 1..=1024 or None, got {t}")));
        }
        if !perturb.is_finite() || !start_speed.is_finite() {
            return Err(PyValueError::new_err("perturb and start_speed must be finite numbers"));
        }
        let seed = seed_arg(seed)?.unwrap_or(0);
        let kind = RewardKind::from_name(reward).map_err(to_py)?;
        let tracks: Vec<Arc<Track>> = match (track, tracks) {
            (Some(t), None) => vec![track_arg(py, t)?],
            (None, Some(ts)) if !ts.is_empty() => ts.iter().map(|t| track_arg(py, t)).collect::<PyResult<_>>()?,
            (None, Some(_)) => return Err(PyValueError::new_err("tracks must name at least one track")),
            (Some(_), Some(_)) => return Err(PyTypeError::new_err("give track= or tracks=, not both")),
            (None, None) => return Err(PyTypeError::new_err("VecEnv needs a track (or tracks=[...])")),
        };
        let n = num_envs as usize;
        let track_of: Vec<usize> = match track_of {
            None => dirl_sim::vec_env::round_robin(n, tracks.len()),
            Some(t) => {
                if t.len() != n {
                    return Err(PyValueError::new_err(format!("track_of must hold num_envs = {n} track indices, got {}", t.len())));
                }
                if let Some(bad) = t.iter().find(|&&k| !(0..tracks.len() as i64).contains(&k)) {
                    return Err(PyValueError::new_err(format!("track_of: {bad} is not a track index (0..{})", tracks.len())));
                }
                t.into_iter().map(|k| k as usize).collect()
            }
        };
        let mut cfg = EnvConfig::new((*tracks[0]).clone());
        if expert_speed != 1.0 {
            cfg.set_expert(dirl_sim::expert::ExpertParams::default().scaled(expert_speed));
        }
        cfg.reward = kind;
        cfg.max_steps = max_steps as u32;
        cfg.substeps = substeps as u32;
        cfg.action_repeat = action_repeat as u32;
        cfg.start = if random_start { StartMode::Random } else { StartMode::Line };
        cfg.perturb = perturb;
        cfg.start_speed_kmh = start_speed;
        cfg.stall_time = stall_time;
        cfg.stall_speed_kmh = stall_speed;
        if let Some(angles) = range_finder_angles {
            if angles.len() != RANGE_FINDERS {
                return Err(PyValueError::new_err(format!(
                    "range_finder_angles must hold {RANGE_FINDERS} angles (deg), got {}",
                    angles.len()
                )));
            }
            for (a, d) in cfg.range_finder_angles.iter_mut().zip(&angles) {
                if !d.is_finite() {
                    return Err(PyValueError::new_err("range_finder_angles must be finite"));
                }
                *a = d.to_radians();
            }
        }
        let threads = threads.map(|t| t as usize);
        let (h, w) = image_size;
        if image && !((8..=1024).contains(&h) && (8..=1024).contains(&w)) {
            return Err(PyValueError::new_err(format!("image_size must be (height, width) within 8..=1024, got ({h}, {w})")));
        }
        if !hfov.is_finite() {
            return Err(PyValueError::new_err("hfov must be finite"));
        }
        let appearance_seed = seed_arg(appearance_seed)?;
        let visual = visual_arg(visual_randomization)?;
        if visual.is_some() && !image {
            return Err(PyValueError::new_err("visual_randomization needs image=True"));
        }
        let render_tracks = tracks.clone();
        let (inner, render) = py.detach(move || -> PyResult<_> {
            // The same settings on every track: the first track's configuration, rebuilt for
            // each other one (its collision shapes and the expert's speed plan are the track's).
            let mut configs: Vec<EnvConfig> = render_tracks[1..].iter().map(|t| cfg.with_track((**t).clone())).collect();
            configs.insert(0, cfg);
            let inner = VecEnv::with_tracks(configs, track_of, seed, threads).map_err(to_py)?;
            let render = if image {
                let rc = RenderConfig {
                    width: w as u32,
                    height: h as u32,
                    hfov_deg: hfov as f32,
                    backend: render_backend,
                    appearance_seed,
                    before_gl: Some(load_llvm_users_before_gl),
                };
                let refs: Vec<&Track> = render_tracks.iter().map(|t| &**t).collect();
                let renderer = BatchRenderer::with_tracks(&refs, n, rc).map_err(render_err)?;
                let visual = visual.map(|s| Visual::new(s, n, seed));
                Some(RenderState { renderer, cameras: Vec::with_capacity(n), speed_bar, visual })
            } else {
                None
            };
            Ok((inner, render))
        })?;
        Ok(PyVecEnv { inner, reward_name: kind.name(), tracks, render })
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    /// Names of the columns of `obs["sensors"]`.
    #[getter]
    fn sensor_names(&self) -> Vec<&'static str> {
        SENSOR_NAMES.to_vec()
    }

    #[getter]
    fn reward_name(&self) -> &'static str {
        self.reward_name
    }

    /// The batch's first track (its only one, unless made with `tracks=`).
    #[getter]
    fn track(&self) -> PyTrack {
        PyTrack { inner: self.tracks[0].clone() }
    }

    /// Every track of the batch, in the order `track_of` indexes them.
    #[getter]
    fn tracks(&self) -> Vec<PyTrack> {
        self.tracks.iter().map(|t| PyTrack { inner: t.clone() }).collect()
    }

    /// The track index of each car, int64 (N,).
    #[getter]
    fn track_of<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray1<i64>> {
        Array1::from_iter(self.inner.track_of().iter().map(|&k| k as i64)).into_pyarray(py)
    }

    #[getter]
    fn max_steps(&self) -> u32 {
        self.inner.config().max_steps
    }

    /// Control steps (20 ms) each `step` holds its action for.
    #[getter]
    fn action_repeat(&self) -> u32 {
        self.inner.config().action_repeat
    }

    /// Starts new episodes for every car; `seed` re-seeds the batch; `track_of` (N track
    /// indices) first moves each car to that track of the batch. Returns `(obs, info)`.
    #[pyo3(signature = (seed = None, track_of = None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<&Bound<'py, PyAny>>, track_of: Option<Vec<i64>>) -> PyResult<Bound<'py, PyTuple>> {
        let seed = seed_arg(seed)?;
        let track_of: Option<Vec<usize>> = match track_of {
            None => None,
            Some(t) => Some(
                t.into_iter()
                    .map(|k| usize::try_from(k).map_err(|_| PyValueError::new_err(format!("track_of: {k} is not a track index"))))
                    .collect::<PyResult<_>>()?,
            ),
        };
        let mut out = Outputs::new(self.inner.num_envs());
        let (inner, render) = (&mut self.inner, &mut self.render);
        let images = py.detach(|| -> PyResult<Option<Vec<u8>>> {
            match &track_of {
                Some(t) => inner.reset_on(seed, t, out.views()).map_err(to_py)?,
                None => inner.reset(seed, out.views()),
            }
            if let Some(v) = render.as_mut().and_then(|r| r.visual.as_mut()) {
                v.reset(inner.seed(), seed.is_some());
            }
            render.as_mut().map(|r| r.images(inner)).transpose().map_err(render_err)
        })?;
        let info = info_dict(py, &out.infos, self.inner.track_of())?;
        let obs = self.obs_dict(py, out.sensors, images)?;
        PyTuple::new(py, [obs.into_any(), info.into_any()])
    }

    /// Steps every car. Returns `(obs, reward, terminated, truncated, info)`. `gears`: an
    /// optional int array (N,) of gears chosen by the drivers (-1 reverse, 0 neutral, 1..6)
    /// instead of the automatic gearbox.
    #[pyo3(signature = (actions, gears = None))]
    fn step<'py>(&mut self, py: Python<'py>, actions: &Bound<'py, PyAny>, gears: Option<Vec<i32>>) -> PyResult<Bound<'py, PyTuple>> {
        let actions = self.read_actions(actions)?;
        let mut out = Outputs::new(self.inner.num_envs());
        let (inner, render) = (&mut self.inner, &mut self.render);
        let images = py.detach(|| -> PyResult<Option<Vec<u8>>> {
            inner.step_with_gears(&actions, gears.as_deref(), out.views()).map_err(to_py)?;
            if let Some(v) = render.as_mut().and_then(|r| r.visual.as_mut()) {
                v.after_step(inner.seed(), &out.terminated, &out.truncated);
            }
            render.as_mut().map(|r| r.images(inner)).transpose().map_err(render_err)
        })?;
        let info = info_dict(py, &out.infos, self.inner.track_of())?;
        let reward = Array1::from_vec(out.rewards).into_pyarray(py);
        let terminated = Array1::from_vec(out.terminated).into_pyarray(py);
        let truncated = Array1::from_vec(out.truncated).into_pyarray(py);
        let obs = self.obs_dict(py, out.sensors, images)?;
        PyTuple::new(py, [obs.into_any(), reward.into_any(), terminated.into_any(), truncated.into_any(), info.into_any()])
    }

    /// The expert's action (steer, throttle, brake) for every car's current state, float32 (N, 3).
    fn expert_actions<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f32>> {
        let n = self.inner.num_envs();
        let mut out = vec![0.0f32; n * 3];
        let inner = &self.inner;
        py.detach(|| inner.expert_actions(&mut out));
        Array2::from_shape_vec((n, 3), out).expect("n x 3").into_pyarray(py)
    }

    /// Puts car `index` at distance `s` (m) along the track, `lateral` m left of the axis,
    /// `yaw_error` rad left of the track direction, moving at `speed` km/h, and starts a new
    /// episode for it there (the other cars are untouched). For tests, tools and DAgger.
    #[pyo3(signature = (index, s, lateral = 0.0, yaw_error = 0.0, speed = 0.0))]
    fn place(&mut self, index: i64, s: f64, lateral: f64, yaw_error: f64, speed: f64) -> PyResult<()> {
        let n = self.inner.num_envs() as i64;
        if !(0..n).contains(&index) {
            return Err(PyValueError::new_err(format!("index must be in 0..{n}, got {index}")));
        }
        for (what, v) in [("s", s), ("lateral", lateral), ("yaw_error", yaw_error), ("speed", speed)] {
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!("{what} must be finite, got {v}")));
            }
        }
        let width = self.tracks[self.inner.track_of()[index as usize]].width();
        if lateral.abs() > width {
            return Err(PyValueError::new_err(format!("lateral must be within +-{width} m, got {lateral}")));
        }
        if !(0.0..=300.0).contains(&speed) {
            return Err(PyValueError::new_err(format!("speed must be in [0, 300] km/h, got {speed}")));
        }
        self.inner.env_mut(index as usize).place(s, lateral, yaw_error, speed / 3.6);
        let seed = self.inner.seed();
        if let Some(v) = self.render.as_mut().and_then(|r| r.visual.as_mut()) {
            v.new_episode(index as usize, seed);
        }
        Ok(())
    }

    /// The current observation and info without stepping: `(obs, info)`.
    fn observe<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.inner.num_envs();
        let mut sensors = vec![0.0f32; n * SENSOR_COUNT];
        let mut infos = vec![EnvInfo::default(); n];
        for (i, env) in self.inner.envs().iter().enumerate() {
            env.sensors().write(&mut sensors[i * SENSOR_COUNT..(i + 1) * SENSOR_COUNT]);
            infos[i] = *env.info();
        }
        let (inner, render) = (&self.inner, &mut self.render);
        let images = py.detach(|| render.as_mut().map(|r| r.images(inner)).transpose()).map_err(render_err)?;
        let info = info_dict(py, &infos, self.inner.track_of())?;
        let obs = self.obs_dict(py, sensors, images)?;
        PyTuple::new(py, [obs.into_any(), info.into_any()])
    }

    /// Whether observations carry `"image"`, and its (height, width).
    #[getter]
    fn image_size(&self) -> Option<(u32, u32)> {
        self.render.as_ref().map(|r| (r.renderer.height(), r.renderer.width()))
    }

    /// The graphics adapter that renders the images (None without images).
    #[getter]
    fn render_adapter(&self) -> Option<String> {
        self.render.as_ref().map(|r| r.renderer.adapter_info())
    }

    /// World positions (x, y, z) and headings (rad) of the cars, float64 (N, 4).
    fn car_poses<'py>(&self, py: Python<'py>) -> Bound<'py, numpy::PyArray2<f64>> {
        let n = self.inner.num_envs();
        let mut out = Vec::with_capacity(n * 4);
        for env in self.inner.envs() {
            let c = env.chassis();
            out.extend_from_slice(&[c.position.x as f64, c.position.y as f64, c.position.z as f64, c.yaw()]);
        }
        Array2::from_shape_vec((n, 4), out).expect("n x 4").into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self.tracks.iter().map(|t| t.name.as_str()).collect();
        match names.as_slice() {
            [one] => format!("VecEnv(track={one:?}, num_envs={}, reward={:?})", self.inner.num_envs(), self.reward_name),
            many => format!("VecEnv(tracks={many:?}, num_envs={}, reward={:?})", self.inner.num_envs(), self.reward_name),
        }
    }
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    crate::errors::register(m)?;
    m.add_class::<PyTrack>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_function(wrap_pyfunction!(load_track, m)?)?;
    m.add_function(wrap_pyfunction!(list_tracks, m)?)?;
    m.add("DEFAULT_TRACK", track::DEFAULT_TRACK)?;
    m.add("BUILTIN_TRACKS", track::BUILTIN_TRACKS.to_vec())?;
    m.add("SENSOR_NAMES", SENSOR_NAMES.to_vec())?;
    m.add("REWARDS", RewardKind::NAMES.to_vec())?;
    // The constants every env's rewards use (docs/simulator.md), so that Python code that splits
    // a drive into eq7's zones reads them from here rather than restating them.
    let p = RewardParams::default();
    let params = PyDict::new(m.py());
    for (name, value) in [
        ("alpha", p.alpha),
        ("beta", p.beta),
        ("d_curve", p.d_curve),
        ("d_approach", p.d_approach),
        ("fail_penalty", p.fail_penalty),
        ("limit", p.limit),
    ] {
        params.set_item(name, value)?;
    }
    m.add("REWARD_PARAMS", params)?;
    Ok(())
}
