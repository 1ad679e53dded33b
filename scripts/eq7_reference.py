"""What eq7 pays a driver that does what it asks, as a yardstick for the learned policies.

The expert steers (its pure pursuit at `--expert-speed`); the speed is eq7's: full throttle on
straights, braking at `--decel` m/s^2 so as to reach `--curve-speed` km/h where the next curve
starts, that speed held in curves. Prints the eq7 return over the first 300, 1,200 and 3,000
control steps (6, 24 and 60 s) from the start line, beside the expert's own. Also takes
`--action-repeat k` to count the returns in actions of k control steps, as `dirl.train` does.

    python scripts/eq7_reference.py --track ../shared/tracks/g-track-1.xml
"""
from __future__ import annotations

import argparse

import numpy as np

import dirl
from dirl.il import curve_stats
from dirl.yardstick import eq7_driver_actions


def drive(track: str, steps: int, curve_speed: float | None, decel: float, expert_speed: float) -> dict:
    env = dirl.VecEnv(track, num_envs=1, seed=0, reward="eq7", max_steps=steps + 1, image=False, expert_speed=expert_speed)
    obs, _ = env.reset(seed=0)
    names = env.sensor_names
    i_v, i_d1, i_pos = names.index("speedX"), names.index("d1"), names.index("trackPos")
    rewards, traj = [], []
    failed = False
    for _ in range(steps):
        if curve_speed is None:
            a = env.expert_actions()
        else:
            a = eq7_driver_actions(env, obs["sensors"], curve_speed, decel)
        obs, r, term, _, _ = env.step(a)
        s = obs["sensors"][0]
        rewards.append(float(r[0]))
        traj.append((0.0, 0.0, s[i_v], s[i_pos], s[i_d1]))
        if term[0]:
            failed = True
            break
    return {"rewards": np.array(rewards), "failed": failed, **curve_stats(np.array(traj, np.float32))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--track", default=dirl.DEFAULT_TRACK)
    p.add_argument("--curve-speed", type=float, default=50.0, help="km/h held in curves (eq7's alpha: 50)")
    p.add_argument("--decel", type=float, default=8.0, help="planned braking, m/s^2")
    p.add_argument("--expert-speed", type=float, default=0.7, help="the steering expert's speed scale")
    p.add_argument("--action-repeat", type=int, default=1)
    args = p.parse_args()
    k = args.action_repeat
    horizons = (300, 1200, 3000)
    for name, cs in (("eq7 driver", args.curve_speed), (f"expert at {args.expert_speed}", None)):
        r = drive(args.track, 3000 * k, cs, args.decel, args.expert_speed)
        sums = ", ".join(f"{h} steps {r['rewards'][: h * k].sum():,.0f}" for h in horizons)
        print(f"{name}: {sums}; curves {r['speed_curves_kmh']:.1f} km/h, straights {r['speed_straights_kmh']:.1f} km/h, "
              f"abs(trackPos) in curves {r['abs_trackpos_curves']:.3f}{'; FAILED' if r['failed'] else ''}")


if __name__ == "__main__":
    main()
