"""dirl: deep imitation reinforcement learning for self-driving by vision, on a fast batched
Rust simulator of TORCS tracks."""
from dirl._core import (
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
