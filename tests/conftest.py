"""Shared fixtures: the real TORCS track files the tests use; and `expert_rollout`.

They are looked for in ../shared/tracks (beside the checkout), $DIRL_SHARED_TRACKS, then an
installed torcs-data. Outside CI a missing file skips with the reason; with CI=true it fails.
"""
from __future__ import annotations

import os
from pathlib import Path

import pytest

# PyTorch's OpenMP threads spin while they wait; `import dirl` turns that off, but only when it
# comes before torch's import, which a test module may not ensure. Spinning threads beside
# another process on 2 cores made one small DDPG update take 75-190 ms instead of 14.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

ROOT = Path(__file__).resolve().parent.parent
SHARED_TRACKS = {  # name: length in m as TORCS builds it (../shared/tracks/README.md)
    "g-track-1": 2057.56,
    "g-track-2": 3185.83,
    "g-track-3": 2843.09,
    "street-1": 3823.04,
}


def expert_rollout(env, steps):
    """`steps` steps of `env` (a dirl.VecEnv) driven by its expert: (sensors, rewards,
    terminated, truncated) copies per step, for bit-exact comparisons."""
    out = []
    for _ in range(steps):
        obs, rew, term, trunc, _ = env.step(env.expert_actions())
        out.append((obs["sensors"].copy(), rew.copy(), term.copy(), trunc.copy()))
    return out


def find_shared_track(name: str) -> Path | None:
    candidates = []
    if os.environ.get("DIRL_SHARED_TRACKS"):
        candidates.append(Path(os.environ["DIRL_SHARED_TRACKS"]) / f"{name}.xml")
    candidates.append(ROOT.parent / "shared" / "tracks" / f"{name}.xml")
    for cat in ("road", "oval", "dirt"):
        candidates.append(Path(f"/usr/share/games/torcs/tracks/{cat}/{name}/{name}.xml"))
    return next((p for p in candidates if p.is_file()), None)


def in_ci() -> bool:
    return os.environ.get("CI", "").lower() in ("1", "true", "yes")


@pytest.fixture
def shared_track():
    """Returns a function name -> Path of a real TORCS track (skips or fails when missing)."""

    def get(name: str) -> Path:
        p = find_shared_track(name)
        if p is None:
            msg = f"TORCS track {name}.xml not found in ../shared/tracks, $DIRL_SHARED_TRACKS or torcs-data"
            if in_ci():
                pytest.fail(msg + " (CI must not skip)")
            pytest.skip(msg)
        return p

    return get
