"""Where a run's policy earns (and loses) its return: the reward by zone of the track.

Drives, from the start line and with the run's reward and action repeat, the run's IL policy,
its final DIRL actor (`<run>/rl/latest.pt`, or `--checkpoint`) and eq7's reference driver
(`scripts/eq7_reference.py`'s plan: the expert's steering, full throttle on straights, braking
at 8 m/s^2 to reach 50 km/h where the next curve starts), the same with the IL policy's
steering (what the speed alone can earn a DIRL actor that keeps it), each for `--steps` actions, and
prints per zone (straight: d1 > 50 m; approach: 10 < d1 <= 50 m; curve: d1 <= 10 m, d1 as
the action starts) the actions spent there, the return earned there and the mean speed.

    python scripts/reward_zones.py runs/<run> [--steps 300]
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

import dirl
from dirl.il import ZONE_NAMES, eq7_zones, net_policy
from dirl.train import TrainConfig, dirl_run_from_command_line
from dirl.yardstick import plan_with_steering, policy_driver


def drive(cfg: TrainConfig, act: Callable[[dict, dirl.VecEnv], np.ndarray], steps: int) -> dict:
    env = dirl.VecEnv(cfg.track, num_envs=1, seed=0, reward=cfg.reward, max_steps=10**6, image=True,
                      action_repeat=cfg.action_repeat)
    obs, _ = env.reset(seed=0)
    i_v, i_d1 = env.sensor_names.index("speedX"), env.sensor_names.index("d1")
    rows = []
    failure = ""
    for _ in range(steps):
        d1, v = obs["sensors"][0, i_d1], obs["sensors"][0, i_v]
        obs, r, term, _, info = env.step(act(obs, env))
        rows.append((d1, v, float(r[0])))
        if term[0]:
            failure = next(k for k in ("crashed", "off_track", "stalled", "backwards") if info[k][0])
            break
    d1, v, r = np.array(rows).T
    out = {"return": r.sum(), "failure": failure}
    for name, m in eq7_zones(d1).items():
        out[name] = (int(m.sum()), r[m].sum(), v[m].mean() if m.any() else float("nan"))
    return out


def main() -> None:
    args, learner, il, cfg = dirl_run_from_command_line(__doc__.splitlines()[0], "actions of each drive")
    policies = {
        "IL": policy_driver(net_policy(il, torch.device("cpu"))),
        "DIRL": policy_driver(learner.policy()),
        "eq7 reference": plan_with_steering(None),
        "  IL steering": plan_with_steering(il),
    }
    print(f"{args.run.name} ({cfg.reward}, action repeat {cfg.action_repeat}), first {args.steps} actions")
    print(f"{'policy':14s} {'return':>9s}  " + "  ".join(f"{z + ' (actions, return, km/h)':>36s}" for z in ZONE_NAMES))
    for name, act in policies.items():
        with torch.no_grad():
            d = drive(cfg, act, args.steps)
        zones = "  ".join(f"{n:>12d} {r:>12,.0f} {v:>9.1f}" for n, r, v in (d[z] for z in ZONE_NAMES))
        print(f"{name:14s} {d['return']:>9,.0f}  {zones}{'  FAILED: ' + d['failure'] if d['failure'] else ''}")


if __name__ == "__main__":
    main()
