"""The expert laps every track of Debian's torcs-data (road, oval and dirt) from the start line.

One car a track (image=False, default physics and expert), at rest on the start line; its
episode may not end (off the road, a barrier, backwards, a stall, or `max_steps`: the track's
length at 40 km/h) before it completes a lap. The tracks are driven together, a thread each
(stepping releases the GIL), once for the whole module. Without torcs-data the tests skip,
except under CI=true, where they fail (as tests/test_tracks.py's).
"""
from __future__ import annotations

import functools
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from conftest import in_ci

import dirl

TORCS_TRACKS = Path("/usr/share/games/torcs/tracks")
TORCS_TRACK_FILES = sorted(p for p in TORCS_TRACKS.glob("*/*/*.xml") if p.stem == p.parent.name)
MIN_KMH = 40.0  # max_steps: a lap at this average speed, plus 10 s
# The expert's lap of g-track-1 (CG Speedway number 1), docs/simulator.md.
G_TRACK_1_LAP_S = 60.4


def _missing():
    msg = f"torcs-data is not installed (no tracks under {TORCS_TRACKS}; apt-get install torcs-data)"
    if in_ci():
        pytest.fail(msg + " (CI must not skip; scripts/test.sh installs it under CI=true)")
    pytest.skip(msg)


def expert_lap(path: Path) -> dict:
    """Drives `path` with the expert until it completes a lap or its episode ends."""
    length = dirl.load_track(path).length
    env = dirl.VecEnv(path, num_envs=1, seed=0, image=False, threads=1,
                      max_steps=int(length / (MIN_KMH / 3.6) / 0.02) + 500)
    env.reset(seed=0)
    names = env.sensor_names
    while True:
        obs, _, term, trunc, info = env.step(env.expert_actions())
        if info["lap"][0] >= 1:
            return {"lap_time": float(info["lap_time"][0]), "length": length}
        if term[0] or trunc[0]:
            x = obs["sensors"][0]
            flags = [k for k in ("crashed", "off_track", "backwards", "stalled") if info[k][0]]
            return {"ended": "+".join(flags) or ("truncated" if trunc[0] else "terminated"),
                    "dist_raced": float(info["dist_raced"][0]),
                    **{k: float(x[names.index(k)]) for k in ("distFromStart", "trackPos", "speedX", "angle")}}


@functools.cache
def all_laps() -> dict[Path, dict]:
    """`expert_lap` of every torcs-data track, driven in parallel."""
    with ThreadPoolExecutor(max(2, os.cpu_count() or 2)) as pool:
        return dict(zip(TORCS_TRACK_FILES, pool.map(expert_lap, TORCS_TRACK_FILES), strict=True))


@pytest.mark.parametrize(
    "path", TORCS_TRACK_FILES or [None], ids=lambda p: f"{p.parent.parent.name}/{p.stem}" if p else "missing"
)
def test_the_expert_laps_the_torcs_data_track(path):
    if path is None:
        _missing()
    r = all_laps()[path]
    assert "ended" not in r, f"the expert's episode ended before a lap: {r}"
    avg_kmh = r["length"] / r["lap_time"] * 3.6
    assert avg_kmh > MIN_KMH, f"lap {r['lap_time']:.2f} s, average {avg_kmh:.1f} km/h"


def test_the_experts_g_track_1_lap_is_as_documented():
    path = TORCS_TRACKS / "road" / "g-track-1" / "g-track-1.xml"
    if path not in TORCS_TRACK_FILES:
        _missing()
    r = all_laps()[path]
    assert "ended" not in r, r
    assert abs(r["lap_time"] - G_TRACK_1_LAP_S) < 0.03 * G_TRACK_1_LAP_S, r
