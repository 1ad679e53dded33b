"""Where a run's policy earns (and loses) its return against the reference driver, by zone.

Drives a run's IL policy (20 ms), its RL policy (`<run>/rl/best.pt`, or `--checkpoint`, at the
run's action repeat), the track's reference driver (`yardstick.search_reference` on the
selection starts: the expert's steering with eq7's best speed plan), and that driver's speed
plan steered by the IL policy's and by the RL policy's own steering (what the speed alone can
earn a policy that keeps its steering; where the reference is the expert's own plan, the best
planned driver of the search), from the same starts (`--starts`: the validation
starts by default, `evaluate.VALIDATION_SEED`; never choose an option on the test starts), for
the run's `eval.seconds` each. Prints each driver's mean return, failures, the headroom it
captures over IL ((R - R_IL) / (R_reference - R_IL)), its return per eq7 zone (straight: d1 >
50 m; approach: 10 < d1 <= 50 m; curve: d1 <= 10 m) and its mean speed in curves and on
straights.

    python scripts/reward_zones.py runs/<run> [--starts validation|selection|test] [--checkpoint F]
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from dirl.learn.config import TrainConfig, saved_config
from dirl.learn.evaluate import (
    SELECTION_SEED,
    TEST_SEED,
    VALIDATION_SEED,
    ZONE_NAMES,
    Act,
    actions_in,
    from_starts,
    headroom_captured,
    net_policy,
    selection_score,
    zone_stats,
)
from dirl.learn.pipeline import load_run
from dirl.learn.yardstick import plan_with_steering, reference_policy, search_reference


def run_from_command_line(description: str, add_arguments, checkpoint: str = "latest.pt"):
    """The command line of the scripts that read a DIRL run folder (this one and
    `critic_gradients.py`): the folder, `--checkpoint` (default `<run>/rl/<checkpoint>`) and
    what `add_arguments(parser)` adds (it may return an error message for the parsed args).
    Returns (args, learner, IL net, the run's TrainConfig), all on the CPU."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("run", type=Path)
    p.add_argument("--checkpoint", type=Path, default=None, help=f"default <run>/rl/{checkpoint}")
    check = add_arguments(p)
    args = p.parse_args()
    if check and (error := check(args)):
        p.error(error)
    try:
        algo = saved_config(args.run).run.algo
    except ValueError as e:
        raise SystemExit(str(e)) from None
    if algo != "dirl":
        raise SystemExit(f"{args.run}: algo {algo}; this reads dirl runs (their IL policy drives)")
    checkpoint = args.checkpoint or args.run / "rl" / checkpoint
    if not checkpoint.is_file():
        raise SystemExit(f"{checkpoint}: no such checkpoint")
    try:
        learner, il, cfg = load_run(args.run, checkpoint)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    return args, learner, il, cfg


SEEDS = {"validation": VALIDATION_SEED, "selection": SELECTION_SEED, "test": TEST_SEED}


def drive(cfg: TrainConfig, act: Act, action_repeat: int, seed: int) -> dict:
    """The drives of `act` from `cfg.eval.starts` random starts of `seed`: mean return,
    failures, mean return per zone and the mean speeds of `evaluate.zone_stats`."""
    h = actions_in(cfg.eval.seconds, action_repeat)
    d = from_starts(act, cfg.test_tracks[0], cfg.eval.starts, seed, h, cfg.run.reward, action_repeat,
                    tuple(cfg.run.image_size), record=True)
    return {"return": float(d.returns[h].mean()), "failures": int(d.failed.sum()),
            **{z: float(d.zone_returns[:, j].mean()) for j, z in enumerate(ZONE_NAMES)},
            **zone_stats(np.concatenate(d.trajectories))}


def main() -> None:
    def arguments(p: argparse.ArgumentParser):
        p.add_argument("--starts", choices=list(SEEDS), default="validation", help="which set of starts (default validation)")
    args, learner, il, cfg = run_from_command_line(__doc__.splitlines()[0], arguments, checkpoint="best.pt")
    k, track = cfg.rl.action_repeat, cfg.test_tracks[0]
    ref, searched = search_reference(track, cfg.run.reward, max(cfg.eval.selection_starts, 2), cfg.eval.seconds)
    if ref["curve_speed"] is None:  # the expert's own plan won: steer the best planned driver instead
        best = max((r for r in searched if r["curve_speed"] is not None), key=selection_score)
        print(f"the reference drives the expert's own speed plan; the plan rows use the best planned driver, {best}")
    else:
        best = ref
    plan = {"curve_speed": best["curve_speed"], "decel": best["decel"]}
    il_act, rl_act = net_policy(il), learner.policy()
    drivers = {"IL": (il_act, 1), f"RL policy (k = {k})": (rl_act, k), "reference": (reference_policy(ref), 1),
               "plan, IL steering": (plan_with_steering(il_act, **plan), 1),
               f"plan, RL steering (k = {k})": (plan_with_steering(rl_act, **plan), k)}
    rows = {name: drive(cfg, act, rep, SEEDS[args.starts]) for name, (act, rep) in drivers.items()}
    r_il, r_ref = rows["IL"]["return"], rows["reference"]["return"]
    print(f"{args.run.name}: {track} ({cfg.run.reward}), {cfg.eval.starts} {args.starts} starts, {cfg.eval.seconds:g} s each; "
          f"reference {ref}")
    print(f"{'driver':28s} {'return':>8s} {'fail':>4s} {'headroom':>8s}  " + " ".join(f"{z:>9s}" for z in ZONE_NAMES)
          + f"  {'km/h curves':>11s} {'straights':>9s}")
    for name, r in rows.items():
        print(f"{name:28s} {r['return']:>8,.0f} {r['failures']:>4d} {headroom_captured(r['return'], r_il, r_ref):>8.2f}  "
              + " ".join(f"{r[z]:>9,.0f}" for z in ZONE_NAMES)
              + f"  {r['speed_curves_kmh']:>11.1f} {r['speed_straights_kmh']:>9.1f}")


if __name__ == "__main__":
    main()
