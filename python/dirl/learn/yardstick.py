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

The reference driver of a track and reward (`search_reference`) is the best of a documented
family (`candidates()`): the expert alone at speed scales 0.7 and 1.0, and the plan at curve
speeds 40-70 km/h and braking 5 or 8 m/s^2 with either expert's steering: 18 drivers, ranked by
fewer failures then the mean return from the selection starts (never the test starts). It is a
yardstick, not a bound: a learned policy may beat it.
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
                       decel: float | np.ndarray = 8.0, steering: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) actions for the cars of `env` whose sensors are `sensors` (N, S): the expert's
    steering (or `steering`, (N,)) with the planned throttle and brake; `curve_speed` and
    `decel` are one for all cars or one per car, (N,)."""
    names = env.sensor_names
    v, d1 = sensors[:, names.index("speedX")].astype(np.float64), sensors[:, names.index("d1")].astype(np.float64)
    a = env.expert_actions()
    if steering is not None:
        a[:, 0] = steering
    cs = np.broadcast_to(np.asarray(curve_speed, np.float64), (len(a),))
    dec = np.broadcast_to(np.asarray(decel, np.float64), (len(a),))
    d_curve = dirl.REWARD_PARAMS["d_curve"]
    target = np.where(d1 <= d_curve, cs, np.sqrt((cs / 3.6) ** 2 + 2 * dec * np.maximum(d1 - d_curve, 0.0)) * 3.6)
    a[:, 1] = np.where(v < target - 1, 1.0, np.maximum(0.0, 0.3 - 0.1 * (v - target)))
    a[:, 2] = np.where(v < target + 1, 0.0, np.minimum(1.0, 0.1 * (v - target)))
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


#: The reference driver's search (`search_reference`): the expert alone at these speed scales,
#: and the speed plan at every (curve speed km/h, braking m/s^2) with the expert's steering at
#: each of these speed scales.
EXPERT_SPEEDS = (0.7, 1.0)
CURVE_SPEEDS = (40.0, 50.0, 60.0, 70.0)
DECELS = (5.0, 8.0)


def candidates() -> list[dict]:
    """Every driver of the reference search, as {expert_speed, curve_speed, decel} (None: the
    expert's own speed plan)."""
    out = []
    for es in EXPERT_SPEEDS:
        out.append({"expert_speed": es, "curve_speed": None, "decel": None})
        out += [{"expert_speed": es, "curve_speed": cs, "decel": d} for cs in CURVE_SPEEDS for d in DECELS]
    return out


def reference_policy(params: dict | list[dict]) -> Act:
    """The driver `params` of `candidates()` as a policy (a list of m of them: car i drives
    params[i // (N / m)], for batched searches)."""
    plist = params if isinstance(params, list) else [params]

    def act(obs: dict, env: dirl.VecEnv) -> np.ndarray:
        per = env.num_envs // len(plist)
        cs = np.repeat([p["curve_speed"] if p["curve_speed"] is not None else np.nan for p in plist], per)
        dec = np.repeat([p["decel"] if p["decel"] is not None else 1.0 for p in plist], per)
        a = eq7_driver_actions(env, obs["sensors"], np.nan_to_num(cs, nan=50.0), dec)
        own = np.isnan(cs)
        a[own] = env.expert_actions()[own]
        return a
    return act


def search_reference(track, reward: str = "eq7", starts: int = 16, seconds: float | None = None) -> tuple[dict, list[dict]]:
    """The reference driver of `track` and `reward`: the best of `candidates()` by mean return
    over the selection starts (`evaluate.SELECTION_SEED`, `seconds` each, at 20 ms a control
    step; fewer failures first). Returns (its params, one row per candidate)."""
    from dirl.learn.evaluate import (
        SELECTION_SEED,
        TEST_SECONDS,
        Starts,
        actions_in,
        rollout,
        selection_score,
    )

    h = actions_in(seconds or TEST_SECONDS, 1)
    rows = []
    for es in EXPERT_SPEEDS:
        group = [c for c in candidates() if c["expert_speed"] == es]
        d = rollout(track, reference_policy(group), Starts(False, starts, SELECTION_SEED, copies=len(group)),
                    reward=reward, steps=h, laps=None, horizons=(h,), image=False, expert_speed=es, record=False)
        for j, c in enumerate(group):
            sl = slice(j * starts, (j + 1) * starts)
            rows.append({**c, "selection_return": float(d.returns[h][sl].mean()),
                         "selection_failures": int(d.failed[sl].sum())})
    best = max(rows, key=selection_score)
    return {k: best[k] for k in ("expert_speed", "curve_speed", "decel")}, rows
