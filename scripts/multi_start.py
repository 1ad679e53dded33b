"""Runs against their IL policy from many starts: the 300-action return from random points.

Every test drive of a run starts at the start line, so its 300-action return is one sample of
a chaotic system (two actors that differ by 1e-7 differ there by up to 0.7%) and of one stretch
of the track. This drives each run's final policy (`<run>/rl/latest.pt`, or `--checkpoint-name
best.pt`), its IL policy and the eq7 plan steered by that IL policy (50 km/h in
curves, braking at 8 m/s^2: what a DIRL actor that keeps the IL steering could earn by its
speed; `dirl.learn.yardstick.plan_with_steering`) from the same `--starts` random points of
the track (on the axis, at rest; `dirl.learn.evaluate.from_starts`, the points fixed by
`--seed`), each drive counted up to its first failure, with the run's reward and
action repeat, and prints the mean returns, the ratios of the means to IL's, the median of
the run's per-start ratios and the failures.

    python scripts/multi_start.py runs/<run> [runs/<run> ...] [--starts 32] [--steps 300]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dirl.learn.config import saved_config
from dirl.learn.evaluate import from_starts, net_policy
from dirl.learn.pipeline import load_run
from dirl.learn.yardstick import plan_with_steering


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
        try:
            algo = saved_config(run).run.algo
        except ValueError as e:
            print(f"{run.name[-40:]:40s} skipped: {e}")
            continue
        if algo == "ddpg":
            print(f"{run.name[-40:]:40s} skipped: a ddpg run has no IL policy to compare with")
            continue
        if not checkpoint.is_file():
            print(f"{run.name[-40:]:40s} skipped: algo {algo}, no {checkpoint.relative_to(run)}")
            continue
        learner, il, cfg = load_run(run, checkpoint)
        drivers = {
            "il": net_policy(il),
            "run": learner.policy(),
            "plan": plan_with_steering(net_policy(il)),
        }
        res = {name: from_starts(act, cfg.run.track, args.starts, args.seed, args.steps, cfg.run.reward,
                                 cfg.rl.action_repeat, cfg.run.image_size)
               for name, act in drivers.items()}
        il_ret, run_ret, plan_ret = (res[k].returns[args.steps] for k in ("il", "run", "plan"))
        per_start = run_ret / np.where(np.abs(il_ret) > 1e-9, il_ret, np.nan)
        fails = ", ".join(str(int(res[k].failed.sum())) for k in drivers)
        print(f"{run.name[-40:]:40s} {il_ret.mean():>8,.0f} {run_ret.mean():>8,.0f} {run_ret.mean() / il_ret.mean():>5.2f}x "
              f"{np.nanmedian(per_start):>5.2f}x {plan_ret.mean():>9,.0f} ({plan_ret.mean() / il_ret.mean():.2f}x)  {fails}")


if __name__ == "__main__":
    main()
