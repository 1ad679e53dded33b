"""Evaluation: one rollout function over a VecEnv, and the figures of a drive, each defined once.

`rollout(track, act, starts, ...)` drives N cars together, each from its own start (the start
line, or random points of the track fixed by a seed: the same for every policy), each with its
own stop rule: it stops at its first failure (crashed, off the track, backwards, stalled), after
`steps` actions, or once it has completed `laps` laps and driven the longest horizon. Test
drives during training, the final evaluation, the random-start evaluation, DAgger's round tests,
the reference drivers (`dirl.learn.yardstick`) and the experiments all call it.

A policy is `act(obs, env) -> (N, 3)` actions; `obs` is the VecEnv's observation of all N cars
(a car that has stopped keeps being stepped, and its figures no longer change).

The figures of one car's drive (`Drives.row(i)`):
- `distance_m`: distance raced before the drive stopped; `laps`: laps completed (distance over
  the track's length, from wherever the car started); `lap_time_s`: the first lap's time (0: none);
- `return_H`: the sum of rewards over the first H actions (a failure's penalty included); `return`: over the drive;
- `failure`: "none" or why it failed; `steps`: actions driven;
- `avg_speed_kmh`: distance over driven time; `mean_abs_trackpos`;
- `speed_curves_kmh` / `speed_straights_kmh` / `abs_trackpos_curves`: in eq7's curve (d1 <= 10 m)
  and straight (d1 > 50 m) zones;
- `start_m`: where it started (distance from the start line).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

import dirl

#: A policy for `rollout`: (observation of all cars, env) -> (N, 3) actions.
Act = Callable[[dict, "dirl.VecEnv"], np.ndarray]
FAILURES = ("crashed", "off_track", "stalled", "backwards")
LONG_HORIZON = 3000
"""Actions of the long fixed-horizon return: 300 from a standing start are mostly
full-throttle acceleration; 3000 include the curves."""
#: d1 (m) at or below which a car is in a curve, and above which it is on a straight (eq7's zones).
CURVE_D1 = dirl.REWARD_PARAMS["d_curve"]
STRAIGHT_D1 = dirl.REWARD_PARAMS["d_approach"]
#: eq7's zones, in the order `eq7_zones` returns them.
ZONE_NAMES = ("straight", "approach", "curve")


def eq7_zones(d1: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of eq7's zones for distances `d1` (m) to the next curve: straight (d1 > 50 m),
    approach (10 < d1 <= 50 m) and curve (d1 <= 10 m), the simulator's d_approach and d_curve."""
    return {"straight": d1 > STRAIGHT_D1, "approach": (d1 > CURVE_D1) & (d1 <= STRAIGHT_D1), "curve": d1 <= CURVE_D1}


@dataclass(frozen=True)
class Starts:
    """Where a rollout's cars start. `seed` None: one car at the start line; else `count` cars
    at random points of the track (on the axis, at rest), fixed by the track and `seed`."""

    count: int = 1
    seed: int | None = None

    @staticmethod
    def line() -> "Starts":
        return Starts(1, None)

    @staticmethod
    def random(count: int, seed: int) -> "Starts":
        if count < 1:
            raise ValueError(f"starts must be at least 1, got {count}")
        return Starts(count, seed)


#: Seeds of the start sets (issue 23's protocol: choose on one set, report on another).
SELECTION_SEED = 1
TEST_SEED = 0


@dataclass
class Drives:
    """Per-car results of a rollout (arrays of length N) and, when recorded, trajectories:
    per car an (T, 5) array of (x, y, speed km/h, trackPos, d1) after each action."""

    distance_m: np.ndarray
    laps: np.ndarray
    lap_time_s: np.ndarray
    steps: np.ndarray
    failure: list[str]
    returns: dict[int, np.ndarray]
    total_return: np.ndarray
    start_m: np.ndarray
    control_steps: np.ndarray
    trajectories: list[np.ndarray] = field(default_factory=list)

    @property
    def failed(self) -> np.ndarray:
        return np.array([f != "none" for f in self.failure])

    def row(self, i: int = 0) -> dict:
        """The figures of car i's drive (the module doc defines them)."""
        traj = self.trajectories[i] if self.trajectories else np.zeros((0, 5), np.float32)
        t_s = float(self.control_steps[i]) * 0.02
        out = {"distance_m": float(self.distance_m[i]), "laps": int(self.laps[i]),
               "lap_time_s": float(self.lap_time_s[i]),
               "avg_speed_kmh": float(self.distance_m[i]) / t_s * 3.6 if t_s > 0 else 0.0,
               **{f"return_{h}": float(r[i]) for h, r in self.returns.items()},
               "return": float(self.total_return[i]), "steps": int(self.steps[i]), "failure": self.failure[i],
               "start_m": float(self.start_m[i]),
               "mean_abs_trackpos": float(np.mean(np.abs(traj[:, 3]))) if len(traj) else float("nan"),
               **zone_stats(traj)}
        if self.trajectories:
            out["trajectory"] = traj
        return out


def zone_stats(traj: np.ndarray) -> dict:
    """Mean speed (km/h) in curves and on straights and mean |trackPos| in curves, from
    trajectory rows (x, y, speed km/h, trackPos, d1)."""
    if len(traj) == 0:
        return {"speed_curves_kmh": float("nan"), "speed_straights_kmh": float("nan"), "abs_trackpos_curves": float("nan")}
    v, pos, zones = traj[:, 2], np.abs(traj[:, 3]), eq7_zones(traj[:, 4])
    mean = lambda x, m: float(x[m].mean()) if m.any() else float("nan")  # noqa: E731
    return {"speed_curves_kmh": mean(v, zones["curve"]), "speed_straights_kmh": mean(v, zones["straight"]),
            "abs_trackpos_curves": mean(pos, zones["curve"])}


def rollout(track, act: Act, starts: Starts | None = None, *, reward: str = "eq7", steps: int = 6000,
            action_repeat: int = 1, laps: int | None = 1, horizons: tuple[int, ...] = (300, LONG_HORIZON),
            image: bool = True, image_size=(64, 64), expert_speed: float = 1.0, record: bool = True,
            on_step: Callable[[int, dict, "dirl.VecEnv"], None] | None = None, env_options: dict | None = None) -> Drives:
    """Drives `starts.count` cars with `act` (see the module doc). A car stops at its first
    failure, after `steps` actions, or (`laps` not None) once it has `laps` laps and has driven
    max(`horizons`) actions. `on_step(t, obs, env)` is called after every step (t from 1);
    `env_options`: more `VecEnv` arguments (a look: `appearance_seed`, `visual_randomization`;
    `seed`, for the start line's env, default 0)."""
    starts = starts or Starts.line()
    n = starts.count
    opts = dict(env_options or {})
    seed = opts.pop("seed", 0) if starts.seed is None else starts.seed
    env = dirl.VecEnv(track, num_envs=n, seed=seed, reward=reward, max_steps=(steps + 1) * action_repeat,
                      image=image, image_size=tuple(image_size), action_repeat=action_repeat,
                      random_start=starts.seed is not None, perturb=0.0, expert_speed=expert_speed, **opts)
    obs, _ = env.reset(seed=seed)
    names = env.sensor_names
    cols = [names.index(k) for k in ("speedX", "trackPos", "d1")]
    start_m = obs["sensors"][:, names.index("distFromStart")].astype(np.float64)
    horizon = max(horizons) if horizons else 0
    active = np.ones(n, bool)
    dist, lap, lap_time = np.zeros(n), np.zeros(n, int), np.zeros(n)
    n_steps, ctrl = np.zeros(n, int), np.zeros(n, int)
    rets = {h: np.zeros(n) for h in horizons}
    total = np.zeros(n)
    failure = ["none"] * n
    traj: list[list] = [[] for _ in range(n)] if record else []
    for t in range(1, steps + 1):
        obs, r, term, _, info = env.step(np.asarray(act(obs, env), np.float32))
        if on_step is not None:
            on_step(t, obs, env)
        idx = np.flatnonzero(active)
        total[idx] += r[idx]
        for h in horizons:
            if t <= h:
                rets[h][idx] += r[idx]
        n_steps[idx] = t
        dist[idx] = info["dist_raced"][idx]
        lap[idx] = info["lap"][idx]
        ctrl[idx] = info["steps"][idx]
        new_lap = idx[(info["lap"][idx] >= 1) & (lap_time[idx] == 0)]
        lap_time[new_lap] = info["lap_time"][new_lap]
        if record:
            xy = env.car_poses()[:, :2]
            s = obs["sensors"]
            for i in idx:
                traj[i].append((xy[i, 0], xy[i, 1], s[i, cols[0]], s[i, cols[1]], s[i, cols[2]]))
        for i in idx[term[idx]]:
            failure[i] = next((k for k in FAILURES if info[k][i]), "failed")
            active[i] = False
        if laps is not None:
            active[idx[(info["lap"][idx] >= laps) & (t >= horizon)]] = False
        if not active.any():
            break
    return Drives(dist, lap, lap_time, n_steps, failure, rets, total, start_m, ctrl,
                  [np.array(x, np.float32).reshape(-1, 5) for x in traj])


def start_line_drive(act: Act, track, reward: str = "eq7", steps: int = 6000, action_repeat: int = 1,
               image_size=(64, 64), laps: int = 1, horizons=(300, LONG_HORIZON)) -> dict:
    """One drive from the start line (the paper's test): the figures of `Drives.row`."""
    return rollout(track, act, Starts.line(), reward=reward, steps=steps, action_repeat=action_repeat, laps=laps,
                   horizons=horizons, image_size=image_size).row(0)


def from_starts(act: Act, track, starts: int, seed: int = TEST_SEED, steps: int = 300, reward: str = "eq7",
                action_repeat: int = 1, image_size=(64, 64)) -> Drives:
    """`starts` drives of `steps` actions from random points (the same for every policy with
    this seed), each counted up to its first failure."""
    return rollout(track, act, Starts.random(starts, seed), reward=reward, steps=steps, action_repeat=action_repeat,
                   laps=None, horizons=(steps,), image_size=image_size, record=False)


def net_policy(net, device=None) -> Act:
    """An image-to-action network (the IL net) as a policy."""
    import torch

    device = device or next(net.parameters()).device
    net.eval()

    @torch.no_grad()
    def act(obs: dict, env=None) -> np.ndarray:
        return net(torch.from_numpy(obs["image"]).to(device)).cpu().numpy().astype(np.float32)
    return act


def paired_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 10_000, seed: int = 0) -> dict:
    """Mean of the per-start differences a - b and its bootstrap 95% confidence interval."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    rng = np.random.default_rng(seed)
    boots = d[rng.integers(0, len(d), (n_boot, len(d)))].mean(1)
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return {"mean": float(d.mean()), "ci95": (float(lo), float(hi)), "n": len(d)}
