"""How much of the true state a frozen IL encoder's features hold: a linear (ridge) probe.

Drives 8 cars with the IL policy from perturbed random starts, its throttle and brake
jittered so that speeds vary, records the 50-d features and the sensors, fits a ridge
regression from the features to speedX, trackPos, angle and d1 on 3/4 of the states and
prints R^2 and the rmse on the rest (d1 both as it is and capped at 100 m, as eq7 and the
affordance targets see it). For a net trained with affordances (`--il.affordances`) it also
prints its affordance head's own R^2 on the same test states.

    python scripts/probe_il_features.py runs/<run>/il/il.pt --track ../shared/tracks/g-track-1.xml
"""
from __future__ import annotations

import argparse

import numpy as np
import torch

import dirl
from dirl.learn.data import AFFORDANCES, affordance_targets
from dirl.learn.split import load_il_checkpoint


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("checkpoint")
    p.add_argument("--track", default=dirl.DEFAULT_TRACK)
    p.add_argument("--steps", type=int, default=1500)
    args = p.parse_args()
    net, _ = load_il_checkpoint(args.checkpoint)
    net.eval()
    env = dirl.VecEnv(args.track, num_envs=8, seed=1, random_start=True, perturb=0.3, max_steps=1500,
                      image_size=net.cfg.image_size)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(0)
    feats, sensors, heads = [], [], []
    for _ in range(args.steps):
        with torch.no_grad():
            f = net.perception(torch.from_numpy(obs["image"]))
            a = net.action(f).numpy()
            if net.affordance is not None:
                heads.append(net.affordance(f).numpy())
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

    def report(name: str, pred: np.ndarray, y: np.ndarray, what: str) -> None:
        err = pred - y
        r2 = 1 - (err**2).sum() / ((y - y.mean()) ** 2).sum()
        print(f"{what} {name}: R^2 {r2:.3f}, rmse {np.sqrt((err**2).mean()):.3g} (std {y.std():.3g}), {len(y)} test states")

    targets = {name: s[:, env.sensor_names.index(name)] for name in ("speedX", "trackPos", "angle", "d1")}
    targets["d1 (capped at 100 m)"] = np.minimum(targets["d1"], 100.0)
    for name, y in targets.items():
        w = np.linalg.solve(x[train].T @ x[train] + 1e-3 * np.eye(x.shape[1]), x[train].T @ y[train])
        report(name, x[test] @ w, y[test], "linear probe")
    if heads:
        head = np.concatenate(heads)[test]
        true = affordance_targets(s[test], env.sensor_names)
        for j, (name, (_, scale)) in enumerate(AFFORDANCES.items()):
            report(name, head[:, j] / scale, true[:, j] / scale, "affordance head")


if __name__ == "__main__":
    main()
