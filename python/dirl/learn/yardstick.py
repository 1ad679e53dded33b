"""The reference driver: the expert's steering, full throttle where eq7 pays for speed, braking
to eq7's curve speed on a planned profile. It reads the true state, so it measures what eq7
pays, not a vision policy; with `steering` from a policy (an IL net's) it measures what that
policy's steering allows: what a DIRL actor that keeps the IL steering and learns only the
speed could reach. Drive it with `dirl.learn.evaluate.rollout`.

The speed target at distance d1 (m) to the next curve is the speed from which braking at
`decel` m/s^2 reaches `curve_speed` km/h where the curve starts (d1 = 10 m, eq7's curve
threshold): `v = sqrt((curve_speed / 3.6)^2 + 2 decel (d1 - 10)) * 3.6`, and `curve_speed` in
the curve. The throttle is full more than 1 km/h below the target and eases off above it; the
brake grows with the excess above target + 1 km/h.
"""
from __future__ import annotations

import numpy as np

import dirl
from dirl.learn.evaluate import Act


def target_speed(d1: float, curve_speed: float = 50.0, decel: float = 8.0) -> float:
    """The planned speed (km/h) at `d1` m before the next curve (see the module doc)."""
    d_curve = dirl.REWARD_PARAMS["d_curve"]
    if d1 <= d_curve:
        return curve_speed
    return float(np.sqrt((curve_speed / 3.6) ** 2 + 2 * decel * (d1 - d_curve)) * 3.6)


def eq7_driver_actions(env: dirl.VecEnv, sensors: np.ndarray, curve_speed: float | np.ndarray = 50.0,
                       decel: float = 8.0, steering: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) actions for the cars of `env` whose sensors are `sensors` (N, S): the expert's
    steering (or `steering`, (N,)) with the planned throttle and brake; `curve_speed` is one
    for all cars or one per car, (N,)."""
    names = env.sensor_names
    v, d1 = sensors[:, names.index("speedX")], sensors[:, names.index("d1")]
    a = env.expert_actions()
    if steering is not None:
        a[:, 0] = steering
    curve_speeds = np.broadcast_to(np.asarray(curve_speed, np.float64), (len(a),))
    for i in range(len(a)):
        target = target_speed(float(d1[i]), float(curve_speeds[i]), decel)
        a[i, 1] = 1.0 if v[i] < target - 1 else max(0.0, 0.3 - 0.1 * (v[i] - target))
        a[i, 2] = 0.0 if v[i] < target + 1 else min(1.0, 0.1 * (v[i] - target))
    return a


def expert(obs: dict, env: dirl.VecEnv) -> np.ndarray:
    """The simulator's expert (its own steering and speed plan)."""
    return env.expert_actions()


def plan_with_steering(steer: Act | None = None, curve_speed: float = 50.0, decel: float = 8.0) -> Act:
    """The eq7 plan as a policy, steered by the policy `steer` (its steering only) or, with
    None, by the expert."""
    def act(obs: dict, env: dirl.VecEnv) -> np.ndarray:
        steering = None if steer is None else np.asarray(steer(obs, env))[:, 0]
        return eq7_driver_actions(env, obs["sensors"], curve_speed, decel, steering=steering)
    return act
