"""Stable-Baselines3's SAC on dirl's camera images and sensors (`MultiInputPolicy`: a CNN on
the 64x64 RGB image, an MLP on the sensors). dirl renders before SB3 builds its networks and
steps its optimisers, in one process: docs/rendering.md ("Beside PyTorch") says why that is safe.

    python examples/sb3_sac_images.py --steps 20000
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import tyro
from stable_baselines3 import SAC

import dirl  # noqa: F401 (registers the dirl/ ids)


@dataclass
class Args:
    env_id: str = "dirl/Speedway-v0"
    """the gymnasium id of the track"""
    steps: int = 20_000
    """env steps of training"""
    seed: int = 0
    """seed of the env and of SAC"""
    buffer_size: int = 50_000
    """replay buffer size (images: about 25 KB a transition)"""
    learning_starts: int = 1_000
    """random steps before SAC's first update"""
    batch_size: int = 256
    """SAC's minibatch size"""


if __name__ == "__main__":
    a = tyro.cli(Args)
    env = gym.make(a.env_id, seed=a.seed)  # obs: {"image": uint8 (64, 64, 3), "sensors": float32 (35,)}
    model = SAC("MultiInputPolicy", env, buffer_size=a.buffer_size, learning_starts=a.learning_starts,
                batch_size=a.batch_size, seed=a.seed, verbose=0)
    t = time.perf_counter()
    model.learn(total_timesteps=a.steps)
    losses = {k: v for k, v in model.logger.name_to_value.items() if k.endswith("loss")}
    assert all(np.isfinite(v) for v in losses.values()), losses
    print(f"{a.steps} steps at {a.steps / (time.perf_counter() - t):.0f} steps/s; losses {losses}")
