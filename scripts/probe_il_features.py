"""How much of the true state a frozen IL encoder's features hold: a linear (ridge) probe.

Drives 8 cars with the IL policy from perturbed random starts, its throttle and brake
jittered so that speeds vary, records the 50-d features and the sensors, fits a ridge
regression from the features to speedX, trackPos, angle and d1 on 3/4 of the states and
prints R^2 and the rmse on the rest.

    python scripts/probe_il_features.py runs/<run>/il/il.pt --track ../shared/tracks/g-track-1.xml
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

import dirl
from dirl.il import load_il_checkpoint


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--track", default=dirl.DEFAULT_TRACK)
    p.add_argument("--steps", type=int, default=1500)
    args = p.parse_args()
    net, _ = load_il_checkpoint(args.checkpoint)
    net.eval()
    env = dirl.VecEnv(args.track, num_envs=8, seed=1, random_start=True, perturb=0.3, max_steps=1500)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    feats, sensors = [], []
    for _ in range(args.steps):
        with torch.no_grad():
            f = net.perception(torch.from_numpy(obs["image"]))
            a = net.action(f).numpy()
        feats.append(f.numpy())
        sensors.append(obs["sensors"].copy())
        a[:, 1] = np.clip(a[:, 1] + rng.normal(0, 0.3, len(a)), 0, 1)
        a[:, 2] = np.clip(a[:, 2] + np.maximum(rng.normal(-0.2, 0.3, len(a)), 0), 0, 1)
        obs, *_ = env.step(a.astype(np.float32))
    x = np.concatenate(feats)
    x = np.c_[x, np.ones(len(x))]
    s = np.concatenate(sensors)
    order = rng.permutation(len(x))
    train, test = order[: len(x) * 3 // 4], order[len(x) * 3 // 4:]
    for name in ("speedX", "trackPos", "angle", "d1"):
        y = s[:, env.sensor_names.index(name)]
        w = np.linalg.solve(x[train].T @ x[train] + 1e-3 * np.eye(x.shape[1]), x[train].T @ y[train])
        err = x[test] @ w - y[test]
        r2 = 1 - (err**2).sum() / ((y[test] - y[test].mean()) ** 2).sum()
        print(f"{name}: R^2 {r2:.3f}, rmse {np.sqrt((err**2).mean()):.3g} (std {y.std():.3g}), {len(x)} states")


if __name__ == "__main__":
    main()
