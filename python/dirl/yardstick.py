"""A hand-written eq7 driver, the yardstick for the learned policies: the expert's steering,
full throttle where eq7 pays for speed, braking to eq7's curve speed on a planned profile.

The speed target at distance d1 (m) to the next curve is the speed from which braking at
`decel` m/s^2 reaches `curve_speed` km/h where the curve starts (d1 = 10 m, eq7's curve
threshold): `v = sqrt((curve_speed / 3.6)^2 + 2 decel (d1 - 10)) * 3.6`, and `curve_speed` in
the curve. The throttle is full more than 1 km/h below the target and eases off above it; the
brake grows with the excess above target + 1 km/h. It reads the true state, so it is a measure
of what eq7 pays, not a vision policy (`scripts/eq7_reference.py`, `scripts/reward_zones.py`).
With `steering` from a policy (an IL net's, say) it measures what that policy's steering allows:
the return a DIRL actor that keeps the IL steering and learns only the speed could reach.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import torch

import dirl

#: A driver for `drive`: (observation, env) -> (1, 3) actions.
Act = Callable[[dict, dirl.VecEnv], np.ndarray]


def policy_driver(policy: Callable[[dict], np.ndarray]) -> Act:
    """A policy that reads the observation alone (`dirl.il.net_policy`, `Learner.policy`) as a
    driver for `drive` and `drive_from_starts`."""
    return lambda obs, env: policy(obs)


def target_speed(d1: float, curve_speed: float = 50.0, decel: float = 8.0) -> float:
    """The planned speed (km/h) at `d1` m before the next curve (see the module doc)."""
    d_curve = dirl.REWARD_PARAMS["d_curve"]
    if d1 <= d_curve:
        return curve_speed
    return float(np.sqrt((curve_speed / 3.6) ** 2 + 2 * decel * (d1 - d_curve)) * 3.6)


def eq7_driver_actions(env: dirl.VecEnv, sensors: np.ndarray, curve_speed: float | np.ndarray = 50.0,
                       decel: float = 8.0, steering: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) actions for the cars of `env` whose sensors are `sensors` (N, S): the expert's
    steering (or `steering`, (N,), when given) with the planned throttle and brake;
    `curve_speed` is one for all cars or one per car, (N,)."""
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


def plan_with_steering(net: torch.nn.Module | None, curve_speed: float = 50.0, decel: float = 8.0) -> Act:
    """The eq7 plan as a driver for `drive`, steered by `net` (an IL net: images in, actions
    out; the observations must then carry images) or, with None, by the expert."""
    def act(obs: dict, env: dirl.VecEnv) -> np.ndarray:
        steering = None
        if net is not None:
            with torch.no_grad():
                steering = net(torch.from_numpy(obs["image"])).numpy()[:, 0]
        return eq7_driver_actions(env, obs["sensors"], curve_speed, decel, steering=steering)
    return act


def drive(track: str | dirl.Track, steps: int, act: Act, action_repeat: int = 1, image: bool = False,
          expert_speed: float = 1.0) -> dict:
    """One car from the start line (seed 0, reward eq7) driven by `act` for `steps` actions of
    `action_repeat` control steps, or until it fails. Returns the actions' rewards, whether it
    failed, and after each action (speedX km/h, trackPos, d1 m) as `states` (n, 3)."""
    env = dirl.VecEnv(track, num_envs=1, seed=0, reward="eq7", max_steps=(steps + 1) * action_repeat, image=image,
                      expert_speed=expert_speed, action_repeat=action_repeat)
    obs, _ = env.reset(seed=0)
    cols = [env.sensor_names.index(k) for k in ("speedX", "trackPos", "d1")]
    rewards, states, failed = [], [], False
    for _ in range(steps):
        obs, r, term, _, _ = env.step(act(obs, env))
        rewards.append(float(r[0]))
        states.append(obs["sensors"][0, cols])
        if term[0]:
            failed = True
            break
    return {"rewards": np.array(rewards), "failed": failed, "states": np.array(states, np.float32).reshape(-1, 3)}


def drive_from_starts(track: str | dirl.Track, starts: int, steps: int, act: Act, action_repeat: int = 1,
                      reward: str = "eq7", seed: int = 0, image_size=(64, 64)) -> dict:
    """`starts` cars, each from its own random point of the track (on the axis, at rest; the
    points depend on the track and `seed` only), driven together by `act` (with images) for
    `steps` actions of `action_repeat` control steps. A car's return stops at its first failure
    (the penalty included). Returns per car `return`, `failed` and `start_m` (distance from the
    start line): the same starts for every driver with the same seed, so two drivers compare
    start by start.
    (`drive` and every test drive start at the start line: one sample of a chaotic system, in
    which actions that differ by 1e-7 changed a 300-action return by 0.7%.)"""
    if starts < 1 or steps < 1:
        raise ValueError(f"starts and steps must be at least 1, got {starts} and {steps}")
    env = dirl.VecEnv(track, num_envs=starts, seed=seed, reward=reward, max_steps=(steps + 1) * action_repeat,
                      image=True, image_size=image_size, action_repeat=action_repeat, random_start=True, perturb=0.0)
    obs, _ = env.reset(seed=seed)
    start_m = obs["sensors"][:, env.sensor_names.index("distFromStart")].astype(np.float64)
    returns = np.zeros(starts)
    failed = np.zeros(starts, bool)
    for _ in range(steps):
        obs, r, term, _, _ = env.step(act(obs, env))
        returns += np.where(failed, 0.0, r)  # a failed car's next step is its reset: not counted
        failed |= term
    return {"return": returns, "failed": failed, "start_m": start_m}
