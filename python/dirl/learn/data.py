"""Expert data: cars driven by a beta-mixture of the expert and a network, every state labelled
with the expert's action (round 0 of DAgger is the expert's own demonstrations, beta = 1)."""
from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Callable

import numpy as np

import dirl
from dirl.learn.storage import load_dataset, save_dataset

Progress = Callable[[str, dict], None]

#: What the affordance head predicts: sensor -> (cap, scale); target = clip(s, -cap, cap) * scale,
#: each of order 1 (d1 in [0, 2]; speed 1.5 at 150 km/h). d1 is capped at 100 m: eq7 treats every d1 beyond 50 m alike.
AFFORDANCES: dict[str, tuple[float, float]] = {
    "speedX": (300.0, 0.01), "trackPos": (2.0, 1.0), "angle": (math.pi, 1.0), "d1": (100.0, 0.02),
}


def _quiet(stage: str, stats: dict) -> None:
    pass


def affordance_targets(sensors: np.ndarray, names: list[str]) -> np.ndarray:
    """(M, len(AFFORDANCES)) float32 targets of the affordance head for sensor rows (M, S)."""
    cols = [np.clip(sensors[:, names.index(k)], -cap, cap) * scale for k, (cap, scale) in AFFORDANCES.items()]
    return np.nan_to_num(np.stack(cols, axis=1)).astype(np.float32)


def collect_env(tracks, num_envs: int, seed: int, reward: str, perturb: float, expert_speed: float,
                image_size=(64, 64), visual_randomization: float = 0.0) -> dirl.VecEnv:
    """The collecting cars, on one track or round-robin on several: random, perturbed starts,
    so that the data covers recoveries; with `visual_randomization` > 0 each car's look is
    drawn per episode."""
    from dirl.learn.config import track_args

    env = dirl.VecEnv(**track_args(tracks), num_envs=num_envs, seed=seed, reward=reward, max_steps=3000, random_start=True,
                      perturb=perturb, image=True, image_size=tuple(image_size), expert_speed=expert_speed,
                      visual_randomization=visual_randomization or None)
    env.reset(seed=seed)
    return env


def collect(env: dirl.VecEnv, labels: int, beta: float, learner: Callable[[np.ndarray], np.ndarray] | None,
            rng: np.random.Generator, progress: Progress = _quiet) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Drives `env` until `labels` states are labelled: on each step each car executes the
    expert's action with probability `beta`, else `learner(images)`'s; the label stored is
    always the expert's action for the state. Returns (images uint8 (M, 3, H, W), expert
    actions (M, 3), affordance targets (M, len(AFFORDANCES)), stats)."""
    n = env.num_envs
    steps = math.ceil(labels / n)
    obs, _ = env.observe()
    images, actions, affordances = [], [], []
    expert_steps = failures = 0
    t0 = time.perf_counter()
    for i in range(steps):
        label = env.expert_actions()
        images.append(obs["image"])
        actions.append(label)
        affordances.append(affordance_targets(obs["sensors"], env.sensor_names))
        if learner is None or beta >= 1.0:
            executed = label
            expert_steps += n
        else:
            use_expert = rng.random(n) < beta
            expert_steps += int(use_expert.sum())
            executed = np.where(use_expert[:, None], label, learner(obs["image"])).astype(np.float32)
        obs, _, term, _, _ = env.step(executed)
        failures += int(term.sum())
        if i % 20 == 0:
            progress("collect", {"labels": (i + 1) * n, "of": steps * n})
    stats = {"new_labels": min(labels, steps * n), "expert_share": expert_steps / (steps * n), "failures": failures,
             "collect_s": time.perf_counter() - t0}
    return (np.concatenate(images)[:labels], np.concatenate(actions)[:labels],
            np.concatenate(affordances)[:labels], stats)


def save_il_dataset(path: Path, images: np.ndarray, actions: np.ndarray, affordances: np.ndarray, tracks,
                    seed: int) -> None:
    tracks = [str(tracks)] if isinstance(tracks, (str, Path)) else [str(t) for t in tracks]
    meta = {"track": tracks[0], "tracks": tracks, "seed": seed, "count": int(len(actions)), "image_size": list(images.shape[2:]),
            "format": "dirl-il-dataset-1",
            "arrays": {"images": "uint8 (M, 3, H, W)", "actions": "float32 (M, 3) steer, throttle, brake",
                       "affordances": "float32 (M, A) " + ", ".join(
                           f"clip({k}, +-{cap:g}) x {scale:g}" for k, (cap, scale) in AFFORDANCES.items())}}
    save_dataset(path, {"images": images, "actions": actions, "affordances": affordances}, meta)


def load_il_dataset(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict]:
    arrays, meta = load_dataset(path)
    return arrays["images"], arrays["actions"], meta
