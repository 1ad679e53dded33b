"""dirl: deep imitation reinforcement learning for self-driving by vision, on a fast batched
Rust simulator of TORCS tracks."""
import os as _os

# Mesa's Vulkan device-select layer warns about XDG_RUNTIME_DIR on headless machines; there is
# nothing to select here.
_os.environ.setdefault("NODEVICE_SELECT", "1")

from dirl._core import (  # noqa: E402
    BUILTIN_TRACKS,
    DEFAULT_TRACK,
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

__all__ = [
    "DirlEnv",
    "DirlVectorEnv",
    "make",
    "make_vec",
    "BUILTIN_TRACKS",
    "DEFAULT_TRACK",
    "REWARDS",
    "SENSOR_NAMES",
    "ReplayRing",
    "Track",
    "TrackError",
    "VecEnv",
    "list_tracks",
    "load_track",
]
