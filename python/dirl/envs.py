"""Gymnasium front ends of the Rust `VecEnv`: `make_vec` (a `gymnasium.vector.VectorEnv`) and
`make` (a `gymnasium.Env` for one car).

Observations are dicts: `"sensors"` float32 with the SCR sensors named in `sensor_names`.
Actions are float32 (steer, throttle, brake); values outside [-1, 1] x [0, 1] x [0, 1] are
clipped, NaN and inf raise ValueError. Auto-reset of the vector env is gymnasium's NEXT_STEP
mode (`metadata["autoreset_mode"]`).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv

from dirl import _core

ACTION_LOW = np.array([-1.0, 0.0, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([1.0, 1.0, 1.0], dtype=np.float32)


def _single_spaces(image_size: tuple[int, int] | None, channels_last: bool) -> tuple[spaces.Dict, spaces.Box]:
    k = len(_core.SENSOR_NAMES)
    d = {"sensors": spaces.Box(-np.inf, np.inf, shape=(k,), dtype=np.float32)}
    if image_size is not None:
        h, w = image_size
        shape = (h, w, 3) if channels_last else (3, h, w)
        d["image"] = spaces.Box(0, 255, shape=shape, dtype=np.uint8)
    act = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
    return spaces.Dict(d), act


def _with_masks(info: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Adds gymnasium's `_key` masks (every env has every key) to a dict of arrays."""
    out = dict(info)
    for key, value in info.items():
        out["_" + key] = np.ones(len(value), dtype=bool)
    return out


class DirlVectorEnv(VectorEnv):
    """N cars on one track, stepped together in Rust (see `dirl._core.VecEnv` for arguments)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(self, track: str | _core.Track = _core.DEFAULT_TRACK, num_envs: int = 1, **kwargs: Any):
        self.core = _core.VecEnv(track, num_envs=num_envs, **kwargs)
        self.num_envs = self.core.num_envs
        self.single_observation_space, self.single_action_space = _single_spaces(self.core.image_size, False)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.sensor_names = list(self.core.sensor_names)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            raise TypeError("dirl seeds the whole batch from one int; pass seed=int")
        obs, info = self.core.reset(seed)
        return obs, _with_masks(info)

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.core.step(actions)
        return obs, reward, terminated, truncated, _with_masks(info)

    def expert_actions(self) -> np.ndarray:
        return self.core.expert_actions()


class DirlEnv(gym.Env):
    """One car (see `dirl._core.VecEnv` for the keyword arguments). With images (the
    default), `obs["image"]` is uint8 (H, W, 3), as gymnasium and SB3 expect, and
    `render()` (render_mode "rgb_array") returns the same frame."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, track: str | _core.Track = _core.DEFAULT_TRACK, render_mode: str | None = None, **kwargs: Any):
        kwargs.pop("num_envs", None)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.core = _core.VecEnv(track, num_envs=1, **kwargs)
        if render_mode == "rgb_array" and self.core.image_size is None:
            raise ValueError("render_mode 'rgb_array' needs images (image=True)")
        self.render_mode = render_mode
        self.observation_space, self.action_space = _single_spaces(self.core.image_size, True)
        self.sensor_names = list(self.core.sensor_names)
        self._frame: np.ndarray | None = None

    def _one(self, obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        out = {k: v[0] for k, v in obs.items()}
        if "image" in out:
            out["image"] = np.ascontiguousarray(out["image"].transpose(1, 2, 0))
            self._frame = out["image"]
        return out

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return None if self._frame is None else self._frame.copy()

    @staticmethod
    def _one_info(info: dict[str, np.ndarray]) -> dict[str, Any]:
        return {k: v[0].item() for k, v in info.items()}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.core.reset(seed)
        return self._one(obs), self._one_info(info)

    def step(self, action):
        action = np.asarray(action)
        if action.shape != (3,):
            raise ValueError(f"action must have shape (3,) (steer, throttle, brake), got {action.shape}")
        obs, reward, terminated, truncated, info = self.core.step(action[None, :])
        return self._one(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), self._one_info(info)

    def expert_action(self) -> np.ndarray:
        return self.core.expert_actions()[0]


def make_vec(track: str | _core.Track = _core.DEFAULT_TRACK, num_envs: int = 1, **kwargs: Any) -> DirlVectorEnv:
    """A `gymnasium.vector.VectorEnv` of `num_envs` cars on `track`."""
    return DirlVectorEnv(track, num_envs=num_envs, **kwargs)


def make(track: str | _core.Track = _core.DEFAULT_TRACK, **kwargs: Any) -> DirlEnv:
    """A `gymnasium.Env` with one car on `track`."""
    return DirlEnv(track, **kwargs)
