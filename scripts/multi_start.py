"""Runs against their IL policy from many starts: the 300-action return from random points.

Every test drive of a run starts at the start line, so its 300-action return is one sample of
a chaotic system (two actors that differ by 1e-7 differ there by up to 0.7%) and of one stretch
of the track. This drives each run's final policy (`<run>/rl/latest.pt`, or `--checkpoint-name
best.pt`), its IL policy and `dirl.yardstick`'s eq7 plan steered by that IL policy (50 km/h in
curves, braking at 8 m/s^2: what a DIRL actor that keeps the IL steering could earn by its
speed) from the same `--starts` random points of the track (on the axis, at rest;
`dirl.yardstick.drive_from_starts`, the points fixed by `--seed`), with the run's reward and
action repeat, and prints the mean returns, the ratios of the means to IL's, the median of
the run's per-start ratios and the failures.

    python scripts/multi_start.py runs/<run> [runs/<run> ...] [--starts 32] [--steps 300]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from dirl.il import net_policy
from dirl.train import load_run_learner
from dirl.yardstick import drive_from_starts, plan_with_steering, policy_driver


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", type=Path, nargs="+")
    p.add_argument("--checkpoint-name", default="latest.pt", help="the checkpoint in <run>/rl (latest.pt, best.pt)")
    p.add_argument("--starts", type=int, default=32, help="random start points, the same for every driver")
    p.add_argument("--steps", type=int, default=300, help="actions of each drive")
    p.add_argument("--seed", type=int, default=0, help="picks the start points")
    args = p.parse_args()
    print(f"{args.starts} starts, {args.steps} actions; mean returns, x IL; median: of the run's per-start ratios; "
          "fails: IL, run, plan")
    print(f"{'run':40s} {'IL':>8s} {'run':>8s} {'x IL':>6s} {'median':>6s} {'plan, IL steering':>18s}  fails")
    for run in args.runs:
        checkpoint = run / "rl" / args.checkpoint_name
        if not (run / "config.json").is_file() or not checkpoint.is_file():
            print(f"{run.name[-40:]:40s} skipped: not an RL run folder of dirl.train with {checkpoint.relative_to(run)}")
            continue
        if json.loads((run / "config.json").read_text()).get("algo") == "ddpg":
            print(f"{run.name[-40:]:40s} skipped: a ddpg run has no IL policy to compare with")
            continue
        learner, il, cfg = load_run_learner(run, checkpoint)
        drivers = {
            "il": policy_driver(net_policy(il, torch.device("cpu"))),
            "run": policy_driver(learner.policy()),
            "plan": plan_with_steering(il),
        }
        res = {}
        for name, act in drivers.items():
            with torch.no_grad():
                res[name] = drive_from_starts(cfg.track, args.starts, args.steps, act, cfg.action_repeat, cfg.reward,
                                              args.seed)
        il_ret, run_ret, plan_ret = res["il"]["return"], res["run"]["return"], res["plan"]["return"]
        per_start = run_ret / np.where(np.abs(il_ret) > 1e-9, il_ret, np.nan)
        fails = ", ".join(str(int(res[k]["failed"].sum())) for k in drivers)
        print(f"{run.name[-40:]:40s} {il_ret.mean():>8,.0f} {run_ret.mean():>8,.0f} {run_ret.mean() / il_ret.mean():>5.2f}x "
              f"{np.nanmedian(per_start):>5.2f}x {plan_ret.mean():>9,.0f} ({plan_ret.mean() / il_ret.mean():.2f}x)  {fails}")


if __name__ == "__main__":
    main()
