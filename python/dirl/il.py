"""Imitation learning from images: expert demonstrations, the nine-layer CNN trained with MSE,
DAgger, and the evaluation of a driving policy.

DAgger (Ross et al. 2011), as run here: round 0 lets the expert drive (beta = 1) and records
`labels` (image, expert action) pairs; each later round k lets the current network drive,
except that on each step each car executes the expert's action with probability
`beta_k = beta0 * beta_decay ** k`; the expert labels every state visited; the new pairs join
all earlier ones and the network is retrained on the aggregate (warm-started). Episodes start
at random points of the track, optionally perturbed (offset and angled), so the data covers
recoveries.

Affordances (`ILConfig.affordance_weight` > 0): the net's features also feed a linear head
trained to predict `AFFORDANCES` of the labelled state (the true speed, lateral position,
heading error and distance to the next curve, scaled), the "direct perception" of DeepDriving
(Chen et al. 2015) as an auxiliary task (Jaderberg et al. 2017). The loss is
mse(actions) + w mse(affordances): the features then hold what the expert's actions alone do
not need, which a later stage (DIRL on the frozen encoder) may. The policy is unchanged.

Slower curves (`ILConfig.slow_share` > 0): for that share of the curves each collecting car
meets (drawn per car as it leaves a curve, d1 rising above 10 m, and as an episode starts) the
executed throttle and brake follow `dirl.yardstick`'s speed plan to a curve speed drawn
uniformly from `slow_curve_speeds`, while the steering is executed as above and every label is
still the expert's. The expert demonstrates at one speed; an RL stage that keeps the IL
steering but slows for curves (eq7) drives it where it never saw the road at that speed. With
slower curves the aggregate also holds those states, labelled.
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

import dirl
from dirl.nets import ILNet, NetConfig, pick_device
from dirl.storage import load_checkpoint, load_dataset, save_checkpoint, save_dataset
from dirl.yardstick import eq7_driver_actions

Progress = Callable[[str, dict], None]


def _quiet(stage: str, stats: dict) -> None:
    pass


#: d1 (m) at or below which a car is in a curve, and above which it is on a straight: eq7's
#: d_curve and d_approach (the simulator's constants; curve_stats and the slower curves).
CURVE_D1 = dirl.REWARD_PARAMS["d_curve"]
STRAIGHT_D1 = dirl.REWARD_PARAMS["d_approach"]

#: What the affordance head predicts: sensor -> (cap, scale); target = clip(s, -cap, cap) * scale,
#: each of order 1 (d1 in [0, 2]; speed 1.5 at 150 km/h). d1 is capped at 100 m: eq7 treats every d1 beyond 50 m alike.
AFFORDANCES: dict[str, tuple[float, float]] = {
    "speedX": (300.0, 0.01), "trackPos": (2.0, 1.0), "angle": (math.pi, 1.0), "d1": (100.0, 0.02),
}


def affordance_targets(sensors: np.ndarray, names: list[str]) -> np.ndarray:
    """(M, len(AFFORDANCES)) float32 targets of the affordance head for sensor rows (M, S)."""
    cols = [np.clip(sensors[:, names.index(k)], -cap, cap) * scale for k, (cap, scale) in AFFORDANCES.items()]
    return np.nan_to_num(np.stack(cols, axis=1)).astype(np.float32)


@dataclass
class ILConfig:
    """Imitation learning settings (`dirl.train` has a flag for those a run usually changes)."""

    track: str = dirl.DEFAULT_TRACK
    seed: int = 0
    labels: int = 3000
    """(image, action) pairs collected per round; round 0 is the expert's demonstrations."""
    dagger_rounds: int = 5
    """DAgger rounds after round 0 (0 = plain behavioural cloning)."""
    beta0: float = 0.5
    """Probability that the expert's action is executed in round 1."""
    beta_decay: float = 0.5
    """beta_k = beta0 * beta_decay ** (k - 1) for rounds k >= 1; round 0 has beta = 1."""
    num_envs: int = 4
    """Cars collecting in parallel (few cars, so each drives long stretches at speed)."""
    random_start: bool = True
    perturb: float = 0.3
    """Random start perturbation in [0, 1] (offset and heading error)."""
    epochs: int = 8
    """Passes over the aggregated data after each round, up to `max_updates`."""
    max_updates: int = 600
    """At most this many gradient steps per round (0: no cap). The aggregate grows by `labels`
    a round and the net is warm-started, so without a cap round k would cost k + 1 times round
    0's training (18,000 labels x 8 epochs by round 5); with it each round costs about the same."""
    batch_size: int = 64
    lr: float = 1e-3
    device: str = "auto"
    image_size: tuple[int, int] = (64, 64)
    eval_steps: int = 6000
    """Longest evaluation drive (control steps of 20 ms)."""
    reward: str = "eq7"
    """Reward reported by the evaluation (return over the first 300 steps)."""
    expert_speed: float = 0.7
    """The demonstrator drives at this fraction of the expert's full speed (more margin for a
    learner that imitates it imperfectly; 0.85 gave no completed lap, 0.7 did)."""
    affordance_weight: float = 0.0
    """Weight w of the affordance loss (0: no affordance head); see the module's doc."""
    slow_share: float = 0.0
    """Share of the curves the collecting cars drive slower than the expert (0: none, the
    paper's IL); see the module's doc."""
    slow_curve_speeds: tuple[float, float] = (40.0, 80.0)
    """The curve speeds (km/h) such a curve's speed plan is drawn from, uniformly."""
    keep_best: bool = True
    """Return the round whose test drive went furthest (laps first, then distance) rather than
    the last round: DAgger's rounds do not improve monotonically."""
    net: NetConfig = field(default_factory=NetConfig)


def beta_for_round(cfg: ILConfig, k: int) -> float:
    return 1.0 if k == 0 else cfg.beta0 * cfg.beta_decay ** (k - 1)


def make_collect_env(cfg: ILConfig, seed: int) -> dirl.VecEnv:
    return dirl.VecEnv(
        cfg.track, num_envs=cfg.num_envs, seed=seed, reward=cfg.reward, max_steps=3000,
        random_start=cfg.random_start, perturb=cfg.perturb, image=True, image_size=cfg.image_size,
        expert_speed=cfg.expert_speed,
    )


@torch.no_grad()
def policy_actions(net: ILNet, images: np.ndarray, device: torch.device) -> np.ndarray:
    x = torch.from_numpy(images).to(device)
    return net(x).cpu().numpy().astype(np.float32)


def collect(env: dirl.VecEnv, labels: int, beta: float, net: ILNet | None, device: torch.device,
            rng: np.random.Generator, progress: Progress = _quiet, slow_share: float = 0.0,
            slow_curve_speeds: tuple[float, float] = (40.0, 80.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """Drives `env` with the beta-mixture of expert and `net` until `labels` states are
    labelled by the expert; `slow_share` of the curves (per car) at a slower speed plan (see
    the module's doc). Returns (images uint8 (M, 3, H, W), expert actions (M, 3), affordance
    targets (M, len(AFFORDANCES)), stats)."""
    n = env.num_envs
    steps = math.ceil(labels / n)
    obs, _ = env.observe()
    images, actions, affordances = [], [], []
    expert_steps = slow_steps = 0
    failures = 0
    # Each car's planned speed for the coming curve; NaN: its speed is left alone.
    plan_speed = np.full(n, np.nan)
    i_d1 = env.sensor_names.index("d1")
    in_curve = obs["sensors"][:, i_d1] <= CURVE_D1

    def draw_plans(cars: np.ndarray) -> None:
        if slow_share > 0:  # no draws otherwise: the random stream stays the one without the option
            slow = rng.random(len(cars)) < slow_share
            plan_speed[cars] = np.where(slow, rng.uniform(*slow_curve_speeds, len(cars)), np.nan)

    draw_plans(np.arange(n))
    t0 = time.perf_counter()
    for i in range(steps):
        label = env.expert_actions()
        images.append(obs["image"])
        actions.append(label)
        affordances.append(affordance_targets(obs["sensors"], env.sensor_names))
        if net is None or beta >= 1.0:
            executed = label.copy()
            expert_steps += n
        else:
            learner = policy_actions(net, obs["image"], device)
            use_expert = rng.random(n) < beta
            expert_steps += int(use_expert.sum())
            executed = np.where(use_expert[:, None], label, learner).astype(np.float32)
        slowed = ~np.isnan(plan_speed)
        if slowed.any():
            planned = eq7_driver_actions(env, obs["sensors"], np.where(slowed, plan_speed, 0.0))
            executed[slowed, 1:] = planned[slowed, 1:]
            slow_steps += int(slowed.sum())
        obs, _, term, trunc, _ = env.step(executed)
        failures += int(term.sum())
        was_in_curve, in_curve = in_curve, obs["sensors"][:, i_d1] <= CURVE_D1
        draw_plans(np.flatnonzero(term | trunc | (was_in_curve & ~in_curve)))
        if i % 20 == 0:
            progress("collect", {"labels": (i + 1) * n, "of": steps * n})
    imgs = np.concatenate(images)[:labels]
    acts = np.concatenate(actions)[:labels]
    affs = np.concatenate(affordances)[:labels]
    stats = {"labels": len(acts), "expert_share": expert_steps / (steps * n), "slow_share": slow_steps / (steps * n),
             "failures": failures, "collect_s": time.perf_counter() - t0}
    return imgs, acts, affs, stats


def train(net: ILNet, images: np.ndarray, actions: np.ndarray, cfg: ILConfig, device: torch.device,
          rng: np.random.Generator, progress: Progress = _quiet,
          affordances: np.ndarray | None = None) -> list[float]:
    """Fits `net` to (images, actions) with MSE for `cfg.epochs` epochs or `cfg.max_updates`
    gradient steps, whichever comes first; returns the epochs' mean losses (of the actions).
    With an affordance head and `cfg.affordance_weight` > 0 the loss adds w times the MSE of
    the head's prediction of `affordances` (M, len(AFFORDANCES))."""
    use_aff = net.affordance is not None and cfg.affordance_weight > 0
    if use_aff and (affordances is None or affordances.shape != (len(images), net.affordance.out_features)):
        raise ValueError(f"affordance targets must be ({len(images)}, {net.affordance.out_features}), "
                         f"got {None if affordances is None else affordances.shape}")
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr)
    loss_fn = nn.MSELoss()
    x_all = torch.from_numpy(images)
    y_all = torch.from_numpy(actions)
    aff_all = torch.from_numpy(affordances) if use_aff else None
    losses = []
    m = len(images)
    updates = 0
    for epoch in range(cfg.epochs):
        if cfg.max_updates and updates >= cfg.max_updates:
            break
        perm = rng.permutation(m)
        total = 0.0
        seen = 0
        for j in range(0, m, cfg.batch_size):
            if cfg.max_updates and updates >= cfg.max_updates:
                break
            updates += 1
            idx = torch.from_numpy(perm[j:j + cfg.batch_size])
            x = x_all[idx].to(device)
            y = y_all[idx].to(device)
            feats = net.perception(x)
            loss = loss_fn(net.action(feats), y)
            full_loss = loss
            if use_aff:
                full_loss = loss + cfg.affordance_weight * loss_fn(net.affordance(feats), aff_all[idx].to(device))
            opt.zero_grad(set_to_none=True)
            full_loss.backward()
            opt.step()
            total += loss.item() * len(idx)
            seen += len(idx)
        losses.append(total / max(1, seen))
        progress("train", {"epoch": epoch + 1, "of": cfg.epochs, "loss": losses[-1]})
    net.eval()
    return losses


LONG_HORIZON = 3000
"""Steps (60 s) of the fixed-horizon return: 300 steps (6 s) from a standing start are mostly
full-throttle acceleration, which any policy that presses the throttle gets (see
docs/learning.md); 60 s include the curves."""


#: eq7's zones, in the order `eq7_zones` returns them.
ZONE_NAMES = ("straight", "approach", "curve")


def eq7_zones(d1: np.ndarray) -> dict[str, np.ndarray]:
    """Masks of eq7's zones for distances `d1` (m) to the next curve: straight (d1 > 50 m),
    approach (10 < d1 <= 50 m) and curve (d1 <= 10 m), the simulator's d_approach and d_curve."""
    return {"straight": d1 > STRAIGHT_D1, "approach": (d1 > CURVE_D1) & (d1 <= STRAIGHT_D1), "curve": d1 <= CURVE_D1}


def curve_stats(traj: np.ndarray) -> dict:
    """Mean speed (km/h) in curves (d1 <= 10 m) and on straights (d1 > 50 m) and mean |trackPos|
    in curves, from a trajectory of (x, y, speed km/h, trackPos, d1) rows."""
    if len(traj) == 0:
        return {"speed_curves_kmh": float("nan"), "speed_straights_kmh": float("nan"),
                "abs_trackpos_curves": float("nan")}
    v, pos, d1 = traj[:, 2], np.abs(traj[:, 3]), traj[:, 4]
    zones = eq7_zones(d1)
    curve, straight = zones["curve"], zones["straight"]
    mean = lambda x, m: float(x[m].mean()) if m.any() else float("nan")  # noqa: E731
    return {"speed_curves_kmh": mean(v, curve), "speed_straights_kmh": mean(v, straight),
            "abs_trackpos_curves": mean(pos, curve)}


def evaluate_policy(act: Callable[[dict], np.ndarray], track: str | dirl.Track, reward: str = "eq7",
                    max_steps: int = 6000, seed: int = 0, image_size=(64, 64), laps: int = 1,
                    horizon: int = LONG_HORIZON, progress: Progress = _quiet, action_repeat: int = 1) -> dict:
    """Drives one car from the start line with `act(obs) -> (1, 3) actions` until it fails,
    reaches `max_steps`, or has completed `laps` laps and driven `horizon` steps. Returns
    distance before failure (m), laps, lap time (s), average speed (km/h), the return over the
    first 300 and the first `horizon` steps, mean |trackPos|, speeds in curves and on straights,
    the failure reason and the trajectory (x, y, speed km/h, trackPos, d1) every step.
    A step is one action, held for `action_repeat` control steps of 20 ms (its reward is their
    sum), so every step count here counts actions."""
    env = dirl.VecEnv(track, num_envs=1, seed=seed, reward=reward, max_steps=(max_steps + 1) * action_repeat,
                      image=True, image_size=image_size, action_repeat=action_repeat)
    obs, _ = env.reset(seed=seed)
    names = env.sensor_names
    i_pos, i_v, i_d1 = names.index("trackPos"), names.index("speedX"), names.index("d1")
    traj = []
    ret300 = 0.0
    ret_long = 0.0
    total_return = 0.0
    failure = "none"
    info = None
    lap_time = 0.0
    steps = 0
    for steps in range(1, max_steps + 1):
        a = act(obs)
        obs, r, term, trunc, info = env.step(a)
        s = obs["sensors"][0]
        x, y = env.car_poses()[0, :2]
        traj.append((x, y, s[i_v], s[i_pos], s[i_d1]))
        total_return += float(r[0])
        if steps <= 300:
            ret300 += float(r[0])
        if steps <= horizon:
            ret_long += float(r[0])
        if info["lap"][0] >= 1 and lap_time == 0.0:
            lap_time = float(info["lap_time"][0])
        if term[0]:
            failure = next(k for k in ("crashed", "off_track", "stalled", "backwards") if info[k][0])
            break
        if info["lap"][0] >= laps and steps >= horizon:
            break
        if steps % 200 == 0:
            progress("evaluate", {"steps": steps, "dist": float(info["dist_raced"][0])})
    traj = np.array(traj, dtype=np.float32)
    dist = float(info["dist_raced"][0]) if info is not None else 0.0
    return {
        "distance_m": dist,
        "laps": int(info["lap"][0]) if info is not None else 0,
        "lap_time_s": lap_time,
        "avg_speed_kmh": dist / (int(info["steps"][0]) * 0.02) * 3.6 if steps else 0.0,
        "return_300": ret300,
        f"return_{horizon}": ret_long,
        "return": total_return,
        "steps": steps,
        "mean_abs_trackpos": float(np.mean(np.abs(traj[:, 3]))) if len(traj) else 0.0,
        "failure": failure,
        **curve_stats(traj),
        "trajectory": traj,
    }


def net_policy(net: ILNet, device: torch.device) -> Callable[[dict], np.ndarray]:
    net.eval()
    return lambda obs: policy_actions(net, obs["image"], device)


def run_dagger(cfg: ILConfig, out_dir: Path | None = None, progress: Progress = _quiet) -> dict:
    """Round 0 (expert demonstrations, behavioural cloning) then `dagger_rounds` DAgger rounds.
    Returns the trained net, the aggregated dataset and a log row per round."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    device = pick_device(cfg.device)
    net_cfg = dataclasses.replace(cfg.net, affordances=len(AFFORDANCES) if cfg.affordance_weight > 0 else 0)
    net = ILNet(net_cfg).to(device)
    env = make_collect_env(cfg, cfg.seed)
    env.reset(seed=cfg.seed)
    images = np.zeros((0, 3, *cfg.image_size), np.uint8)
    actions = np.zeros((0, 3), np.float32)
    affordances = np.zeros((0, len(AFFORDANCES)), np.float32)
    rounds = []
    best = (-1, -1.0, 0)  # (laps, distance, round)
    best_state = None
    for k in range(cfg.dagger_rounds + 1):
        beta = beta_for_round(cfg, k)
        progress("round", {"round": k, "beta": beta})
        imgs, acts, affs, cstats = collect(env, cfg.labels, beta, None if k == 0 else net, device, rng, progress,
                                           cfg.slow_share, cfg.slow_curve_speeds)
        images = np.concatenate([images, imgs])
        actions = np.concatenate([actions, acts])
        affordances = np.concatenate([affordances, affs])
        t0 = time.perf_counter()
        losses = train(net, images, actions, cfg, device, rng, progress, affordances)
        train_s = time.perf_counter() - t0
        ev = evaluate_policy(net_policy(net, device), cfg.track, cfg.reward, cfg.eval_steps, cfg.seed,
                             cfg.image_size, horizon=0, progress=progress)
        cstats["new_labels"] = cstats.pop("labels")
        row = {"round": k, "beta": beta, "labels": len(actions), **cstats, "train_s": train_s,
               "loss": losses[-1], **{f"eval_{k2}": v for k2, v in ev.items() if k2 != "trajectory"}}
        rounds.append(row)
        progress("round_done", row)
        score = (ev["laps"], ev["distance_m"], k)
        if best_state is None or score[:2] > best[:2]:
            best = score
            best_state = {n: v.detach().clone() for n, v in net.state_dict().items()}
    if cfg.keep_best and best_state is not None:
        net.load_state_dict(best_state)
    for r in rounds:
        r["selected"] = r["round"] == (best[2] if cfg.keep_best else cfg.dagger_rounds)
    result = {"net": net, "images": images, "actions": actions, "affordances": affordances, "rounds": rounds,
              "device": str(device),
              "selected_round": best[2] if cfg.keep_best else cfg.dagger_rounds}
    if out_dir is not None:
        save_il(out_dir, cfg, net, images, actions, rounds, affordances)
    return result


def save_il(out_dir: Path, cfg: ILConfig, net: ILNet, images: np.ndarray, actions: np.ndarray,
            rounds: list[dict], affordances: np.ndarray | None = None) -> None:
    out_dir = Path(out_dir)
    meta = {"track": cfg.track, "seed": cfg.seed, "count": int(len(actions)),
            "image_size": list(cfg.image_size), "format": "dirl-il-dataset-1",
            "arrays": {"images": "uint8 (M, 3, H, W)", "actions": "float32 (M, 3) steer, throttle, brake"}}
    arrays = {"images": images, "actions": actions}
    if affordances is not None:
        arrays["affordances"] = affordances
        meta["arrays"]["affordances"] = "float32 (M, A) " + ", ".join(
            f"clip({k}, +-{cap:g}) x {scale:g}" for k, (cap, scale) in AFFORDANCES.items())
    save_dataset(out_dir / "dataset.npz", arrays, meta)
    save_il_checkpoint(out_dir / "il.pt", net, cfg, rounds)


def save_il_checkpoint(path: Path, net: ILNet, cfg: ILConfig, rounds: list[dict]) -> None:
    """Both parts of the IL net (and its affordance head, if any) and their configuration (the
    DDPG stage loads them)."""
    clean_rounds = [{k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in r.items()} for r in rounds]
    cfg_d = asdict(cfg)
    cfg_d["net"] = net.cfg.to_dict()
    cfg_d["image_size"] = list(cfg.image_size)
    ck = {
        "format": "dirl-il-checkpoint-1",
        "net_config": net.cfg.to_dict(),
        "perception": net.perception.state_dict(),
        "action": net.action.state_dict(),
        "il_config": cfg_d,
        "rounds": clean_rounds,
    }
    if net.affordance is not None:
        ck["affordance"] = net.affordance.state_dict()
    save_checkpoint(path, ck)


def load_il_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[ILNet, dict]:
    """Returns the IL net (perception + action parts) and the checkpoint's other contents."""
    ck = load_checkpoint(path, map_location=device)
    if ck.get("format") != "dirl-il-checkpoint-1":
        raise ValueError(f"{path}: not a dirl IL checkpoint (format {ck.get('format')!r})")
    net = ILNet(NetConfig.from_dict(ck["net_config"]))
    net.perception.load_state_dict(ck["perception"])
    net.action.load_state_dict(ck["action"])
    if net.affordance is not None:
        if "affordance" not in ck:
            raise ValueError(f"{path}: its net_config has an affordance head but the checkpoint holds no weights for it")
        net.affordance.load_state_dict(ck["affordance"])
    return net.to(device).eval(), ck


def load_il_dataset(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict]:
    arrays, meta = load_dataset(path)
    return arrays["images"], arrays["actions"], meta
