"""Exploration: an Ornstein-Uhlenbeck process per car and action dimension, scaled by a factor
that falls linearly over the run."""
from __future__ import annotations

import math

import numpy as np

#: Seconds of one control step; the noise advances `action_repeat` of them per action.
CONTROL_DT = 0.02


class OUNoise:
    """Ornstein-Uhlenbeck noise for `n` cars x 3 action dimensions, integrated with the
    Euler-Maruyama step dx = theta (mu - x) dt + sigma sqrt(dt) N(0, 1)."""

    def __init__(self, n: int, theta, mu, sigma, dt: float, rng: np.random.Generator):
        self.theta = np.asarray(theta, np.float64)
        self.mu = np.asarray(mu, np.float64)
        self.sigma = np.asarray(sigma, np.float64)
        self.dt = dt
        self.rng = rng
        self.x = np.tile(self.mu, (n, 1))

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            self.x[:] = self.mu
        else:
            self.x[mask] = self.mu

    def sample(self) -> np.ndarray:
        dw = self.rng.standard_normal(self.x.shape) * math.sqrt(self.dt)
        self.x = self.x + self.theta * (self.mu - self.x) * self.dt + self.sigma * dw
        return self.x.astype(np.float32)


def noise_scale(start: float, decay_steps: int, step: int) -> float:
    """The factor on the OU noise after `step` env steps: `start`, falling linearly to a tenth
    of it at `decay_steps` and held there."""
    frac = min(1.0, step / max(1, decay_steps))
    return start * (1.0 - 0.9 * frac)
