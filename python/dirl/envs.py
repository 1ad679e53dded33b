"""Gymnasium front ends of the Rust `VecEnv`: `make_vec` (a `gymnasium.vector.VectorEnv`) and
`make` (a `gymnasium.Env` for one car).

Observations are dicts: `"sensors"` float32 with the SCR sensors named in `sensor_names`
(bounds from `sensor_bounds`), and `"image"` uint8 unless `image=False`. Actions are float32
(steer, throttle, brake); values outside [-1, 1] x [0, 1] x [0, 1] are clipped, NaN and inf raise
ValueError. Auto-reset of the vector env is gymnasium's NEXT_STEP mode
(`metadata["autoreset_mode"]`). Both envs carry their gymnasium `spec` (see
`dirl.registration`), whether built here or by `gymnasium.make` / `gymnasium.make_vec`.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from dirl import _core
from dirl.registration import spec_for

ACTION_LOW = np.array([-1.0, 0.0, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([1.0, 1.0, 1.0], dtype=np.float32)


# Bounds the simulator guarantees (crates/dirl-sim/src/env.rs, docs/simulator.md). The others
# (trackPos, the speeds, distRaced, wheelSpinVel_*, z) have none: a car can leave the road by any
# distance before the step that ends its episode, and nothing caps its speed or wheel spin.
_FIXED_BOUNDS = {
    "angle": (-np.pi, np.pi),  # wrapped into [-pi, pi]
    "rpm": (0.0, 10_000.0),  # held between idle (900) and the limiter plus 200 (9352)
    "gear": (-1.0, 6.0),  # reverse, neutral, 1..6
    "d1": (0.0, 200.0),  # capped at 200 m
}
_RANGE_FINDER_BOUNDS = (-1.0, 200.0)  # [0, 200] m on the road, -1 off it


def sensor_bounds(track_length: float, max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """float32 (low, high) of each sensor in `SENSOR_NAMES` order, on a track `track_length` m
    long with episodes of at most `max_steps` control steps: `distFromStart` in [0, length],
    `damage` (control steps with a barrier contact) in [0, max_steps], the range finders
    `track_*` in [-1, 200], `angle` [-pi, pi], `rpm` [0, 10000], `gear` [-1, 6], `d1` [0, 200];
    -inf/inf for the sensors without bounds."""
    bounds = dict(_FIXED_BOUNDS, distFromStart=(0.0, track_length), damage=(0.0, float(max_steps)))
    low, high = [], []
    for name in _core.SENSOR_NAMES:
        lo, hi = _RANGE_FINDER_BOUNDS if name.startswith("track_") else bounds.get(name, (-np.inf, np.inf))
        low.append(lo)
        high.append(hi)
    # float32 rounding is monotonic, so a value within the float64 bounds stays within these.
    return np.array(low, dtype=np.float32), np.array(high, dtype=np.float32)


def _single_spaces(core: _core.VecEnv, channels_last: bool) -> tuple[spaces.Dict, spaces.Box]:
    """The observation and action spaces of one car of `core` (shared by both envs)."""
    low, high = sensor_bounds(max(t.length for t in core.tracks), core.max_steps)
    d = {"sensors": spaces.Box(low, high, dtype=np.float32)}
    if core.image_size is not None:
        h, w = core.image_size
        shape = (h, w, 3) if channels_last else (3, h, w)
        d["image"] = spaces.Box(0, 255, shape=shape, dtype=np.uint8)
    act = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
    return spaces.Dict(d), act


def _with_masks(info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Adds gymnasium's `_key` masks to the core's info arrays: a mask is True where its value is
    real. Every key is real for every car on every step (the state of the episode it is in, the
    new one on a reset step) except `lap_time`, the time of the last completed lap, which exists
    only once the episode has completed one (`lap >= 1`; the core writes 0 before)."""
    out = dict(info)
    for key, value in info.items():
        out["_" + key] = np.ones(len(value), dtype=bool)
    if "lap_time" in info:
        out["_lap_time"] = info["lap"] >= 1
    return out


class DirlVectorEnv(VectorEnv):
    """N cars on one track, stepped together in Rust (see `dirl._core.VecEnv` for arguments).

    NEXT_STEP auto-reset: the step that ends a car's episode returns its final observation with
    `terminated` or `truncated`; the next step ignores that car's action and returns its reset
    observation with reward 0 and both flags False; the other cars are not affected. Images
    are (3, H, W). Info arrays come with `_key` masks (see `_with_masks`).

    Several tracks in one batch: `tracks=[...]` instead of `track` (names, files or
    `dirl.Track`s), cars assigned round-robin or by `track_of=[k0, k1, ...]`; `info["track"]`
    is each car's track index, and `reset(options={"track_of": [...]})` moves cars to other
    tracks of the batch (a curriculum). One physics step and one render batch cover all cars."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, track: str | _core.Track | None = None, num_envs: int = 1, **kwargs: Any):
        if track is None and kwargs.get("tracks") is None:
            track = _core.DEFAULT_TRACK
        self.core = _core.VecEnv(track, num_envs=num_envs, **kwargs)
        self.num_envs = self.core.num_envs
        self.single_observation_space, self.single_action_space = _single_spaces(self.core, False)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.sensor_names = list(self.core.sensor_names)
        self.spec = spec_for(track, kwargs, num_envs=self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts new episodes for every car; `seed` (one int) re-seeds the whole batch;
        `options={"track_of": [...]}` first moves each car to that track index of the batch."""
        if isinstance(seed, (list, tuple)):
            raise TypeError("dirl seeds the whole batch from one int; pass seed=int")
        options = dict(options or {})
        track_of = options.pop("track_of", None)
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: dirl takes 'track_of'")
        if track_of is not None:
            track_of = [int(k) for k in np.asarray(track_of).reshape(-1)]
        obs, info = self.core.reset(seed, track_of=track_of)
        return obs, _with_masks(info)

    def step(self, actions):
        """Steps every car with its row of `actions` (N, 3)."""
        obs, reward, terminated, truncated, info = self.core.step(actions)
        return obs, reward, terminated, truncated, _with_masks(info)

    def expert_actions(self) -> np.ndarray:
        """The expert's (steer, throttle, brake) for every car, float32 (N, 3)."""
        return self.core.expert_actions()


class DirlEnv(gym.Env):
    """One car (see `dirl._core.VecEnv` for the keyword arguments). With images (the
    default), `obs["image"]` is uint8 (H, W, 3), as gymnasium and SB3 expect, and
    `render()` (render_mode "rgb_array") returns the same frame. `info` holds the core's
    values as Python scalars; `lap_time` only once a lap is complete (as the vector env's
    `_lap_time` mask says)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, track: str | _core.Track = _core.DEFAULT_TRACK, render_mode: str | None = None, **kwargs: Any):
        kwargs.pop("num_envs", None)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.core = _core.VecEnv(track, num_envs=1, **kwargs)
        if self.core.image_size is None:
            if render_mode == "rgb_array":
                raise ValueError("render_mode 'rgb_array' needs images (image=True)")
            self.metadata = {**self.metadata, "render_modes": []}  # nothing to render
        self.render_mode = render_mode
        self.observation_space, self.action_space = _single_spaces(self.core, True)
        self.sensor_names = list(self.core.sensor_names)
        self._frame: np.ndarray | None = None
        spec_kwargs = kwargs if render_mode is None else {"render_mode": render_mode, **kwargs}
        self.spec = spec_for(track, spec_kwargs)

    def _one(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {k: v[0] for k, v in obs.items()}
        if "image" in out:
            out["image"] = np.ascontiguousarray(out["image"].transpose(1, 2, 0))
            self._frame = out["image"]
        return out

    def render(self) -> np.ndarray | None:
        """The last observation's camera frame (H, W, 3) with render_mode "rgb_array", else None."""
        if self.render_mode != "rgb_array":
            return None
        return None if self._frame is None else self._frame.copy()

    @staticmethod
    def _one_info(info: dict[str, np.ndarray]) -> dict[str, Any]:
        masks = _with_masks(info)
        return {k: v[0].item() for k, v in info.items() if masks["_" + k][0]}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Starts a new episode; `seed` re-seeds the car."""
        super().reset(seed=seed)
        obs, info = self.core.reset(seed)
        return self._one(obs), self._one_info(info)

    def step(self, action):
        """Applies `action` (steer, throttle, brake) for one step."""
        action = np.asarray(action)
        if action.shape != (3,):
            raise ValueError(f"action must have shape (3,) (steer, throttle, brake), got {action.shape}")
        obs, reward, terminated, truncated, info = self.core.step(action[None, :])
        return self._one(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), self._one_info(info)

    def expert_action(self) -> np.ndarray:
        """The expert's (steer, throttle, brake) for the car's current state."""
        return self.core.expert_actions()[0]


def make_vec(track: str | _core.Track | None = None, num_envs: int = 1, **kwargs: Any) -> DirlVectorEnv:
    """A `gymnasium.vector.VectorEnv` of `num_envs` cars on `track` (default: the default
    track), or on several tracks with `tracks=[...]` (see `DirlVectorEnv`)."""
    return DirlVectorEnv(track, num_envs=num_envs, **kwargs)


def make(track: str | _core.Track = _core.DEFAULT_TRACK, **kwargs: Any) -> DirlEnv:
    """A `gymnasium.Env` with one car on `track`."""
    return DirlEnv(track, **kwargs)
