"""dirl: deep imitation reinforcement learning for self-driving by vision, on a fast batched
Rust simulator of TORCS tracks."""
import os as _os

# Mesa's Vulkan device-select layer warns about XDG_RUNTIME_DIR on headless machines; there is
# nothing to select here.
_os.environ.setdefault("NODEVICE_SELECT", "1")
# PyTorch's OpenMP threads spin while they wait for each other. When another process (or our own
# collector thread) holds a core, a spinning thread waits for a descheduled one: one training
# step of the IL net took 1.5 s with 2 threads against 0.2 s with 1 on a busy 2-core machine,
# and 0.19 s with 2 threads that sleep instead. Takes effect if dirl is imported before torch.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from dirl._core import (  # noqa: E402
    BUILTIN_TRACKS,
    DEFAULT_TRACK,
    REWARD_PARAMS,
    REWARDS,
    SENSOR_NAMES,
    ReplayRing,
    Track,
    TrackError,
    VecEnv,
    list_tracks,
    load_track,
)
from dirl.envs import DirlEnv, DirlVectorEnv, make, make_vec
from dirl.registration import register_envs as _register_envs

_register_envs()  # the gymnasium ids dirl/Speedway-v0, ..., dirl/Track-v0

__all__ = [
    "DirlEnv",
    "DirlVectorEnv",
    "make",
    "make_vec",
    "BUILTIN_TRACKS",
    "DEFAULT_TRACK",
    "REWARD_PARAMS",
    "REWARDS",
    "SENSOR_NAMES",
    "ReplayRing",
    "Track",
    "TrackError",
    "VecEnv",
    "list_tracks",
    "load_track",
]
