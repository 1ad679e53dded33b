"""Benchmark of dirl._core.ReplayRing against Stable-Baselines3's ReplayBuffer and a plain
numpy ring, side by side in one run (the machine is noisy: compare the ratios).

    python benches/python/bench_replay.py [--quick]

Measures, for 64x64x3 uint8 images and for 128-float features: insertion (add of N=8 envs
a step), sample(256) (obs, next_obs, actions, rewards, dones), and, for images, the bytes
gathered per second against a plain numpy copy of the same size (out of cache). Every ring
is filled with random data before timing. Prints a markdown table (medians of repeats).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import threading
import time

import numpy as np

from dirl._core import ReplayRing

N_ENVS = 8
BATCH = 256


def median_time(fn, calls, repeats):
    """Median seconds per call over `repeats` runs of `calls` calls."""
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        ts.append((time.perf_counter() - t0) / calls)
    return statistics.median(ts)


class NumpyRing:
    """The obvious numpy ring: obs and next_obs arrays, fancy-index gather."""

    def __init__(self, capacity, shape, dtype, seed=0):
        self.obs = np.zeros((capacity, *shape), dtype)
        self.next_obs = np.zeros((capacity, *shape), dtype)
        self.actions = np.zeros((capacity, 3), np.float32)
        self.rewards = np.zeros(capacity, np.float32)
        self.dones = np.zeros(capacity, bool)
        self.cap, self.pos, self.full = capacity, 0, False
        self.rng = np.random.default_rng(seed)

    def add(self, obs, act, rew, done, next_obs):
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.cap
        self.obs[idx], self.next_obs[idx], self.actions[idx] = obs, next_obs, act
        self.rewards[idx], self.dones[idx] = rew, done
        self.pos = (self.pos + n) % self.cap
        self.full = self.full or self.pos < n

    def sample(self, b):
        i = self.rng.integers(0, self.cap if self.full else self.pos, b)
        return self.obs[i], self.actions[i], self.rewards[i], self.next_obs[i], self.dones[i]


def make_batch(rng, shape, dtype, n=N_ENVS):
    if dtype == np.uint8:
        o = rng.integers(0, 256, (n, *shape), dtype=np.uint8)
        x = rng.integers(0, 256, (n, *shape), dtype=np.uint8)
    else:
        o = rng.standard_normal((n, *shape), dtype=np.float32)
        x = rng.standard_normal((n, *shape), dtype=np.float32)
    return dict(obs=o, actions=rng.random((n, 3), dtype=np.float32), rewards=rng.random(n, dtype=np.float32),
                terminated=np.zeros(n, bool), truncated=np.zeros(n, bool), next_obs=x)


def fill_ours(ring, shape, dtype, steps, rng):
    """A continuous random stream per env (next obs of a step = obs of the next step)."""
    cur = make_batch(rng, shape, dtype)["obs"]
    for _ in range(steps):
        b = make_batch(rng, shape, dtype)
        b["obs"] = cur
        ring.add_batch(**b)
        cur = b["next_obs"]


def sb3_buffer(capacity, shape, dtype):
    import gymnasium as gym
    from stable_baselines3.common.buffers import ReplayBuffer

    low, high = (0, 255) if dtype == np.uint8 else (-np.inf, np.inf)
    obs_space = gym.spaces.Box(low, high, shape, dtype)
    act_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    return ReplayBuffer(capacity, obs_space, act_space, device="cpu", n_envs=N_ENVS,
                        handle_timeout_termination=False)


def bench(kind, shape, dtype, capacity, quick):
    rng = np.random.default_rng(0)
    rows = {}
    reps, calls_s, calls_i = (3, 20, 50) if quick else (7, 60, 200)
    frame_bytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    steps = capacity // N_ENVS

    # --- dirl ReplayRing ---
    ring = ReplayRing(capacity, shape, dtype, seed=0)
    fill_ours(ring, shape, dtype, steps, rng)
    b = make_batch(rng, shape, dtype)
    b["obs"] = b["next_obs"]  # a continuing stream: obs = previous next_obs
    ins = median_time(lambda: ring.add_batch(**b), calls_i, reps)
    smp = median_time(lambda: ring.sample(BATCH), calls_s, reps)
    out = ring.sample(BATCH)
    smp_out = median_time(lambda: ring.sample(BATCH, out=out), calls_s, reps)
    rows["dirl ReplayRing"] = (ins, smp, smp_out)

    # Insertion from 2 threads vs 1 (each thread its own stream), same total work.
    per_thread = calls_i * 2

    def run_threads(k):
        bs = [make_batch(np.random.default_rng(10 + t), shape, dtype) for t in range(k)]
        def work(t):
            for _ in range(per_thread * 2 // k):
                ring.add_batch(**bs[t], stream=t)
        ts = [threading.Thread(target=work, args=(t,)) for t in range(k)]
        t0 = time.perf_counter()
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        return (per_thread * 2 * N_ENVS) / (time.perf_counter() - t0)
    one = statistics.median(run_threads(1) for _ in range(reps))
    two = statistics.median(run_threads(2) for _ in range(reps))
    del ring

    # --- SB3 ReplayBuffer ---
    sb3 = sb3_buffer(capacity, shape, dtype)
    per_env = capacity // N_ENVS
    for arr in (sb3.observations, sb3.next_observations):
        if dtype == np.uint8:
            arr[...] = rng.integers(0, 256, arr.shape, dtype=np.uint8)
        else:
            arr[...] = rng.standard_normal(arr.shape, dtype=np.float32)
    sb3.pos, sb3.full = per_env - 1, True
    sb3.pos = 0
    infos = [{} for _ in range(N_ENVS)]
    ins = median_time(lambda: sb3.add(b["obs"], b["next_obs"], b["actions"], b["rewards"], b["terminated"], infos),
                      calls_i, reps)
    smp = median_time(lambda: sb3.sample(BATCH), calls_s, reps)
    rows["SB3 ReplayBuffer"] = (ins, smp, None)
    del sb3

    # --- numpy ring ---
    nr = NumpyRing(capacity, shape, dtype)
    for arr in (nr.obs, nr.next_obs):
        if dtype == np.uint8:
            arr[...] = rng.integers(0, 256, arr.shape, dtype=np.uint8)
        else:
            arr[...] = rng.standard_normal(arr.shape, dtype=np.float32)
    nr.full = True
    ins = median_time(lambda: nr.add(b["obs"], b["actions"], b["rewards"], b["terminated"], b["next_obs"]),
                      calls_i, reps)
    smp = median_time(lambda: nr.sample(BATCH), calls_s, reps)
    rows["numpy ring"] = (ins, smp, None)
    del nr

    # --- plain copy of the same size, out of cache ---
    nbytes = 2 * BATCH * frame_bytes  # obs + next_obs gathered
    src = rng.integers(0, 256, 256 * 2**20 // nbytes * nbytes, dtype=np.uint8).reshape(-1, nbytes)
    dst = np.empty(nbytes, np.uint8)
    k = [0]

    def copy():
        np.copyto(dst, src[k[0] % len(src)])
        k[0] += 1
    cp = median_time(copy, calls_s * 4, reps)
    return rows, one, two, cp, nbytes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--image-capacity", type=int, default=50_000)
    ap.add_argument("--feature-capacity", type=int, default=100_000)
    a = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    for kind, shape, dtype, cap in [("image 3x64x64 uint8", (3, 64, 64), np.uint8, a.image_capacity),
                                    ("features 128 float32", (128,), np.float32, a.feature_capacity)]:
        rows, one, two, cp, nbytes = bench(kind, shape, dtype, cap, a.quick)
        print(f"\n## {kind}, capacity {cap}, N={N_ENVS} envs an insert, sample({BATCH})\n")
        print("| buffer | insert (transitions/s) | sample(256) (batches/s) | sample(256, out=) (batches/s) |")
        print("|---|---:|---:|---:|")
        for name, (ins, smp, so) in rows.items():
            print(f"| {name} | {N_ENVS / ins:,.0f} | {1 / smp:,.0f} | {'' if so is None else f'{1 / so:,.0f}'} |")
        ours, sb3 = rows["dirl ReplayRing"][1], rows["SB3 ReplayBuffer"][1]
        print(f"\nsample(256) vs SB3: {sb3 / ours:.1f}x; vs numpy ring: {rows['numpy ring'][1] / ours:.1f}x")
        print(f"insert from 2 threads vs 1: {two:,.0f} vs {one:,.0f} transitions/s ({two / one:.2f}x)")
        gb = nbytes / ours / 2**30
        gb_out = nbytes / rows["dirl ReplayRing"][2] / 2**30
        cgb = nbytes / cp / 2**30
        print(f"gather bandwidth ({nbytes / 1e6:.1f} MB of obs+next_obs a batch): {gb:.2f} GiB/s "
              f"({gb_out:.2f} GiB/s with out=) vs plain copy {cgb:.2f} GiB/s: {gb / cgb:.0%} ({gb_out / cgb:.0%})")


if __name__ == "__main__":
    main()
