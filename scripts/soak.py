"""Soak test (not in CI; docs/reliability.md has the latest figures): many steps of a batch of
cars with auto-resets, printing the process's resident memory, open file descriptors and
threads at the start, every tenth of the run and at the end, so that a leak shows as growth.

    python scripts/soak.py                         # 1,000,000 steps of 64 cars (64 M env steps)
    python scripts/soak.py --image --steps 20000   # with 64x64 camera images

The cars drive the expert's actions plus noise from random starts, now and then turn
reckless (--wild), and have short episodes (--max-steps), so that they crash, leave the road
and time out: every car is reset many times (auto-reset, gymnasium NEXT_STEP, through dirl.make_vec). Memory is read from
/proc/self/status (VmRSS, VmHWM, Threads) and /proc/self/fd. Exits with status 1 if resident
memory grew by more than --max-growth-mb between the middle and the end of the run.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import dirl


def proc_status() -> dict[str, int]:
    out = {}
    with open("/proc/self/status") as f:
        for line in f:
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM", "Threads"):
                out[key] = int(value.split()[0])
    out["fds"] = len(os.listdir("/proc/self/fd"))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", default="dirl-technical")
    p.add_argument("--num-envs", type=int, default=64)
    p.add_argument("--steps", type=int, default=1_000_000, help="steps of the whole batch (default 1,000,000)")
    p.add_argument("--max-steps", type=int, default=500, help="episode time limit (steps)")
    p.add_argument("--noise", type=float, default=0.3, help="std of the noise added to the expert's actions")
    p.add_argument("--wild", type=float, default=0.002, help="chance a step that a car turns reckless")
    p.add_argument("--image", action="store_true", help="render 64x64 camera images every step")
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-growth-mb", type=float, default=20.0)
    a = p.parse_args()

    steps = max(1, a.steps)
    before = proc_status()
    env = dirl.make_vec(a.track, num_envs=a.num_envs, seed=a.seed, image=a.image, random_start=True,
                        perturb=0.5, max_steps=a.max_steps, threads=a.threads)
    rng = np.random.default_rng(a.seed)
    obs, info = env.reset(seed=a.seed)
    print(f"soak: {a.num_envs} cars x {steps:,} steps = {a.num_envs * steps:,} env steps on {a.track}, "
          f"image={a.image}, max_steps={a.max_steps}; python {platform.python_version()}, "
          f"{os.cpu_count()} cpus; before the env: VmRSS {before['VmRSS'] / 1024:.1f} MiB, "
          f"{before['fds']} fds, {before['Threads']} threads")
    print(f"{'step':>9} {'env steps':>11} {'episodes':>9} {'VmRSS MiB':>10} {'VmHWM MiB':>10} {'fds':>5} "
          f"{'threads':>7} {'env steps/s':>11}")
    rows = []
    episodes = terminated = 0
    wild = np.zeros(a.num_envs, bool)
    wild_steer = rng.choice([-1.0, 1.0], a.num_envs)
    t0 = time.perf_counter()
    checkpoints = {0, steps // 2, steps} | {steps * k // 10 for k in range(1, 10)}
    for t in range(steps + 1):
        if t in checkpoints:
            s = proc_status()
            rate = t * a.num_envs / max(time.perf_counter() - t0, 1e-9)
            rows.append((t, s))
            print(f"{t:>9,} {t * a.num_envs:>11,} {episodes:>9,} {s['VmRSS'] / 1024:>10.1f} "
                  f"{s['VmHWM'] / 1024:>10.1f} {s['fds']:>5} {s['Threads']:>7} {rate:>11,.0f}", flush=True)
        if t == steps:
            break
        actions = env.expert_actions() + rng.normal(0.0, a.noise, (a.num_envs, 3)).astype(np.float32)
        # Now and then a car turns reckless (full throttle, steering hard one way) until its
        # episode ends: it leaves the road or hits a wall, a termination.
        wild |= rng.random(a.num_envs) < a.wild
        actions[wild] = np.stack([wild_steer[wild], np.ones(wild.sum()), np.zeros(wild.sum())], 1)
        obs, reward, term, trunc, info = env.step(actions)
        episodes += int(np.count_nonzero(term | trunc))
        terminated += int(np.count_nonzero(term))
        wild &= ~(term | trunc)
        wild_steer = np.where(term | trunc, rng.choice([-1.0, 1.0], a.num_envs), wild_steer)
        if not np.isfinite(obs["sensors"]).all() or not np.isfinite(reward).all():
            print(f"non-finite observation or reward at step {t}")
            return 1
    start, mid, end = rows[0][1], dict(rows)[steps // 2], rows[-1][1]
    growth = (end["VmRSS"] - mid["VmRSS"]) / 1024
    elapsed = time.perf_counter() - t0
    print(f"episodes ended: {episodes:,} ({episodes / a.num_envs:.1f} a car; {terminated:,} terminated, "
          f"{episodes - terminated:,} truncated); {elapsed:.0f} s")
    print(f"VmRSS start {start['VmRSS'] / 1024:.1f} MiB, middle {mid['VmRSS'] / 1024:.1f} MiB, "
          f"end {end['VmRSS'] / 1024:.1f} MiB (middle to end {growth:+.1f} MiB); "
          f"fds {start['fds']}/{mid['fds']}/{end['fds']}; threads {start['Threads']}/{mid['Threads']}/{end['Threads']}")
    if growth > a.max_growth_mb or end["fds"] != mid["fds"] or end["Threads"] != mid["Threads"]:
        print(f"FAIL: memory grew by more than {a.max_growth_mb} MiB, or fds or threads changed")
        return 1
    print("ok: memory, file descriptors and threads flat")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
