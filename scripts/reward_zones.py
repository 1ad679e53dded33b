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

import argparse
from pathlib import Path

import numpy as np

from dirl.learn.config import TrainConfig, saved_config
from dirl.learn.evaluate import ZONE_NAMES, Act, Starts, eq7_zones, net_policy, rollout
from dirl.learn.pipeline import load_run
from dirl.learn.yardstick import plan_with_steering


def run_from_command_line(description: str, steps_help: str):
    """The command line of the scripts that read a DIRL run folder (this one and
    `critic_gradients.py`): the folder, `--checkpoint` (default `<run>/rl/latest.pt`) and
    `--steps`. Returns (args, learner, IL net, the run's TrainConfig), all on the CPU."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("run", type=Path)
    p.add_argument("--checkpoint", type=Path, default=None, help="default <run>/rl/latest.pt")
    p.add_argument("--steps", type=int, default=300, help=steps_help)
    args = p.parse_args()
    if args.steps < 1:
        p.error(f"--steps must be at least 1, got {args.steps}")
    try:
        algo = saved_config(args.run).run.algo
    except ValueError as e:
        raise SystemExit(str(e)) from None
    if algo != "dirl":
        raise SystemExit(f"{args.run}: algo {algo}; this reads dirl runs (their IL policy drives)")
    checkpoint = args.checkpoint or args.run / "rl" / "latest.pt"
    if not checkpoint.is_file():
        raise SystemExit(f"{checkpoint}: no such checkpoint")
    try:
        learner, il, cfg = load_run(args.run, checkpoint)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    return args, learner, il, cfg


def drive(cfg: TrainConfig, act: Act, steps: int) -> dict:
    """One drive from the start line: its return and failure, and per zone of the state each
    action starts from (actions, return, mean km/h)."""
    starts_at = []  # (d1, speedX) as each action starts

    def recording(obs: dict, env) -> np.ndarray:
        s, names = obs["sensors"][0], env.sensor_names
        starts_at.append((s[names.index("d1")], s[names.index("speedX")]))
        return act(obs, env)

    # Horizons 1..steps: the return after every action, whose differences are the actions' rewards
    # (bookkeeping quadratic in steps: under a second at 300 actions, ~20 s at 3000).
    d = rollout(cfg.run.track, recording, Starts.line(), reward=cfg.run.reward, steps=steps,
                action_repeat=cfg.rl.action_repeat, laps=None, horizons=tuple(range(1, steps + 1)),
                image_size=cfg.run.image_size, record=False)
    n = int(d.steps[0])
    r = np.diff([0.0, *(float(d.returns[h][0]) for h in range(1, n + 1))])
    d1, v = np.array(starts_at[:n], np.float64).reshape(-1, 2).T
    out = {"return": float(d.total_return[0]), "failure": "" if d.failure[0] == "none" else d.failure[0]}
    for name, m in eq7_zones(d1).items():
        out[name] = (int(m.sum()), r[m].sum(), v[m].mean() if m.any() else float("nan"))
    return out


def main() -> None:
    args, learner, il, cfg = run_from_command_line(__doc__.splitlines()[0], "actions of each drive")
    policies = {
        "IL": net_policy(il),
        "DIRL": learner.policy(),
        "eq7 reference": plan_with_steering(None),
        "  IL steering": plan_with_steering(net_policy(il)),
    }
    print(f"{args.run.name} ({cfg.run.reward}, action repeat {cfg.rl.action_repeat}), first {args.steps} actions")
    print(f"{'policy':14s} {'return':>9s}  " + "  ".join(f"{z + ' (actions, return, km/h)':>36s}" for z in ZONE_NAMES))
    for name, act in policies.items():
        d = drive(cfg, act, args.steps)
        zones = "  ".join(f"{n:>12d} {r:>12,.0f} {v:>9.1f}" for n, r, v in (d[z] for z in ZONE_NAMES))
        print(f"{name:14s} {d['return']:>9,.0f}  {zones}{'  FAILED: ' + d['failure'] if d['failure'] else ''}")


if __name__ == "__main__":
    main()
