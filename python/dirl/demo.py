"""The expert drives laps of a track: lap time, average and top speed.

    python -m dirl.demo [--track NAME_OR_PATH] [--laps N]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import dirl


def expert_laps(track: str = dirl.DEFAULT_TRACK, laps: int = 1, seed: int = 0) -> dict:
    """Drives `laps` laps with the expert; returns lap time (s), average and top speed (km/h)."""
    env = dirl.VecEnv(track, num_envs=1, seed=seed, max_steps=200_000)
    env.reset(seed=seed)
    names = env.sensor_names
    ix, iv = names.index("distRaced"), names.index("speedX")
    speeds, lap_times = [], []
    t0 = time.perf_counter()
    steps = 0
    while True:
        obs, _, terminated, truncated, info = env.step(env.expert_actions())
        steps += 1
        speeds.append(float(obs["sensors"][0, iv]))
        if terminated[0] or truncated[0]:
            raise RuntimeError(f"the expert's episode ended after {info['dist_raced'][0]:.0f} m")
        if info["lap"][0] > len(lap_times):
            lap_times.append(float(info["lap_time"][0]))
        if len(lap_times) >= laps:
            break
    wall = time.perf_counter() - t0
    dist = float(obs["sensors"][0, ix])
    return {
        "track": env.track.name,
        "length_m": env.track.length,
        "lap_times_s": lap_times,
        "avg_speed_kmh": dist / (steps * 0.02) * 3.6,
        "top_speed_kmh": float(np.max(speeds)),
        "sim_steps_per_s": steps / wall,
    }


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", default=dirl.DEFAULT_TRACK, help="built-in name, installed TORCS name or track XML path")
    p.add_argument("--laps", type=int, default=1)
    a = p.parse_args(argv)
    r = expert_laps(a.track, a.laps)
    print(f"{r['track']} ({r['length_m']:.1f} m): expert lap time(s) " + ", ".join(f"{t:.2f} s" for t in r["lap_times_s"]))
    print(f"average speed {r['avg_speed_kmh']:.1f} km/h, top speed {r['top_speed_kmh']:.1f} km/h "
          f"({r['sim_steps_per_s']:.0f} simulated steps/s, {r['sim_steps_per_s'] * 0.02:.0f}x real time)")


if __name__ == "__main__":
    main()
