"""n-step transitions (Sutton 1988; as in D4PG and Rainbow) from each car's one-step ones."""
from __future__ import annotations

import numpy as np


class NStepAccumulator:
    """Turns each car's one-step transitions into n-step ones, (s_t, a_t, R, s_t+n) with
    R = r_t + gamma r_t+1 + ... + gamma^(n-1) r_t+n-1. An episode's last n - 1 steps are stored
    with their shorter sums when it terminated (no bootstrap, so exact) and dropped when it was
    truncated (their bootstrap would need gamma^m, m < n). With n = 1 every transition passes
    through unchanged. Cars are independent: each ends its episodes when it does."""

    def __init__(self, n: int, gamma: float, num_envs: int):
        if n < 1:
            raise ValueError(f"n_step must be at least 1, got {n}")
        self.n = n
        self.discounts = gamma ** np.arange(n)
        self.pending: list[list[tuple]] = [[] for _ in range(num_envs)]
        """Per car, (obs, action, reward) of the steps not yet stored, oldest first."""

    def add(self, cars: np.ndarray, obs, actions, rewards, terminated, truncated, next_obs) -> tuple | None:
        """One step of the cars `cars` (row j of each array is car cars[j]). Returns what is
        ready to store, as the arrays (obs, actions, rewards, terminated, truncated, next_obs)
        of `ReplayRing.add_batch`, or None."""
        out = []
        for j, car in enumerate(cars):
            p = self.pending[car]
            p.append((obs[j], actions[j], float(rewards[j])))
            term, trunc = bool(terminated[j]), bool(truncated[j])
            ready = len(p) if term else (1 if len(p) == self.n else 0)
            for _ in range(ready):
                ret = float(np.dot(self.discounts[: len(p)], [r for _, _, r in p]))
                out.append((p[0][0], p[0][1], ret, term, trunc and len(p) == self.n, next_obs[j]))
                p.pop(0)
            if term or trunc:
                p.clear()
        if not out:
            return None
        o, a, r, te, tr, nx = zip(*out, strict=True)
        return (np.stack(o), np.stack(a), np.array(r, np.float32), np.array(te), np.array(tr), np.stack(nx))
