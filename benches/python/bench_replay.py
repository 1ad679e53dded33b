"""Benchmark of dirl._core.ReplayRing against Stable-Baselines3's ReplayBuffer and a plain
numpy ring, side by side in one run (the machine is noisy: compare the ratios).

    python benches/python/bench_replay.py [--quick]

Measures, for 64x64x3 uint8 images and for 128-float features: insertion (add of N=8 envs
a step), sample(256) (obs, next_obs, actions, rewards, dones), and, for images, the bytes
gathered per second against a plain numpy copy of the same size. Every ring is filled with
random data before timing; the contenders are timed in turns (round-robin over the repeats).
Prints a markdown table (medians of repeats). Its peer, Stable-Baselines3, is not a
dependency of dirl: `pip install stable-baselines3` into the venv first.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from dirl._core import ReplayRing

N_ENVS = 8
BATCH = 256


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

    try:
        from stable_baselines3.common.buffers import ReplayBuffer
    except ImportError as e:
        raise SystemExit("bench_replay.py compares against Stable-Baselines3's ReplayBuffer: "
                         "pip install stable-baselines3 (not a dependency of dirl)") from e

    low, high = (0, 255) if dtype == np.uint8 else (-np.inf, np.inf)
    obs_space = gym.spaces.Box(low, high, shape, dtype)
    act_space = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)
    return ReplayBuffer(capacity, obs_space, act_space, device="cpu", n_envs=N_ENVS,
                        handle_timeout_termination=False)


def interleaved(fns, calls, repeats):
    """Median seconds per call of each of `fns`, timed in turns (round-robin over the repeats)
    so that the machine's drifts hit every contender alike. The order of the turns is
    shuffled every repeat (fixed seed): how fast a contender runs depends on who ran just
    before it (an identical second `dirl` entry, right after the first, sampled features at
    45 us a call against 52 us for the first, which always followed the 2-thread copy), and a
    fixed order, or a rotation of it, gives every contender the same predecessor each time."""
    for f in fns.values():
        f()
    ts = {k: [] for k in fns}
    order = random.Random(0)
    for _ in range(repeats):
        names = list(fns)
        order.shuffle(names)
        for k in names:
            f = fns[k]
            t0 = time.perf_counter()
            for _ in range(calls):
                f()
            ts[k].append((time.perf_counter() - t0) / calls)
    return {k: statistics.median(v) for k, v in ts.items()}


def fill_random(arr, rng, dtype):
    if dtype == np.uint8:
        arr[...] = rng.integers(0, 256, arr.shape, dtype=np.uint8)
    else:
        arr[...] = rng.standard_normal(arr.shape, dtype=np.float32)


def bench(kind, shape, dtype, capacity, quick):
    rng = np.random.default_rng(0)
    reps, calls_s, calls_i = (5, 20, 50) if quick else (15, 40, 200)
    frame_bytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
    steps = capacity // N_ENVS

    # All three buffers, filled with random data, live side by side; they are timed in turns.
    ring = ReplayRing(capacity, shape, dtype, seed=0)
    fill_ours(ring, shape, dtype, steps, rng)
    sb3 = sb3_buffer(capacity, shape, dtype)
    for arr in (sb3.observations, sb3.next_observations):
        fill_random(arr, rng, dtype)
    sb3.pos, sb3.full = 0, True
    nr = NumpyRing(capacity, shape, dtype)
    for arr in (nr.obs, nr.next_obs):
        fill_random(arr, rng, dtype)
    nr.full = True

    # A plain copy of the bytes of one batch's obs + next_obs, from a source bigger than L2.
    nbytes = 2 * BATCH * frame_bytes
    src = rng.integers(0, 256, 256 * 2**20 // nbytes * nbytes, dtype=np.uint8).reshape(-1, nbytes)
    dst = np.empty(nbytes, np.uint8)
    k = [0]

    def copy():
        np.copyto(dst, src[k[0] % len(src)])
        k[0] += 1

    # The same copy split in halves on 2 threads (numpy releases the GIL): what the memory
    # system gives two cores, the ceiling of a 2-thread gather.
    pool = ThreadPoolExecutor(2)
    half = nbytes // 2

    def copy2():
        s = src[k[0] % len(src)]
        k[0] += 1
        list(pool.map(lambda h: np.copyto(dst[h * half:(h + 1) * half], s[h * half:(h + 1) * half]), (0, 1)))

    out = ring.sample(BATCH)
    smp = interleaved({
        "dirl": lambda: ring.sample(BATCH),
        "dirl out=": lambda: ring.sample(BATCH, out=out),
        "sb3": lambda: sb3.sample(BATCH),
        "numpy": lambda: nr.sample(BATCH),
        "copy": copy,
        "copy 2 threads": copy2,
    }, calls_s, reps)
    pool.shutdown()

    b = make_batch(rng, shape, dtype)
    b["obs"] = b["next_obs"]  # a continuing stream: obs = previous next_obs
    infos = [{} for _ in range(N_ENVS)]
    ins = interleaved({
        "dirl": lambda: ring.add_batch(**b),
        "sb3": lambda: sb3.add(b["obs"], b["next_obs"], b["actions"], b["rewards"], b["terminated"], infos),
        "numpy": lambda: nr.add(b["obs"], b["actions"], b["rewards"], b["terminated"], b["next_obs"]),
    }, calls_i, reps)
    sb3 = nr = None  # free them before the threaded runs

    # Insertion from 2 threads vs 1 (each thread its own stream, a continuing episode per
    # env), same total work, runs alternated.
    total_calls = calls_i * 4

    def run_threads(k):
        def work(t):
            r = np.random.default_rng(10 + t)
            bt = make_batch(r, shape, dtype)
            frames = [bt["obs"], bt["next_obs"]]
            for i in range(total_calls // k):
                bt["obs"], bt["next_obs"] = frames[i % 2], frames[(i + 1) % 2]
                ring.add_batch(**bt, stream=t)
        ts = [threading.Thread(target=work, args=(t,)) for t in range(k)]
        t0 = time.perf_counter()
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        return (total_calls * N_ENVS) / (time.perf_counter() - t0)
    one, two = [], []
    for _ in range(reps):
        one.append(run_threads(1))
        two.append(run_threads(2))
    rows = {
        "dirl ReplayRing": (ins["dirl"], smp["dirl"], smp["dirl out="]),
        "SB3 ReplayBuffer": (ins["sb3"], smp["sb3"], None),
        "numpy ring": (ins["numpy"], smp["numpy"], None),
    }
    return rows, statistics.median(one), statistics.median(two), smp["copy"], smp["copy 2 threads"], nbytes


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--image-capacity", type=int, default=50_000)
    ap.add_argument("--feature-capacity", type=int, default=100_000)
    a = ap.parse_args()
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, numpy {np.__version__}")
    for kind, shape, dtype, cap in [("image 3x64x64 uint8", (3, 64, 64), np.uint8, a.image_capacity),
                                    ("features 128 float32", (128,), np.float32, a.feature_capacity)]:
        rows, one, two, cp, cp2, nbytes = bench(kind, shape, dtype, cap, a.quick)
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
              f"({gb_out:.2f} GiB/s with out=) vs plain copy {cgb:.2f} GiB/s: {gb / cgb:.0%} ({gb_out / cgb:.0%}); "
              f"plain copy on 2 threads {nbytes / cp2 / 2**30:.2f} GiB/s")


if __name__ == "__main__":
    main()
