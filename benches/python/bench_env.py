"""Rendered env steps per second (physics + sensors + image delivered to numpy) for N = 1, 16,
64, 256 cars, side by side in the same run with gymnasium's CarRacing-v3 (96x96 pixel
observations, stepped the way its users step it: a SyncVectorEnv), with the share of a dirl
step spent in physics and in drawing + readback. `--action-repeat k` also times steps that hold
their action for k control steps (one image per step) and reports simulated 20 ms control
steps per second for both. `--tracks a,b,...` also times one batch whose cars drive all those
tracks (round-robin) against a batch on each track alone, at the largest N.

    python benches/python/bench_env.py [--repeats 3] [--seconds 3] [--action-repeat 4] [--tracks ...]
"""
from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import dirl


def bench_dirl(n: int, seconds: float, image: bool = True, action_repeat: int = 1, tracks: list[str] | None = None) -> float:
    """Env steps (actions) per second, summed over the cars (on `tracks`, round-robin, if given)."""
    where = {"tracks": tracks} if tracks else {"track": dirl.DEFAULT_TRACK}
    env = dirl.VecEnv(**where, num_envs=n, seed=0, random_start=True, image=image, action_repeat=action_repeat)
    env.reset(seed=0)
    actions = np.tile(np.array([[0.0, 0.6, 0.0]], np.float32), (n, 1))
    for _ in range(5):
        env.step(env.expert_actions())
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        actions = env.expert_actions()
        env.step(actions)
        steps += n
    return steps / (time.perf_counter() - t0)


def bench_carracing(n: int, seconds: float) -> float:
    import gymnasium as gym

    envs = gym.vector.SyncVectorEnv([lambda: gym.make("CarRacing-v3") for _ in range(n)])
    envs.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        envs.step(envs.action_space.sample())
        steps += n
    envs.close()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--sizes", default="1,16,64,256")
    p.add_argument("--action-repeat", type=int, default=0, help="also time this action repeat (0: no)")
    p.add_argument("--tracks", default="", help="comma-separated tracks for the multi-track batch (names or files)")
    a = p.parse_args()
    sizes = [int(x) for x in a.sizes.split(",")]
    env = dirl.VecEnv(dirl.DEFAULT_TRACK, num_envs=1)
    print(f"renderer: {env.render_adapter}")
    cr = statistics.median(bench_carracing(1, a.seconds) for _ in range(a.repeats))
    cr8 = statistics.median(bench_carracing(8, a.seconds) for _ in range(a.repeats))
    print(f"CarRacing-v3 SyncVectorEnv: N=1 {cr:.0f} steps/s, N=8 {cr8:.0f} steps/s")
    print("| N | dirl rendered steps/s | dirl sensors-only steps/s | physics share | x CarRacing (N=8) |")
    print("|---:|---:|---:|---:|---:|")
    for n in sizes:
        r = statistics.median(bench_dirl(n, a.seconds) for _ in range(a.repeats))
        s = statistics.median(bench_dirl(n, a.seconds, image=False) for _ in range(a.repeats))
        physics_share = r / s  # time per step without images / with images
        print(f"| {n} | {r:,.0f} | {s:,.0f} | {100 * physics_share:.0f} % | {r / cr8:.0f}x |", flush=True)
    if a.action_repeat > 1:
        k = a.action_repeat
        print(f"| N | rendered control steps/s, repeat 1 | repeat {k}: actions/s | repeat {k}: control steps/s | ratio |")
        print("|---:|---:|---:|---:|---:|")
        for n in sizes:
            # Interleaved, so that both see the same machine load.
            one, rep = [], []
            for _ in range(a.repeats):
                one.append(bench_dirl(n, a.seconds))
                rep.append(bench_dirl(n, a.seconds, action_repeat=k))
            r1, rk = statistics.median(one), statistics.median(rep)
            print(f"| {n} | {r1:,.0f} | {rk:,.0f} | {k * rk:,.0f} | {k * rk / r1:.2f}x |", flush=True)
    if a.tracks:
        # The same N cars as one batch over all the tracks, against a batch on each track alone
        # (tracks differ in triangles a view and in barrier shapes): the multi-track batch
        # should cost what its cars cost on their own tracks, i.e. the harmonic mean of the
        # single-track rates.
        tracks, n = a.tracks.split(","), max(sizes)
        single = {t: [] for t in tracks}
        many = []
        for _ in range(a.repeats):  # interleaved, so that all see the same machine load
            for t in tracks:
                single[t].append(bench_dirl(n, a.seconds, tracks=[t]))
            many.append(bench_dirl(n, a.seconds, tracks=tracks))
        rates = {t: statistics.median(v) for t, v in single.items()}
        hmean = len(rates) / sum(1 / r for r in rates.values())
        rm = statistics.median(many)
        print("| track (N = %d, alone) | rendered steps/s |" % n)
        print("|---|---:|")
        for t, r in rates.items():
            print(f"| {t.rsplit('/', 1)[-1]} | {r:,.0f} |")
        print(f"| harmonic mean of the {len(tracks)} | {hmean:,.0f} |")
        print(f"| **all {len(tracks)} in one batch** | **{rm:,.0f}** ({rm / hmean:.2f}x the harmonic mean) |", flush=True)

if __name__ == "__main__":
    main()
