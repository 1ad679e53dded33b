"""Evaluation: one rollout function over a VecEnv, the figures of a drive, each defined once,
and the evaluation protocol (docs/learning.md, "Evaluation").

`rollout(track, act, starts, ...)` drives N cars together, each from its own start (`Starts`:
the start line, points of the track drawn by a seed, fixed fractions of the lap: the same for
every policy), each with its own stop rule: it stops at its first failure (crashed, off the
track, backwards, stalled), after its `steps` actions, or once it has completed `laps` laps and
driven the longest horizon. Test drives during training, DAgger's round tests, the final
evaluation, the reference drivers (`dirl.learn.yardstick`), the experiments and `dirl.view`
all call it.

The protocol: checkpoints and DAgger rounds are chosen on the selection starts
(`training_test`, `checkpoint_score`, `selection_score`, `SELECTION_SEED`); reported figures come from the test
starts and the lap drives (`evaluate_policy`, `TEST_SEED`, `LAP_POINTS`), compared start by
start (`compare`, `paired_difference`) and against the reference driver (`headroom_captured`);
options are decided on the validation starts (`VALIDATION_SEED`, `dirl.learn.validate`).

A policy is `act(obs, env) -> (N, 3)` actions; `obs` is the VecEnv's observation of all N cars
(a car that has stopped keeps being stepped, and its figures no longer change). A policy marked
`per_car` (a network on each car's own image: `net_policy`, a learner's `policy()`) is given
only the cars still driving, and the stopped ones get a zero action.

The figures of one car's drive (`Drives.row(i)`):
- `distance_m`: distance raced before the drive stopped; `laps`: laps completed (distance over
  the track's length, from wherever the car started); `lap_time_s`: the first lap's time (0: none);
- `return_H`: the sum of rewards over the first H actions (a failure's penalty included); `return`: over the drive;
- `failure`: "none" or why it failed; `steps`: actions driven;
- `avg_speed_kmh`: distance over driven time; `mean_abs_trackpos`;
- `speed_curves_kmh` / `speed_straights_kmh` / `abs_trackpos_curves`: in eq7's curve (d1 <= 10 m)
  and straight (d1 > 50 m) zones; `speed_error_curves_kmh`: the mean of abs(speed - alpha) in
  curves, what eq7's curve term charges (alpha = 50 km/h);
- `return_straight` / `return_approach` / `return_curve`: the part of `return` earned in each of
  eq7's zones (by d1 after the action; the three sum to `return`);
- `start_m`: where it started (distance from the start line).
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Callable

import numpy as np

import dirl
from dirl.learn.rl.noise import CONTROL_DT  # seconds of one control step

#: A policy for `rollout`: (observation of all cars, env) -> (N, 3) actions.
Act = Callable[[dict, "dirl.VecEnv"], np.ndarray]
FAILURES = ("crashed", "off_track", "stalled", "backwards")
LONG_HORIZON = 3000
"""Actions of the long fixed-horizon return: 300 from a standing start are mostly
full-throttle acceleration; 3000 include the curves."""
#: d1 (m) at or below which a car is in a curve, and above which it is on a straight (eq7's zones).
CURVE_D1 = dirl.REWARD_PARAMS["d_curve"]
STRAIGHT_D1 = dirl.REWARD_PARAMS["d_approach"]
#: eq7's curve speed (km/h): its curve term is alpha - abs(speed - alpha).
CURVE_KMH = dirl.REWARD_PARAMS["alpha"]
#: eq7's zones, in the order `eq7_zones` returns them.
ZONE_NAMES = ("straight", "approach", "curve")


def per_car(act: Act) -> Act:
    """Marks `act` as a policy whose action for a car depends on that car's observation only,
    so that `rollout` infers only the cars still driving (in the evaluation's lap drives, 36 %
    of the cars stepped had stopped; docs/benchmarks.md)."""
    act.per_car = True
    return act


def eq7_zones(d1: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of eq7's zones for distances `d1` (m) to the next curve: straight (d1 > 50 m),
    approach (10 < d1 <= 50 m) and curve (d1 <= 10 m), the simulator's d_approach and d_curve."""
    return {"straight": d1 > STRAIGHT_D1, "approach": (d1 > CURVE_D1) & (d1 <= STRAIGHT_D1), "curve": d1 <= CURVE_D1}


@dataclass(frozen=True)
class Starts:
    """Where a rollout's cars start, on the axis and at rest, in this order: the start line
    (`start_line`), `count` points drawn uniformly along the track by `seed`, and the fixed
    fractions `points` of the lap. The same for every policy on a track."""

    start_line: bool = True
    count: int = 0
    seed: int | None = None
    points: tuple[float, ...] = ()
    copies: int = 1
    """The whole set this many times over (to drive several variants of a policy side by side)."""

    def __post_init__(self):
        if self.count < 0 or (self.count and self.seed is None):
            raise ValueError(f"random starts need a count >= 0 and a seed, got count {self.count}, seed {self.seed}")
        if any(not 0 <= f < 1 for f in self.points):
            raise ValueError(f"start points are fractions of the lap in [0, 1), got {self.points}")
        if self.copies < 1 or self.n == 0:
            raise ValueError("a rollout needs at least one start")

    @staticmethod
    def line() -> "Starts":
        return Starts(True)

    @staticmethod
    def random(count: int, seed: int) -> "Starts":
        if count < 1:
            raise ValueError(f"starts must be at least 1, got {count}")
        return Starts(False, count, seed)

    @property
    def n(self) -> int:
        return (int(self.start_line) + self.count + len(self.points)) * self.copies

    def positions(self, length: float) -> np.ndarray:
        """Distances from the start line (m) of the cars, on a track `length` m long."""
        rand = np.random.default_rng(self.seed).uniform(0.0, length, self.count) if self.count else np.zeros(0)
        one = np.concatenate([np.zeros(int(self.start_line)), rand, np.asarray(self.points, np.float64) * length])
        return np.tile(one, self.copies)


#: Seeds of the start sets: checkpoints and DAgger rounds are chosen on the selection starts,
#: reported figures come from the test starts, and a change of option is decided on the
#: validation starts (`python -m dirl.experiments validate`).
SELECTION_SEED = 1
TEST_SEED = 0
VALIDATION_SEED = 2
#: The fixed full-lap start points, as fractions of the lap (the start line is driven besides).
LAP_POINTS = (0.125, 0.375, 0.625, 0.875)
TEST_SECONDS = 24.0
"""Length of the drives from the selection and test starts, in simulated seconds, the same for
every control rate: 1,200 actions at k = 1, 300 at k = 4 (the paper's 300 steps)."""
LAP_SECONDS = 1200.0
"""The longest drive from the start line or a lap point, in simulated seconds, the same for
every control rate (60,000 actions at k = 1, 15,000 at k = 4): above the allowance of one
second per 8 m and 60 s on every track up to 9 km, and time for Spring's 22 km at 66 km/h."""


def actions_in(seconds: float, action_repeat: int) -> int:
    """Actions of `action_repeat` control steps of 20 ms in `seconds`."""
    return max(1, round(seconds / (CONTROL_DT * action_repeat)))


def lap_actions(track: "dirl.Track", seconds: float, action_repeat: int) -> int:
    """The actions a lap drive is allowed: one simulated second per 8 m of `track` and 60 s
    more, at most `seconds` (the same time at every control rate)."""
    return actions_in(min(track.length / 8.0 + 60.0, seconds), action_repeat)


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
    zone_returns: np.ndarray
    """(N, 3): each car's return split by eq7's zones, in the order of `ZONE_NAMES`."""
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
               **zone_stats(traj), **{f"return_{z}": float(self.zone_returns[i, j]) for j, z in enumerate(ZONE_NAMES)}}
        if self.trajectories:
            out["trajectory"] = traj
        return out


def zone_stats(traj: np.ndarray) -> dict:
    """Mean speed (km/h) in curves and on straights, mean |trackPos| and mean |speed - alpha| in
    curves, from trajectory rows (x, y, speed km/h, trackPos, d1)."""
    if len(traj) == 0:
        return {"speed_curves_kmh": float("nan"), "speed_straights_kmh": float("nan"), "abs_trackpos_curves": float("nan"),
                "speed_error_curves_kmh": float("nan")}
    v, pos, zones = traj[:, 2], np.abs(traj[:, 3]), eq7_zones(traj[:, 4])
    mean = lambda x, m: float(x[m].mean()) if m.any() else float("nan")  # noqa: E731
    return {"speed_curves_kmh": mean(v, zones["curve"]), "speed_straights_kmh": mean(v, zones["straight"]),
            "abs_trackpos_curves": mean(pos, zones["curve"]), "speed_error_curves_kmh": mean(np.abs(v - CURVE_KMH), zones["curve"])}


def rollout(track, act: Act, starts: Starts | None = None, *, reward: str = "eq7", steps: int | np.ndarray = 6000,
            action_repeat: int = 1, laps: int | None = 1, horizons: tuple[int, ...] = (300, LONG_HORIZON),
            image: bool = True, image_size=(64, 64), expert_speed: float = 1.0, record: bool = True,
            on_step: Callable[[int, dict, "dirl.VecEnv"], None] | None = None, env_options: dict | None = None) -> Drives:
    """Drives `starts.n` cars with `act` (see the module doc). A car stops at its first
    failure, after `steps` actions (one number, or one per car), or (`laps` not None) once it
    has `laps` laps and has driven max(`horizons`) actions. `on_step(t, obs, env)` is called
    after every step (t from 1); `env_options`: more `VecEnv` arguments (a look:
    `appearance_seed`, `visual_randomization`; `seed`, default 0)."""
    starts = starts or Starts.line()
    horizons = tuple(sorted(set(horizons)))  # a horizon named twice is counted once
    n = starts.n
    opts = dict(env_options or {})
    seed = opts.pop("seed", 0)
    caps = np.broadcast_to(np.asarray(steps, np.int64), (n,)).copy()
    if caps.min() < 1:
        raise ValueError(f"steps must be at least 1, got {steps}")
    steps = int(caps.max())
    env = dirl.VecEnv(track, num_envs=n, seed=seed, reward=reward, max_steps=(steps + 1) * action_repeat,
                      image=image, image_size=tuple(image_size), action_repeat=action_repeat,
                      perturb=0.0, expert_speed=expert_speed, **opts)
    env.reset(seed=seed)
    for i, s0 in enumerate(starts.positions(env.track.length)):
        env.place(i, float(s0))
    obs, _ = env.observe()
    names = env.sensor_names
    cols = [names.index(k) for k in ("speedX", "trackPos", "d1")]
    start_m = obs["sensors"][:, names.index("distFromStart")].astype(np.float64)
    horizon = max(horizons) if horizons else 0
    active = np.ones(n, bool)
    dist, lap, lap_time = np.zeros(n), np.zeros(n, int), np.zeros(n)
    n_steps, ctrl = np.zeros(n, int), np.zeros(n, int)
    rets = {h: np.zeros(n) for h in horizons}
    total = np.zeros(n)
    by_zone = np.zeros((n, len(ZONE_NAMES)))
    failure = ["none"] * n
    traj: list[list] = [[] for _ in range(n)] if record else []
    rows = getattr(act, "per_car", False)
    for t in range(1, steps + 1):
        if rows and not active.all():
            a = np.zeros((n, 3), np.float32)
            a[active] = act({k: v[active] for k, v in obs.items()}, env)
        else:
            a = np.asarray(act(obs, env), np.float32)
        obs, r, term, _, info = env.step(a)
        if on_step is not None:
            on_step(t, obs, env)
        idx = np.flatnonzero(active)
        total[idx] += r[idx]
        zones = eq7_zones(obs["sensors"][idx, cols[2]])
        for j, z in enumerate(ZONE_NAMES):
            in_zone = idx[zones[z]]
            by_zone[in_zone, j] += r[in_zone]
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
        active[caps <= t] = False
        if not active.any():
            break
    return Drives(dist, lap, lap_time, n_steps, failure, rets, total, start_m, ctrl, by_zone,
                  [np.array(x, np.float32).reshape(-1, 5) for x in traj])


def start_line_drive(act: Act, track, reward: str = "eq7", steps: int = 6000, action_repeat: int = 1,
               image_size=(64, 64), laps: int = 1, horizons=(300, LONG_HORIZON)) -> dict:
    """One drive from the start line (the paper's test): the figures of `Drives.row`."""
    return rollout(track, act, Starts.line(), reward=reward, steps=steps, action_repeat=action_repeat, laps=laps,
                   horizons=horizons, image_size=image_size).row(0)


def from_starts(act: Act, track, starts: int, seed: int = TEST_SEED, steps: int = 300, reward: str = "eq7",
                action_repeat: int = 1, image_size=(64, 64), record: bool = False) -> Drives:
    """`starts` drives of `steps` actions from random points (the same for every policy with
    this seed), each counted up to its first failure; with `record` also their trajectories."""
    return rollout(track, act, Starts.random(starts, seed), reward=reward, steps=steps, action_repeat=action_repeat,
                   laps=None, horizons=(steps,), image_size=image_size, record=record)


def net_policy(net, device=None) -> Act:
    """An image-to-action network (the IL net) as a policy."""
    import torch

    device = device or next(net.parameters()).device
    net.eval()

    @torch.no_grad()
    def act(obs: dict, env=None) -> np.ndarray:
        return net(torch.from_numpy(obs["image"]).to(device)).cpu().numpy().astype(np.float32)
    return per_car(act)


def paired_difference(a: np.ndarray, b: np.ndarray, n_boot: int = 10_000, seed: int = 0) -> dict:
    """Mean of the per-start differences a - b and its bootstrap 95% confidence interval."""
    d = np.asarray(a, np.float64) - np.asarray(b, np.float64)
    rng = np.random.default_rng(seed)
    boots = d[rng.integers(0, len(d), (n_boot, len(d)))].mean(1)
    lo, hi = np.percentile(boots, [2.5, 97.5])
    return {"mean": float(d.mean()), "ci95": (float(lo), float(hi)), "n": len(d)}


def pooled_difference(diffs: list[np.ndarray]) -> dict:
    """Per-start differences of several seeds, every seed from the same starts: the mean over
    seeds of each start's difference, bootstrapped over starts; and the per-seed means."""
    m = np.mean(np.stack(diffs), axis=0)
    return paired_difference(m, np.zeros_like(m)) | {"per_seed": [float(d.mean()) for d in diffs]}


def pooled_average(a: list[np.ndarray], b: list[np.ndarray]) -> dict | None:
    """Per-start differences a - b of several runs from the same starts, averaged over the runs
    where both are finite (a drive that fails before its first curve has no curve speed), then
    bootstrapped over the starts; None when fewer than 2 starts have a figure."""
    d = np.stack([np.asarray(x, np.float64) - np.asarray(y, np.float64) for x, y in zip(a, b, strict=True)])
    ok = np.isfinite(d)
    have = ok.any(0)
    if have.sum() < 2:
        return None
    per_start = np.where(ok, d, 0.0).sum(0)[have] / ok.sum(0)[have]
    per_run = [float(np.mean(r[k])) if k.any() else float("nan") for r, k in zip(d, ok, strict=True)]
    return pooled_difference([per_start]) | {"per_seed": per_run}


def selection_score(test: dict) -> tuple[int, float]:
    """How DAgger rounds and the reference drivers rank (higher is better), from a
    `training_test`: fewer failures from the selection starts, then the higher mean return over them."""
    return (-int(test["selection_failures"]), float(test["selection_return"]))


def checkpoint_score(test: dict) -> float:
    """How the RL stage's test drives rank for rl/best.pt (higher is better), from a
    `training_test`: the mean return over the selection starts alone. A failure counts through
    what it forfeits (the penalty, and no reward after it), not before every other figure: ranked
    failures first, a run could keep its IL actor for one failure of 64 (docs/history.md,
    "best.pt by the selection return alone")."""
    return float(test["selection_return"])


def training_test(act: Act, tracks, *, reward: str = "eq7", action_repeat: int = 1, starts: int = 16,
                  seconds: float = TEST_SECONDS, line_seconds: float = LAP_SECONDS, image_size=(64, 64)) -> dict:
    """The test drive of a checkpoint or a DAgger round, on one track or on each of several
    (`tracks`), one batch a track: the start line (driven to a lap, allowed `lap_actions` with
    `line_seconds`: the row of `Drives.row`, the paper's test) and `starts` selection starts
    (`SELECTION_SEED`, `seconds` each). Returns the first track's start-line row with, over
    every track, `selection_return` (mean over the starts), `selection_failures` (summed),
    `selection_horizon` (actions) and `line_laps` (tracks lapped from the start line)."""
    from dirl.learn.config import track_list

    tracks = track_list(tracks)
    h = actions_in(seconds, action_repeat)
    rows, sel, failures = [], [], 0
    for track in tracks:
        track = track if isinstance(track, dirl.Track) else dirl.load_track(track)
        d = rollout(track, act, Starts(True, starts, SELECTION_SEED if starts else None), reward=reward,
                    steps=np.array([lap_actions(track, line_seconds, action_repeat)] + [h] * starts), action_repeat=action_repeat, laps=1,
                    horizons=(300, h), image_size=image_size, record=False)
        rows.append(d.row(0))
        sel.append(d.returns[h][1:] if starts else d.returns[h][:1])
        failures += int(d.failed[1:].sum()) if starts else int(d.failed[0])
    return rows[0] | {"selection_return": float(np.concatenate(sel).mean()), "selection_failures": failures,
                      "selection_horizon": h, "line_laps": sum(int(r["laps"] >= 1) for r in rows)}


@dataclass
class Evaluation:
    """One policy's drives under the evaluation protocol on one track: `test`, from the test
    starts, `horizon` actions each; `laps`, one lap from the start line and from each of
    `LAP_POINTS` (car 0 is the start line, the paper's test)."""

    policy: str
    action_repeat: int
    horizon: int
    test: Drives
    laps: Drives

    @property
    def returns(self) -> np.ndarray:
        """Per test start, the return over `horizon` actions (TEST_SECONDS)."""
        return self.test.returns[self.horizon]

    def per_start_zones(self) -> dict[str, np.ndarray]:
        """Per test start: mean speed (km/h) and |trackPos| in eq7's curves (NaN: no curve driven)."""
        z = [zone_stats(t) for t in self.test.trajectories]
        return {"speed_curves_kmh": np.array([x["speed_curves_kmh"] for x in z]),
                "abs_trackpos_curves": np.array([x["abs_trackpos_curves"] for x in z])}

    def summary(self) -> dict:
        t, lp = self.test, self.laps
        failed = t.failed
        traj = np.concatenate(t.trajectories) if t.trajectories else np.zeros((0, 5), np.float32)
        line = lp.row(0)
        return {"policy": self.policy, "action_repeat": self.action_repeat, "test_starts": len(failed),
                "test_return": float(self.returns.mean()), "test_return_sd": float(self.returns.std(ddof=1)) if len(failed) > 1 else 0.0,
                "test_failures": int(failed.sum()), "test_distance_m": float(t.distance_m.mean()),
                "distance_before_failure_m": float(t.distance_m[failed].mean()) if failed.any() else float("nan"),
                "start_line_lap": bool(lp.laps[0] >= 1), "lap_time_s": line["lap_time_s"],
                "lap_points_lapped": int((lp.laps[1:] >= 1).sum()), "lap_points": len(lp.laps) - 1,
                "paper_return_300": line["return_300"], "start_line_failure": line["failure"],
                "start_line_distance_m": line["distance_m"], "avg_speed_kmh": line["avg_speed_kmh"],
                "mean_abs_trackpos": float(np.mean(np.abs(traj[:, 3]))) if len(traj) else float("nan"),
                **zone_stats(traj),
                **{f"test_return_{z}": float(t.zone_returns[:, j].mean()) for j, z in enumerate(ZONE_NAMES)}}


def evaluate_policy(act: Act, track, name: str = "policy", *, action_repeat: int = 1, reward: str = "eq7",
                    starts: int = 32, seed: int = TEST_SEED, seconds: float = TEST_SECONDS,
                    lap_points: tuple[float, ...] = LAP_POINTS, image: bool = True, image_size=(64, 64),
                    expert_speed: float = 1.0, lap_seconds: float = LAP_SECONDS) -> Evaluation:
    """The evaluation protocol's drives of one policy (docs/learning.md, "Evaluation"): from
    `starts` test starts (`seed`), `seconds` each, recorded; and one lap from the start line
    and from `lap_points`, each allowed `lap_actions` with `lap_seconds`."""
    h = actions_in(seconds, action_repeat)
    track = track if isinstance(track, dirl.Track) else dirl.load_track(track)  # parsed once for both batches
    kw = dict(reward=reward, action_repeat=action_repeat, image=image, image_size=image_size, expert_speed=expert_speed)
    test = rollout(track, act, Starts.random(starts, seed), steps=h, laps=None, horizons=(h,), **kw)
    laps = rollout(track, act, Starts(True, points=tuple(lap_points)), steps=lap_actions(track, lap_seconds, action_repeat),
                   laps=1, horizons=(300,), record=False, **kw)
    return Evaluation(name, action_repeat, h, test, laps)


_PER_CAR = tuple(f.name for f in fields(Drives) if f.name not in ("failure", "returns", "trajectories"))


def evaluation_key(track, policy: str, action_repeat: int, weights: str, **kw) -> str:
    """The key `save_evaluation` keeps an evaluation under: the track, the policy's name, its
    action repeat, the digest of its weights and `evaluate_policy`'s settings `kw`."""
    import json

    return json.dumps({"track": str(track), "policy": policy, "action_repeat": action_repeat, "weights": weights, **kw},
                      sort_keys=True)


def save_evaluation(path, ev: Evaluation, key: str) -> None:
    """Saves `ev` to one .npz (`storage.save_dataset`: atomic, with a checksum, no pickle),
    with `key`, a string saying what it was driven with; `load_evaluation` returns it only for
    the same key."""
    from dirl.learn.storage import save_dataset

    arrays, meta = {}, {"key": key, "policy": ev.policy, "action_repeat": ev.action_repeat, "horizon": ev.horizon}
    for part in ("test", "laps"):
        d = getattr(ev, part)
        arrays |= {f"{part}.{f}": np.asarray(getattr(d, f)) for f in _PER_CAR}
        arrays |= {f"{part}.returns.{h}": np.asarray(r) for h, r in d.returns.items()}
        arrays[f"{part}.lengths"] = np.array([len(t) for t in d.trajectories], np.int64)
        arrays[f"{part}.trajectories"] = (np.concatenate(d.trajectories) if d.trajectories
                                          else np.zeros((0, 5), np.float32))
        meta[f"{part}.failure"], meta[f"{part}.horizons"] = list(d.failure), [int(h) for h in d.returns]
    save_dataset(path, arrays, meta)


def load_evaluation(path, key: str) -> Evaluation | None:
    """The evaluation `save_evaluation` wrote to `path` with `key`; None when there is none, it
    was saved with another key or the file is damaged (then it is driven again)."""
    from dirl.learn.storage import load_keyed

    if (found := load_keyed(path, key)) is None:
        return None
    arrays, meta = found
    parts = {}
    for part in ("test", "laps"):
        ends = np.cumsum(arrays[f"{part}.lengths"])
        parts[part] = Drives(**{f: arrays[f"{part}.{f}"] for f in _PER_CAR}, failure=list(meta[f"{part}.failure"]),
                             returns={h: arrays[f"{part}.returns.{h}"] for h in meta[f"{part}.horizons"]},
                             trajectories=np.split(arrays[f"{part}.trajectories"], ends[:-1]) if len(ends) else [])
    return Evaluation(meta["policy"], meta["action_repeat"], meta["horizon"], parts["test"], parts["laps"])


def headroom_captured(r_policy: float, r_il: float, r_reference: float) -> float:
    """(R_policy - R_IL) / (R_reference - R_IL): the share of the gap between the IL policy and
    the reference driver that the policy closes (NaN when the reference is not above IL)."""
    gap = r_reference - r_il
    return float((r_policy - r_il) / gap) if gap > 0 else float("nan")


def compare(evals: dict[str, Evaluation], baseline: str, reference: str | None = None) -> list[dict]:
    """Per policy: its paired difference to `baseline` over the test starts (mean, bootstrap
    95% CI) and, with `reference`, the headroom it captures."""
    base = evals[baseline]
    rows = []
    for name, ev in evals.items():
        row = ev.summary()
        if name != baseline:
            pd_ = paired_difference(ev.returns, base.returns)
            row |= {"vs": baseline, "paired_mean": pd_["mean"], "paired_ci95": pd_["ci95"]}
        if reference is not None and name not in (reference, baseline):
            row["headroom_captured"] = headroom_captured(float(ev.returns.mean()), float(base.returns.mean()),
                                                         float(evals[reference].returns.mean()))
        rows.append(row)
    return rows
