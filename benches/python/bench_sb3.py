"""Stable-Baselines3's SAC on dirl: how far its policy drives, and how fast it trains, beside
SB3's SAC on gymnasium's CarRacing-v3 in the same run. A benchmark, not a test: nothing is
asserted; figures go to stdout (a markdown table) and to a JSON file.

1. SAC (`MlpPolicy`, SB3's defaults) on dirl/Speedway-v0's sensors (examples/sb3_sac_sensors.py:
   flattened, VecNormalize), one run a seed, trained in two stages (to `--mid-steps`, then to
   `--steps`); after each stage one deterministic test drive of `--eval-steps` control steps
   (20 ms each) from the start line: distance, laps and how it ended, and the stage's env
   steps/s including learning. Beside it the raw env steps/s of the same env, random actions.
2. The pixel peers, the same budget and settings for both (`--peer-steps`, learning starts
   after 1,000 random steps, a 20,000-transition buffer): SAC `CnnPolicy` on CarRacing-v3
   (continuous, 96x96 RGB) and SAC `MultiInputPolicy` on dirl/Speedway-v0 with its 64x64 RGB
   image and sensors; env steps/s of the random phase and of the learning phase apart.

    python benches/python/bench_sb3.py [--seeds 0,1] [--steps 50000] [--peer-steps 3000] [--out /tmp/bench_sb3.json]
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "examples"))
from sb3_sac_sensors import Args, drive, make_env  # noqa: E402

ENV_ID = Args.env_id


def raw_sensor_steps(steps: int, seed: int = 0) -> dict:
    """Env steps/s of dirl's sensors-only env with random actions: bare, and through the
    wrappers SAC trains on (FlattenObservation, DummyVecEnv, VecNormalize)."""
    env = gym.make(ENV_ID, image=False, seed=seed)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    bare = steps / (time.perf_counter() - t)
    venv = make_env(ENV_ID, seed)
    venv.reset()
    venv.action_space.seed(seed)
    t = time.perf_counter()
    for _ in range(steps):
        venv.step(np.array([venv.action_space.sample()]))
    wrapped = steps / (time.perf_counter() - t)
    return {"steps": steps, "bare_steps_per_s": bare, "wrapped_steps_per_s": wrapped}


def sac_sensors(seed: int, mid_steps: int, steps: int, eval_steps: int) -> dict:
    """The example's training, in two stages, with a test drive after each."""
    venv = make_env(ENV_ID, seed)
    model = SAC("MlpPolicy", venv, learning_starts=Args.learning_starts, seed=seed, verbose=0)
    stages, done = [], 0
    for target in (mid_steps, steps):
        t = time.perf_counter()
        model.learn(total_timesteps=target - done, reset_num_timesteps=done == 0)
        wall = time.perf_counter() - t
        d = drive(model, venv, ENV_ID, eval_steps)
        stages.append({"steps": target, "train_s": wall, "steps_per_s": (target - done) / wall, **d})
        print(f"  seed {seed}, {target:,} steps: {(target - done) / wall:.1f} steps/s; drive {d}", flush=True)
        done = target
    return {"seed": seed, "stages": stages}


def sac_pixels(name: str, steps: int, learning_starts: int, buffer_size: int, seed: int = 0) -> dict:
    """SAC from pixels: `learning_starts` random steps, then one update an env step."""
    if name == "carracing":
        env = gym.make("CarRacing-v3", continuous=True)  # obs uint8 (96, 96, 3)
        policy = "CnnPolicy"
    else:
        env = gym.make(ENV_ID, seed=seed)  # obs {"image": uint8 (64, 64, 3), "sensors": (35,)}
        policy = "MultiInputPolicy"
    model = SAC(policy, env, buffer_size=buffer_size, learning_starts=learning_starts, seed=seed, verbose=0)
    t = time.perf_counter()
    model.learn(total_timesteps=learning_starts)
    random_s = time.perf_counter() - t
    t = time.perf_counter()
    model.learn(total_timesteps=steps - learning_starts, reset_num_timesteps=False)
    learn_s = time.perf_counter() - t
    out = {"env": name, "policy": policy, "steps": steps, "learning_starts": learning_starts,
           "buffer_size": buffer_size, "random_steps_per_s": learning_starts / random_s,
           "learning_steps_per_s": (steps - learning_starts) / learn_s, "learning_s": learn_s,
           "overall_steps_per_s": steps / (random_s + learn_s)}
    print(f"  {name} ({policy}): random {out['random_steps_per_s']:.1f} steps/s, "
          f"learning {out['learning_steps_per_s']:.2f} steps/s", flush=True)
    env.close()
    return out


def table(res: dict) -> str:
    rows = ["| run | env steps | env steps/s | test drive (60 s from the start line) |",
            "|---|---:|---:|---|"]
    raw = res.get("raw")
    if raw:
        rows.append(f"| dirl sensors, random actions, no learning (bare / SAC's wrappers) | {raw['steps']:,} "
                    f"| {raw['bare_steps_per_s']:,.0f} / {raw['wrapped_steps_per_s']:,.0f} | |")
    for run in res.get("sensors", []):
        prev = 0
        for s in run["stages"]:
            rows.append(f"| SAC MlpPolicy, dirl sensors, seed {run['seed']}: steps {prev:,} to {s['steps']:,} "
                        f"| {s['steps'] - prev:,} | {s['steps_per_s']:.1f} | {s['distance_m']:,.0f} m, "
                        f"{s['laps']} laps, {s['end']} |")
            prev = s["steps"]
    peers = {p["env"]: p for p in res.get("peers", [])}
    for name, label in (("carracing", "SAC CnnPolicy, CarRacing-v3 96x96"),
                        ("dirl-images", "SAC MultiInputPolicy, dirl 64x64 image + sensors")):
        if name in peers:
            p = peers[name]
            rows.append(f"| {label}: random phase / learning phase | {p['learning_starts']:,} / "
                        f"{p['steps'] - p['learning_starts']:,} | {p['random_steps_per_s']:.1f} / "
                        f"{p['learning_steps_per_s']:.2f} | |")
    if "ratio_dirl_images_vs_carracing" in res:
        rows.append(f"| ratio dirl images / CarRacing, learning phase | | "
                    f"**{res['ratio_dirl_images_vs_carracing']:.2f}x** | |")
    return "\n".join(rows)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", default="0,1")
    p.add_argument("--steps", type=int, default=50_000)
    p.add_argument("--mid-steps", type=int, default=20_000)
    p.add_argument("--eval-steps", type=int, default=Args.eval_steps)
    p.add_argument("--peer-steps", type=int, default=3_000)
    p.add_argument("--peer-learning-starts", type=int, default=1_000)
    p.add_argument("--peer-buffer", type=int, default=20_000)
    p.add_argument("--raw-steps", type=int, default=5_000)
    p.add_argument("--out", default="/tmp/bench_sb3.json")
    a = p.parse_args()
    cpu = next((ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?")
    res: dict = {"args": vars(a), "machine": {"nproc": os.cpu_count(), "cpu": cpu, "torch_threads": torch.get_num_threads(),
                                            "python": platform.python_version(), "torch": torch.__version__}}
    try:
        import stable_baselines3
        res["machine"]["sb3"] = stable_baselines3.__version__
    except AttributeError:
        pass
    t0 = time.perf_counter()

    def save() -> None:
        res["total_s"] = time.perf_counter() - t0
        Path(a.out).write_text(json.dumps(res, indent=2))

    print(f"machine: {res['machine']}", flush=True)
    res["raw"] = raw_sensor_steps(a.raw_steps)
    print(f"raw dirl sensors: {res['raw']}", flush=True)
    save()
    # The two pixel peers back to back, so that both see the same machine load.
    res["peers"] = []
    for name in ("carracing", "dirl-images"):
        res["peers"].append(sac_pixels(name, a.peer_steps, a.peer_learning_starts, a.peer_buffer))
        gc.collect()
        save()
    cr, di = res["peers"]
    res["ratio_dirl_images_vs_carracing"] = di["learning_steps_per_s"] / cr["learning_steps_per_s"]
    res["sensors"] = []
    for seed in (int(s) for s in a.seeds.split(",")):
        res["sensors"].append(sac_sensors(seed, a.mid_steps, a.steps, a.eval_steps))
        gc.collect()
        save()
    print(table(res))
    print(f"total {res['total_s']:.0f} s; figures in {a.out}")


if __name__ == "__main__":
    main()
