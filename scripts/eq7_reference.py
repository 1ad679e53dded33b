"""What eq7 pays a driver that does what it asks, as a yardstick for the learned policies.

The expert steers (its pure pursuit at `--expert-speed`); the speed is eq7's: full throttle on
straights, braking at `--decel` m/s^2 so as to reach `--curve-speed` km/h where the next curve
starts, that speed held in curves (`dirl.learn.yardstick`). Prints the eq7 return over the first
300, 1,200 and 3,000 steps from the start line, beside the expert's own. `--action-repeat k`
counts the returns in actions of k control steps, as `python -m dirl.train` does.
`--curve-speed` and `--decel` take comma-separated lists: one row per pair (the best plan of
the family).

`--il <il.pt>` also drives that IL policy and the eq7 plan with the IL policy's steering in
place of the expert's: what a DIRL actor that keeps the IL steering (the default anchor holds
it 100x harder than the speed) can earn by its speed alone, if it drove the plan. The best
plan of a grid is a ceiling for the runs in practice (docs/history.md), not a proof that no
speed policy does better.

    python scripts/eq7_reference.py --track ../shared/tracks/g-track-1.xml --action-repeat 4 \\
        --curve-speed 47,50 --decel 6,8 --il runs/<run>/il/il.pt

`--search` runs instead the evaluation protocol's reference search
(`dirl.learn.yardstick.search_reference`, every candidate on the selection starts) and drives
the chosen driver from the test starts, as `python -m dirl.train` does.
"""
from __future__ import annotations

import argparse

import dirl
from dirl.learn.evaluate import Act, Starts, net_policy, rollout
from dirl.learn.split import load_il_checkpoint
from dirl.learn.yardstick import expert, plan_with_steering


def floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",")]


def search(track: str, reward: str) -> None:
    from dirl.learn.evaluate import evaluate_policy
    from dirl.learn.yardstick import reference_policy, search_reference

    best, rows = search_reference(track, reward)
    for r in sorted(rows, key=lambda r: (-r["selection_failures"], r["selection_return"]), reverse=True):
        print(f"expert speed {r['expert_speed']}, curve {r['curve_speed']} km/h, braking {r['decel']} m/s^2: "
              f"selection return {r['selection_return']:,.0f}, {r['selection_failures']} failures")
    ev = evaluate_policy(reference_policy(best), track, "reference", reward=reward, image=False,
                         expert_speed=best["expert_speed"]).summary()
    print(f"chosen {best}: test return {ev['test_return']:,.0f}, {ev['test_failures']} failures from "
          f"{ev['test_starts']} test starts; laps: start line {ev['start_line_lap']}, {ev['lap_points_lapped']}/4 points")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--track", default=dirl.DEFAULT_TRACK)
    p.add_argument("--curve-speed", type=floats, default=[50.0], help="km/h held in curves (eq7's alpha: 50); a list: a grid")
    p.add_argument("--decel", type=floats, default=[8.0], help="planned braking, m/s^2; a list: a grid")
    p.add_argument("--expert-speed", type=float, default=0.7, help="the steering expert's speed scale")
    p.add_argument("--action-repeat", type=int, default=1)
    p.add_argument("--il", default="", help="an IL checkpoint: also drive it, and the plan with its steering")
    p.add_argument("--reward", default="eq7", help="--search: the reward to search for")
    p.add_argument("--search", action="store_true", help="the protocol's reference search (see the doc)")
    args = p.parse_args()
    if args.search:
        search(args.track, args.reward)
        return
    horizons = (300, 1200, 3000)
    steps = max(horizons)
    il = load_il_checkpoint(args.il)[0] if args.il else None
    rows: list[tuple[str, Act]] = [(f"expert at {args.expert_speed}", expert)]
    if il is not None:
        rows.append(("IL", net_policy(il)))
    for cs in args.curve_speed:
        for dec in args.decel:
            rows.append((f"eq7 plan {cs:g} km/h, {dec:g} m/s^2", plan_with_steering(None, cs, dec)))
            if il is not None:
                rows.append(("  the same, IL steering", plan_with_steering(net_policy(il), cs, dec)))
    for name, act in rows:
        d = rollout(args.track, act, Starts.line(), reward="eq7", steps=steps, action_repeat=args.action_repeat,
                    laps=None, horizons=horizons, image=il is not None,
                    image_size=il.cfg.image_size if il is not None else (64, 64), expert_speed=args.expert_speed)
        r = d.row(0)  # the zone figures from the states after each action
        sums = ", ".join(f"{h} steps {r[f'return_{h}']:,.0f}" for h in horizons)
        print(f"{name}: {sums}; curves {r['speed_curves_kmh']:.1f} km/h, straights {r['speed_straights_kmh']:.1f} km/h, "
              f"abs(trackPos) in curves {r['abs_trackpos_curves']:.3f}{'; FAILED' if d.failed[0] else ''}", flush=True)


if __name__ == "__main__":
    main()
