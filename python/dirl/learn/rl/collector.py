"""The training cars: the learner's actions plus OU noise, transitions into the replay ring."""
from __future__ import annotations

import numpy as np

import dirl
from dirl.learn.config import TrainConfig, track_args
from dirl.learn.rl.learner import Learner
from dirl.learn.rl.noise import CONTROL_DT, OUNoise, noise_scale
from dirl.learn.rl.nstep import NStepAccumulator


def noise_decay_steps(cfg: TrainConfig) -> int:
    """Env steps over which the exploration noise falls to a tenth: the run's budget (with an
    episode budget alone, that many episodes of the longest length)."""
    return cfg.rl.steps if cfg.rl.steps > 0 else cfg.rl.episodes * cfg.rl.max_episode_steps


class Collector:
    """Steps `rl.num_envs` cars and feeds the ring. Semantics:
    - a car's step after an episode end is its reset (NEXT_STEP auto-reset): not a transition;
    - terminated transitions do not bootstrap, truncated ones (time limits) do, from their true
      final observation;
    - with n-step targets each car's steps are summed on their own (`NStepAccumulator`).
    Car i is AMDDPG's member i mod K; with several training tracks it drives track i mod their number."""

    def __init__(self, cfg: TrainConfig, learner: Learner, ring, rng: np.random.Generator):
        rl = cfg.rl
        self.cfg, self.learner, self.ring = cfg, learner, ring
        self.env = dirl.VecEnv(**track_args(cfg.train_tracks), num_envs=rl.num_envs, seed=cfg.run.seed, reward=cfg.run.reward,
                               max_steps=rl.max_episode_steps * rl.action_repeat, random_start=rl.random_start,
                               image=True, image_size=tuple(cfg.run.image_size), action_repeat=rl.action_repeat)
        obs, _ = self.env.reset(seed=cfg.run.seed)
        self.actor = learner.actor_copy()
        self.stored = learner.encode(obs["image"], obs["sensors"])
        self.noise = OUNoise(rl.num_envs, rl.ou_theta, rl.ou_mu, rl.ou_sigma, CONTROL_DT * rl.action_repeat, rng)
        self.member_of_car = np.arange(rl.num_envs) % learner.agent.k
        self.ended = np.zeros(rl.num_envs, bool)
        self.n_step = NStepAccumulator(rl.n_step, rl.gamma, rl.num_envs)
        self.noise_start, self.decay = cfg.rl.noise, noise_decay_steps(cfg)
        self.steps = 0
        self.ep_return = np.zeros(rl.num_envs)
        self.ep_len = np.zeros(rl.num_envs, int)
        self.ep_speed = np.zeros(rl.num_envs)
        self.episodes: list[dict] = []
        self.i_speed = self.env.sensor_names.index("speedX")

    def step(self) -> int:
        """One step of every car; returns the transitions it counted (cars not resetting)."""
        a = self.actor.act(self.stored, self.member_of_car)
        a = a + noise_scale(self.noise_start, self.decay, self.steps) * self.noise.sample()
        a = np.clip(a, dirl.envs.ACTION_LOW, dirl.envs.ACTION_HIGH).astype(np.float32)
        obs, r, term, trunc, info = self.env.step(a)
        nxt = self.learner.encode(obs["image"], obs["sensors"])
        keep = ~self.ended
        if keep.any():
            ready = self.n_step.add(np.flatnonzero(keep), self.stored[keep], a[keep], r[keep], term[keep],
                                    trunc[keep], nxt[keep])
            if ready is not None:
                self.ring.add_batch(*ready)
        n = int(keep.sum())
        self.steps += n
        self.ep_return[keep] += r[keep]
        self.ep_len[keep] += 1
        self.ep_speed[keep] += obs["sensors"][keep, self.i_speed]
        for i in np.flatnonzero((term | trunc) & keep):
            self.episodes.append({
                "episode": len(self.episodes), "env_steps": self.steps, "return": float(self.ep_return[i]),
                "length": int(self.ep_len[i]), "distance_m": float(info["dist_raced"][i]),
                "laps": int(info["lap"][i]), "crashed": bool(info["crashed"][i]),
                "off_track": bool(info["off_track"][i]), "stalled": bool(info["stalled"][i]),
                "truncated": bool(trunc[i]), "mean_speed_kmh": float(self.ep_speed[i] / max(1, self.ep_len[i])),
            })
        self.ep_return[self.ended] = 0.0
        self.ep_len[self.ended] = 0
        self.ep_speed[self.ended] = 0.0
        self.noise.reset(self.ended)
        self.ended = term | trunc
        self.stored = nxt
        return n
