# Type stubs of the Rust extension module dirl._core (crates/dirl-py).
from os import PathLike

import numpy as np
import numpy.typing as npt

__version__: str
DEFAULT_TRACK: str
BUILTIN_TRACKS: list[str]
SENSOR_NAMES: list[str]
REWARDS: list[str]
REWARD_PARAMS: dict[str, float]
"""The constants of every env's rewards: alpha, beta (km/h), d_curve, d_approach (m), fail_penalty, limit."""

class TrackError(ValueError):
    """A track file or name that could not be loaded (the message names file and segment)."""

class Track:
    """A loaded track (TORCS geometry: steps, spirals, elevation, banking)."""

    @property
    def name(self) -> str: ...
    @property
    def source(self) -> str: ...
    @property
    def length(self) -> float:
        """Length of the centre line (m)."""
    @property
    def width(self) -> float:
        """Width of the road (m)."""
    @property
    def closure_gap(self) -> float:
        """Distance between where the last segment ends and where the first begins (m)."""
    def centerline(self, spacing_m: float = 2.0) -> npt.NDArray[np.float64]:
        """Centre-line points (x, y, z), shape (M, 3)."""
    def d1(self, s: float) -> float:
        """Distance to the next curve at distance s along the track (m; 0 in a curve, <= 200)."""
    def pose_at(self, s: float) -> tuple[float, float, float, float, float, float]:
        """(x, y, z, heading, curvature, bank) of the centre line at distance s."""

def load_track(name_or_path: str | PathLike[str]) -> Track:
    """A built-in track by name, an installed TORCS track by name, or a TORCS track file."""

def list_tracks() -> list[str]:
    """Names of the built-in tracks, then of installed TORCS tracks."""

class VecEnv:
    """N cars on one track (`track`) or on several (`tracks`, car i on `tracks[track_of[i]]`,
    round-robin by default), stepped in parallel in Rust with the GIL released.

    Actions: float (N, 3) = (steer, throttle, brake), clipped to [-1, 1] x [0, 1] x [0, 1];
    NaN or inf raise ValueError. Auto-reset: gymnasium's NEXT_STEP mode.

    `visual_randomization`: None or False, the images of the fixed (or `appearance_seed`) look;
    True or a strength in (0, 1], each car's colours, brightness, sky, light and camera height
    and pitch are drawn from (seed, car, episode) and held for the episode (docs/rendering.md).
    """

    def __init__(
        self,
        track: str | PathLike[str] | Track | None = None,
        num_envs: int = 1,
        seed: int | None = None,
        reward: str = "eq7",
        max_steps: int = 10_000,
        threads: int | None = None,
        substeps: int = 4,
        random_start: bool = False,
        perturb: float = 0.0,
        start_speed: float = 0.0,
        range_finder_angles: list[float] | None = None,
        image: bool = True,
        image_size: tuple[int, int] = (64, 64),
        hfov: float = 65.0,
        render_backend: str | None = None,
        appearance_seed: int | None = None,
        speed_bar: bool = True,
        expert_speed: float = 1.0,
        stall_time: float = 2.0,
        stall_speed: float = 5.0,
        action_repeat: int = 1,
        tracks: list[str | PathLike[str] | Track] | None = None,
        track_of: list[int] | None = None,
        visual_randomization: bool | float | None = None,
    ) -> None: ...
    @property
    def num_envs(self) -> int: ...
    @property
    def sensor_names(self) -> list[str]: ...
    @property
    def reward_name(self) -> str: ...
    @property
    def track(self) -> Track:
        """The first (or only) track of the batch."""
    @property
    def tracks(self) -> list[Track]:
        """Every track of the batch, in the order `track_of` indexes them."""
    @property
    def track_of(self) -> npt.NDArray[np.int64]:
        """The track index of each car, (N,)."""
    @property
    def max_steps(self) -> int: ...
    @property
    def action_repeat(self) -> int:
        """Control steps (20 ms) each `step` holds its action for; rewards are summed."""
    def reset(
        self, seed: int | None = None, track_of: list[int] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """New episodes for every car; `track_of` first moves each car to that track index."""
    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]: ...
    def expert_actions(self) -> npt.NDArray[np.float32]:
        """The expert's (steer, throttle, brake) for every car's current state, (N, 3)."""
    def place(self, index: int, s: float, lateral: float = 0.0, yaw_error: float = 0.0, speed: float = 0.0) -> None:
        """Starts a new episode for car `index` at distance s, lateral m left, yaw_error rad, speed km/h."""
    def observe(self) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]: ...
    def car_poses(self) -> npt.NDArray[np.float64]:
        """(x, y, z, heading) of every car, (N, 4)."""

class ReplayRing:
    """Fixed-capacity, lock-free replay ring of transitions; each observation stored once.

    ``capacity`` slots: one per transition plus one per episode start. See docs/replay.md.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...] | list[int],
        obs_dtype: npt.DTypeLike,
        action_dim: int = 3,
        seed: int = 0,
    ) -> None: ...
    def add_batch(
        self,
        obs: npt.ArrayLike,
        actions: npt.ArrayLike,
        rewards: npt.ArrayLike,
        terminated: npt.ArrayLike,
        truncated: npt.ArrayLike,
        next_obs: npt.ArrayLike,
        stream: int = 0,
    ) -> None:
        """One step of N envs (leading N). ``next_obs`` of an episode's last step must be its
        true final observation. ``stream`` (0..16): one per concurrently inserting thread."""
    def sample(self, batch_size: int, out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        """Uniform draw (with replacement) of complete transitions: ``obs``, ``actions``,
        ``rewards``, ``next_obs``, ``terminated`` (bool), ``truncated`` (bool), ``indices``
        (int64 ring slots). ``out``: a dict from an earlier call, refilled in place."""
    def __len__(self) -> int: ...
    def save(self, path: str | PathLike[str]) -> None: ...
    @staticmethod
    def load(path: str | PathLike[str]) -> ReplayRing: ...
    @property
    def capacity(self) -> int: ...
    @property
    def obs_shape(self) -> tuple[int, ...]: ...
    @property
    def obs_dtype(self) -> str: ...
    @property
    def action_dim(self) -> int: ...
    @property
    def seed(self) -> int: ...
    @property
    def nbytes(self) -> int: ...
    @property
    def slots_written(self) -> int: ...
    def __repr__(self) -> str: ...

def _debug_panic(where: str) -> None:
    """For tests only: panics inside Rust, ``where`` = "here" (GIL held), "detached" (GIL
    released), "pool" (a rayon worker thread, as in VecEnv.step) or "global" (rayon's global
    pool, as in ReplayRing.sample). Raises ``pyo3_runtime.PanicException``, a
    ``BaseException``: the interpreter and every object stay usable."""
