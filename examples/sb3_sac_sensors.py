"""Stable-Baselines3's SAC on dirl's sensors (no images): angle, trackPos, speeds, the 19
range finders and the rest of the SCR sensors, normalised by SB3's VecNormalize.

    python examples/sb3_sac_sensors.py --steps 50000

Prints how far the deterministic policy drives from the start line (one drive of at most
`--eval-steps` control steps, 20 ms each) after training.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import tyro
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import dirl  # noqa: F401 (registers the dirl/ ids)


@dataclass
class Args:
    env_id: str = "dirl/Speedway-v0"
    """the gymnasium id of the track"""
    steps: int = 50_000
    """env steps of training"""
    seed: int = 0
    """seed of the env and of SAC"""
    eval_steps: int = 3_000
    """control steps of the test drive (60 s)"""
    learning_starts: int = 1_000
    """random steps before SAC's first update"""
    action_repeat: int = 1
    """control steps (20 ms each) every action is held for"""


def make_env(env_id: str, seed: int, action_repeat: int = 1) -> VecNormalize:
    """The training env: one car, sensors flattened to a vector, observations normalised."""
    env = gym.wrappers.FlattenObservation(gym.make(env_id, image=False, seed=seed, action_repeat=action_repeat))
    return VecNormalize(DummyVecEnv([lambda: env]), norm_obs=True, norm_reward=True, gamma=0.99)


def drive(model: SAC, venv: VecNormalize, env_id: str, steps: int, action_repeat: int = 1) -> dict:
    """One deterministic drive from the start line on a fresh env, normalised with `venv`'s
    statistics, for at most `steps` control steps: distance (m), laps and why it ended (time,
    truncated, or the termination's cause: crashed, off_track, backwards, stalled)."""
    env = gym.wrappers.FlattenObservation(gym.make(env_id, image=False, action_repeat=action_repeat))
    names = env.unwrapped.sensor_names
    obs, _ = env.reset(seed=0)
    end, info = "time", {}
    for _ in range(steps // action_repeat):
        action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated:
            end = next((k for k in ("crashed", "off_track", "backwards", "stalled") if info.get(k)), "terminated")
            break
        if truncated:
            end = "truncated"
            break
    return {"distance_m": float(obs[names.index("distRaced")]), "laps": int(info.get("lap", 0)), "end": end}


def train(args: Args) -> tuple[SAC, VecNormalize, float]:
    venv = make_env(args.env_id, args.seed, args.action_repeat)
    model = SAC("MlpPolicy", venv, learning_starts=args.learning_starts, seed=args.seed, verbose=0)
    t = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    return model, venv, args.steps / (time.perf_counter() - t)


if __name__ == "__main__":
    a = tyro.cli(Args)
    model, venv, sps = train(a)
    print(f"{a.steps} steps at {sps:.0f} steps/s; test drive: {drive(model, venv, a.env_id, a.eval_steps, a.action_repeat)}")
