"""`python -m dirl.train`: the DIRL pipeline (or one of its baselines) as one command.

With no arguments: on the built-in default track, collect expert demonstrations, train the IL
network with DAgger, split it, fine-tune with DDPG (DIRL), evaluate, and write a report — in
`runs/<track>__<algo>__<seed>__<timestamp>/`:

    config.json          the resolved configuration
    il/                  dataset.npz (images, expert actions, metadata), il.pt, dagger.csv
    rl/                  episodes.csv, updates.csv, latest.pt + replay.bin (and the generation
                         before them: previous.pt + replay.previous.bin), best.pt, tests.csv
    tb/                  TensorBoard scalars
    eval.json, summary.json, report.md, *.png

`--resume RUN_DIR` continues a run from its last checkpoint (after a crash or Ctrl-C, which
writes a checkpoint and exits cleanly).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ALGOS = ("il", "dagger", "ddpg", "ddpg-features", "amddpg", "dirl")


@dataclass
class TrainConfig:
    algo: str = field(default="dirl", metadata={"help": "il (behavioural cloning), dagger, ddpg (from pixels), ddpg-features, amddpg, dirl"})
    track: str = field(default="dirl-speedway", metadata={"help": "built-in track name, installed TORCS track name, or a track XML path"})
    reward: str = field(default="eq7", metadata={"help": "eq6, eq6-limit50 or eq7"})
    seed: int = field(default=0, metadata={"help": "seed of everything (envs, networks, sampling)"})
    il_labels: int = field(default=3000, metadata={"help": "expert labels per IL round"})
    dagger_rounds: int = field(default=5, metadata={"help": "DAgger rounds after the demonstrations"})
    il_epochs: int = field(default=8, metadata={"help": "training epochs over the aggregate after each IL round"})
    il_max_updates: int = field(default=600, metadata={"help": "at most this many gradient steps per IL round (0: no cap)"})
    il_affordances: float = field(default=0.0, metadata={"help": "weight of the IL net's affordance loss: its features also learn "
                                                                 "the speed, trackPos, angle and distance to the next curve (0: off)"})
    il_slow_share: float = field(default=0.0, metadata={"help": "share of the curves the IL collecting cars drive to a slower speed "
                                                                "plan (curve speed 40-80 km/h), labels still the expert's (0: off)"})
    episodes: int = field(default=0, metadata={"help": "stop RL after this many training episodes (0: use --steps)"})
    steps: int = field(default=40_000, metadata={"help": "RL environment steps (summed over cars)"})
    num_envs: int = field(default=4, metadata={"help": "cars collecting RL experience in parallel"})
    device: str = field(default="auto", metadata={"help": "auto (CUDA if present), cpu, cuda, cuda:1, ..."})
    config: str = field(default="", metadata={"help": "YAML or TOML file with any of these options"})
    out: str = field(default="runs", metadata={"help": "folder for run folders"})
    resume: str = field(default="", metadata={"help": "a run folder to continue from its last checkpoint"})
    il_checkpoint: str = field(default="", metadata={"help": "reuse a trained IL stage (il.pt)"})
    eval_tracks: str = field(default="", metadata={"help": "comma-separated tracks to test on besides the training track"})
    eval_steps: int = field(default=6000, metadata={"help": "longest test episode (steps)"})
    eval_starts: int = field(default=32, metadata={"help": "the final evaluation also drives each policy from this many random "
                                                   "points of the track (the same for every run; 300 steps each) and "
                                                   "reports their mean return (0: none)"})
    eval_every: int = field(default=10_000, metadata={"help": "a greedy test drive every this many RL env steps, and one before learning (0: none)"})
    critic_warmup: int = field(default=4000, metadata={"help": "critic-only updates before the actor learns (0: none)"})
    encoder_lr: float = field(default=0.0, metadata={"help": "fine-tune the IL encoder at this rate (0: frozen)"})
    noise: float = field(default=-1.0, metadata={"help": "initial scale of the OU exploration noise (falls to a tenth over the run); "
                                                  "negative: 0.3 for dirl (it starts from a policy that drives), the literature's 1.0 "
                                                  "for actors from random initialisation (at 0.3 their brake, 0.5 at initialisation, "
                                                  "holds the car still)"})
    ou_mu: str = field(default="0,0.5,-0.1", metadata={"help": "means of the OU exploration noise of steer, throttle and brake "
                                                        "(comma-separated; the literature's, a push towards full throttle, by "
                                                        "default; 0,0,0 explores easing off and braking as much as accelerating)"})
    action_repeat: int = field(default=1, metadata={"help": "RL and every test drive: hold each action for this many 20 ms control "
                                                     "steps (frame skip; the rewards are summed); all step counts then count "
                                                     "actions. The IL stage's demonstrations stay at 20 ms"})
    ou_sigma: str = field(default="0.3,0.1,0.05", metadata={"help": "sigmas of the OU exploration noise of steer, throttle and brake "
                                                               "(the literature's by default; the stationary spread of each is "
                                                               "sigma / sqrt(2 theta), thetas 0.6, 1, 1)"})
    ou_theta: str = field(default="0.6,1,1", metadata={"help": "mean-reversion rates (1/s) of the OU exploration noise of steer, "
                                                        "throttle and brake (the literature's by default; each dimension's noise "
                                                        "stays correlated for about 1 / theta s)"})
    actor_lr: float = field(default=1e-4, metadata={"help": "actor learning rate"})
    reward_scale: float = field(default=1.0, metadata={"help": "the learner's rewards are the env's times this (logs keep the env's)"})
    tau: float = field(default=0.005, metadata={"help": "soft target update rate (DDPGConfig keeps the literature's 0.001)"})
    critic_sensors: bool = field(default=False, metadata={"help": "dirl, ddpg-features, amddpg: asymmetric actor-critic, the critic "
                                                          "also sees the true state (speed, angle, trackPos, d1, range finders); "
                                                          "the actor, and so the policy, still sees only the image"})
    actor_speed: bool = field(default=False, metadata={"help": "with --critic-sensors: the actor also reads the car's speed "
                                                        "(speedX, a speedometer); the policy then sees the image and the "
                                                        "speed (dirl: it starts as the IL actor, the speed's weights zero)"})
    twin_q: bool = field(default=False, metadata={"help": "TD3's clipped double Q (two critics, the smaller target)"})
    target_noise: float = field(default=0.0, metadata={"help": "TD3's target policy smoothing noise (0: off)"})
    pixel_encoder: str = field(default="shared", metadata={"help": "ddpg: shared (one encoder trained by the critic, DrQ-v2's form) or separate (actor and critic each their own)"})
    il_anchor: float = field(default=10.0, metadata={"help": "dirl: weight of the pull towards the IL actor (TD3+BC form; 0: plain DDPG)"})
    il_anchor_dims: str = field(default="1,1,1", metadata={"help": "dirl: relative weights of the IL pull on steer, throttle and brake "
                                                            "(e.g. 10,0.1,0.1 holds IL's steering and lets the reward reshape the speed)"})
    il_steering: bool = field(default=False, metadata={"help": "dirl: steer exactly as the IL policy and learn only throttle and brake"})
    il_steering_margin: float = field(default=0.0, metadata={"help": "with --il-steering: the learned steering may differ from IL's "
                                                                     "by at most this (0: exactly IL's)"})
    n_step: int = field(default=1, metadata={"help": "n-step targets: each stored transition sums n rewards and bootstraps with gamma^n (1: one-step)"})
    threaded: bool = field(default=True, metadata={"help": "collect and learn in parallel threads (False: reproducible)"})
    checkpoint_every_s: float = field(default=30.0, metadata={"help": "seconds between RL checkpoints"})
    quick: bool = field(default=False, metadata={"help": "the same code on tiny budgets (smoke tests)"})
    progress: bool = field(default=True, metadata={"help": "show a progress bar"})
    eval_il: bool = field(default=True, metadata={"help": "also test the IL policy (for IL-vs-RL comparisons)"})


QUICK = {"il_labels": 256, "dagger_rounds": 1, "il_epochs": 2, "steps": 600, "eval_steps": 300, "eval_every": 300, "eval_starts": 2,
         "critic_warmup": 100}


def parse_args(argv: list[str] | None = None) -> TrainConfig:
    p = argparse.ArgumentParser(prog="python -m dirl.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.type in ("bool", bool):
            p.add_argument(flag, action=argparse.BooleanOptionalAction, default=None, help=f.metadata["help"])
        else:
            typ = {"int": int, "float": float}.get(str(f.type), str)
            p.add_argument(flag, type=typ, default=None, help=f"{f.metadata['help']} (default: {f.default})")
    ns = vars(p.parse_args(argv))
    cfg = TrainConfig()
    if ns.get("config"):
        cfg = apply(cfg, load_config_file(ns["config"]))
    given = {k: v for k, v in ns.items() if v is not None}
    if given.get("resume"):
        saved = json.loads((Path(given["resume"]) / "config.json").read_text())
        # Runs from before the option had an encoder each; their checkpoints load only so.
        saved.setdefault("pixel_encoder", "separate")
        cfg = apply(cfg, saved)
    cfg = apply(cfg, given)
    if cfg.quick and not given.get("resume"):  # a resumed run's config.json is already resolved
        cfg = apply(cfg, {k: v for k, v in QUICK.items() if k not in given})
    validate(cfg)
    return cfg


def load_config_file(path: str) -> dict:
    text = Path(path).read_text()
    if path.endswith((".yaml", ".yml")):
        import yaml

        d = yaml.safe_load(text) or {}
    elif path.endswith(".toml"):
        d = tomllib.loads(text)
    else:
        raise SystemExit(f"--config {path}: expected a .yaml, .yml or .toml file")
    if not isinstance(d, dict):
        raise SystemExit(f"--config {path}: expected a mapping of options")
    return {k.replace("-", "_"): v for k, v in d.items()}


def apply(cfg: TrainConfig, d: dict) -> TrainConfig:
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(d) - names)
    if unknown:
        raise SystemExit(f"unknown option(s): {', '.join(unknown)}")
    return dataclasses.replace(cfg, **d)


def exploration_noise(cfg: TrainConfig) -> float:
    """The initial OU noise scale: `--noise`, or when negative 0.3 for dirl and 1.0 otherwise."""
    if cfg.noise >= 0:
        return cfg.noise
    return 0.3 if cfg.algo == "dirl" else 1.0


def validate(cfg: TrainConfig) -> None:
    import dirl

    if cfg.algo not in ALGOS:
        raise SystemExit(f"--algo must be one of {', '.join(ALGOS)}, got {cfg.algo!r}")
    if cfg.reward not in dirl.REWARDS:
        raise SystemExit(f"--reward must be one of {', '.join(dirl.REWARDS)}, got {cfg.reward!r}")
    for name in ("il_labels", "num_envs", "eval_steps"):
        if getattr(cfg, name) < 1:
            raise SystemExit(f"--{name.replace('_', '-')} must be at least 1")
    if cfg.eval_starts < 0:
        raise SystemExit(f"--eval-starts must be at least 0, got {cfg.eval_starts}")
    from dirl.ddpg import FROZEN_ENCODER_ALGOS, PIXEL_ENCODERS

    if cfg.pixel_encoder not in PIXEL_ENCODERS:
        raise SystemExit(f"--pixel-encoder must be one of {', '.join(PIXEL_ENCODERS)}, got {cfg.pixel_encoder!r}")
    if not 1 <= cfg.n_step <= 100:
        raise SystemExit(f"--n-step must be in 1..100, got {cfg.n_step}")
    if not 1 <= cfg.action_repeat <= 100:
        raise SystemExit(f"--action-repeat must be in 1..100, got {cfg.action_repeat}")
    if cfg.critic_sensors and (cfg.algo not in FROZEN_ENCODER_ALGOS or cfg.encoder_lr > 0):
        raise SystemExit("--critic-sensors needs a frozen encoder: --algo dirl (without --encoder-lr), ddpg-features or amddpg")
    if cfg.actor_speed and not cfg.critic_sensors:
        raise SystemExit("--actor-speed needs --critic-sensors")
    if cfg.il_steering and (cfg.algo != "dirl" or cfg.encoder_lr > 0):
        raise SystemExit("--il-steering needs --algo dirl without --encoder-lr")
    if not (math.isfinite(cfg.il_steering_margin) and 0 <= cfg.il_steering_margin < 2) or (cfg.il_steering_margin and not cfg.il_steering):
        raise SystemExit(f"--il-steering-margin must be in [0, 2) and needs --il-steering, got {cfg.il_steering_margin}")
    if cfg.steps < 1 and cfg.episodes < 1:
        raise SystemExit("--steps or --episodes must be at least 1")
    if not (math.isfinite(cfg.il_affordances) and cfg.il_affordances >= 0):
        raise SystemExit(f"--il-affordances must be a finite number >= 0, got {cfg.il_affordances}")
    if not (math.isfinite(cfg.il_slow_share) and 0 <= cfg.il_slow_share <= 1):
        raise SystemExit(f"--il-slow-share must be in [0, 1], got {cfg.il_slow_share}")
    ou_means(cfg)
    ou_sigmas(cfg)
    ou_thetas(cfg)
    anchor_dims(cfg)


def _three_floats(raw, option: str, low: float = -math.inf) -> tuple[float, float, float]:
    """An option of three finite floats >= `low` (steer, throttle, brake): comma-separated, or a
    list from a config file."""
    parts = raw if isinstance(raw, (list, tuple)) else str(raw).split(",")
    try:
        xs = tuple(float(x) for x in parts)
    except (TypeError, ValueError):
        xs = ()
    if len(xs) != 3 or not all(math.isfinite(x) and x >= low for x in xs):
        bound = "" if low == -math.inf else f" >= {low:g}"
        raise SystemExit(f"{option} must be three finite numbers{bound} (steer, throttle, brake), got {raw!r}")
    return xs


def anchor_dims(cfg: TrainConfig) -> tuple[float, float, float]:
    """`--il-anchor-dims` as three finite floats >= 0."""
    return _three_floats(cfg.il_anchor_dims, "--il-anchor-dims", low=0.0)


def ou_means(cfg: TrainConfig) -> tuple[float, float, float]:
    """`--ou-mu` as three finite floats."""
    return _three_floats(cfg.ou_mu, "--ou-mu")


def ou_sigmas(cfg: TrainConfig) -> tuple[float, float, float]:
    """`--ou-sigma` as three finite floats >= 0."""
    return _three_floats(cfg.ou_sigma, "--ou-sigma", low=0.0)


def ou_thetas(cfg: TrainConfig) -> tuple[float, float, float]:
    """`--ou-theta` as three finite floats > 0 (theta 0 would be a random walk)."""
    thetas = _three_floats(cfg.ou_theta, "--ou-theta", low=0.0)
    if min(thetas) <= 0:
        raise SystemExit(f"--ou-theta must be three numbers > 0, got {cfg.ou_theta!r}")
    return thetas


class Bar:
    """A progress bar (tqdm) with stage, steps, ETA, recent return and steps/s."""

    def __init__(self, enabled: bool):
        self.enabled = enabled and sys.stderr.isatty() or os.environ.get("DIRL_PROGRESS") == "1"
        self.bar = None
        self.stage = None

    def __call__(self, stage: str, s: dict) -> None:
        if stage == "test":
            self.log(f"[rl] test drive after {s['env_steps']} env steps ({s['episodes']} episodes): "
                     f"{s['distance_m']:.0f} m ({s['failure']}), laps {s['laps']}, "
                     f"return {s['return_300']:.0f} (300 steps) / {s.get('return_3000', float('nan')):.0f} (3000)")
            return
        if stage in ("round", "round_done"):
            if stage == "round_done":
                self.log(f"[il] round {s['round']}: {s['labels']} labels, loss {s['loss']:.4f}, "
                         f"drove {s['eval_distance_m']:.0f} m ({s['eval_failure']}), laps {s['eval_laps']}, "
                         f"mean |trackPos| {s['eval_mean_abs_trackpos']:.2f}")
            return
        if not self.enabled:
            return
        from tqdm import tqdm

        total = s.get("of")
        if self.stage != stage or self.bar is None:
            self.close()
            self.bar = tqdm(total=total, desc=stage, leave=False, dynamic_ncols=True)
            self.stage = stage
        if total is not None:
            self.bar.total = total
        done = s.get("env_steps", s.get("labels", s.get("epoch", s.get("steps", 0))))
        self.bar.n = done
        post = {}
        if "recent_return" in s and s["recent_return"] == s["recent_return"]:
            post["return"] = f"{s['recent_return']:.0f}"
        if "sps" in s:
            post["steps/s"] = f"{s['sps']:.0f}"
        if "loss" in s:
            post["loss"] = f"{s['loss']:.4f}"
        if "episodes" in s:
            post["episodes"] = s["episodes"]
        self.bar.set_postfix(post, refresh=False)
        self.bar.refresh()

    def log(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg)
        else:
            print(msg, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run_dir_for(cfg: TrainConfig) -> Path:
    if cfg.resume:
        return Path(cfg.resume)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    track = Path(cfg.track).stem if cfg.track.endswith(".xml") else cfg.track
    d = Path(cfg.out) / f"{track}__{cfg.algo}__{cfg.seed}__{stamp}"
    k = 1
    while d.exists():
        d = Path(f"{d}-{k}")
        k += 1
    return d


def il_stage(cfg: TrainConfig, run: Path, bar: Bar):
    from dirl.il import ILConfig, load_il_checkpoint, run_dagger
    from dirl.report import write_csv

    if cfg.il_checkpoint:
        net, ck = load_il_checkpoint(cfg.il_checkpoint)
        bar.log(f"[il] reusing {cfg.il_checkpoint}")
        if cfg.il_affordances and net.affordance is None:
            bar.log("[il] note: --il-affordances applies to an IL stage trained here; the reused one has no affordance head")
        if cfg.il_slow_share:
            bar.log("[il] note: --il-slow-share applies to an IL stage trained here, not to the reused one")
        return net, ck.get("rounds", [])
    if (run / "il" / "il.pt").is_file():
        net, ck = load_il_checkpoint(run / "il" / "il.pt")
        bar.log(f"[il] resuming with {run / 'il' / 'il.pt'}")
        return net, ck.get("rounds", [])
    rounds = 0 if cfg.algo == "il" else cfg.dagger_rounds
    il_cfg = ILConfig(track=cfg.track, seed=cfg.seed, labels=cfg.il_labels, dagger_rounds=rounds,
                      epochs=cfg.il_epochs, max_updates=cfg.il_max_updates, affordance_weight=cfg.il_affordances, slow_share=cfg.il_slow_share, device=cfg.device, eval_steps=cfg.eval_steps, reward=cfg.reward)
    res = run_dagger(il_cfg, run / "il", progress=bar)
    write_csv(run / "il" / "dagger.csv", res["rounds"])
    return res["net"], res["rounds"]


def ddpg_config(cfg: TrainConfig):
    """The RL stage's `DDPGConfig` for a run's options."""
    from dirl.ddpg import DDPGConfig

    noise = exploration_noise(cfg)
    dcfg = DDPGConfig(algo=cfg.algo, track=cfg.track, reward=cfg.reward, seed=cfg.seed, device=cfg.device,
                      num_envs=cfg.num_envs, total_steps=cfg.steps if cfg.steps > 0 else 10**12,
                      episodes=cfg.episodes, critic_warmup_steps=cfg.critic_warmup, encoder_lr=cfg.encoder_lr,
                      threaded=cfg.threaded, noise_decay_steps=max(1, cfg.steps),
                      noise_start=noise, noise_end=0.1 * noise, actor_lr=cfg.actor_lr, pixel_encoder=cfg.pixel_encoder,
                      eval_every_steps=cfg.eval_every, reward_scale=cfg.reward_scale, il_anchor=cfg.il_anchor,
                      tau=cfg.tau, twin_q=cfg.twin_q, target_noise=cfg.target_noise, ou_mu=ou_means(cfg), ou_sigma=ou_sigmas(cfg),
                      ou_theta=ou_thetas(cfg),
                      il_anchor_dims=anchor_dims(cfg), il_steering=cfg.il_steering, il_steering_margin=cfg.il_steering_margin, n_step=cfg.n_step,
                      action_repeat=cfg.action_repeat, critic_sensors=cfg.critic_sensors,
                      actor_speed=cfg.actor_speed)
    if cfg.quick:
        # Episodes of 100 steps, so that some finish (and the learning curve has points) in 600.
        dcfg = dataclasses.replace(dcfg, warmup_steps=100, buffer_size=5000, max_episode_steps=100)
    return dcfg


def load_run_learner(run: Path, checkpoint: Path | None = None):
    """A finished (or checkpointed) run's learner with the weights of `checkpoint` (default
    `<run>/rl/latest.pt`), its IL net and its options, on the CPU: for the analysis scripts."""
    import torch

    from dirl.ddpg import Learner
    from dirl.il import load_il_checkpoint
    from dirl.storage import load_checkpoint

    saved = json.loads((run / "config.json").read_text())
    saved.setdefault("pixel_encoder", "separate")  # as --resume: runs from before the option
    cfg = apply(TrainConfig(), saved)
    il_net, _ = load_il_checkpoint(cfg.il_checkpoint or run / "il" / "il.pt")
    learner = Learner(dataclasses.replace(ddpg_config(cfg), device="cpu"), il_net, torch.device("cpu"))
    learner.load_state_dict_all(load_checkpoint(checkpoint or run / "rl" / "latest.pt")["learner"])
    return learner, il_net, cfg


def dirl_run_from_command_line(description: str, steps_help: str):
    """The analysis scripts' command line: a dirl run folder, `--checkpoint` (default
    `<run>/rl/latest.pt`) and `--steps`. Returns (args, learner, IL net, the run's config)."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("run", type=Path)
    p.add_argument("--checkpoint", type=Path, default=None, help="default <run>/rl/latest.pt")
    p.add_argument("--steps", type=int, default=300, help=steps_help)
    args = p.parse_args()
    config = args.run / "config.json"
    if not config.is_file():
        raise SystemExit(f"{args.run}: no config.json; not a run folder of dirl.train")
    algo = json.loads(config.read_text()).get("algo")
    if algo != "dirl":
        raise SystemExit(f"{args.run}: algo {algo}; this reads dirl runs (their IL policy drives)")
    learner, il, cfg = load_run_learner(args.run, args.checkpoint)
    return args, learner, il, cfg


def rl_stage(cfg: TrainConfig, run: Path, il_net, bar: Bar):
    import dirl
    from dirl.ddpg import train_ddpg
    from dirl.report import write_csv
    from dirl.storage import load_generation, save_checkpoint, save_generation

    algo = cfg.algo
    dcfg = ddpg_config(cfg)
    rl = run / "rl"
    rl.mkdir(parents=True, exist_ok=True)
    resume = None
    found = load_generation(rl, bar.log)
    if found is not None:
        ck, replay_path = found
        resume = {"learner": ck["learner"], "env_steps": ck["env_steps"], "episodes": ck["episodes"],
                  "tests": ck.get("tests", []), "ring": dirl.ReplayRing.load(str(replay_path))}
        bar.log(f"[rl] resuming at {ck['env_steps']} env steps, {len(ck['episodes'])} episodes")
    tb = None
    try:
        from torch.utils.tensorboard import SummaryWriter

        tb = SummaryWriter(str(run / "tb"))
    except Exception as e:  # tensorboard missing: CSV logs only
        bar.log(f"[rl] no TensorBoard logs ({e})")
    state = {"last_ck": time.time(), "best": None, "stop": False, "col": None}
    holder: dict = {}

    def checkpoint():
        learner, col = holder.get("learner"), holder.get("collector")
        if learner is None:
            return
        with col.step_lock:
            state_d = {"learner": learner.state_dict_all(), "env_steps": col.steps, "tests": list(col.tests),
                       "episodes": list(col.episodes), "format": "dirl-rl-checkpoint-1", "algo": algo}
            save_generation(rl, state_d, col.ring.save)
        state["last_ck"] = time.time()

    def evaluate(learner):
        """A greedy test drive; the best one so far (laps, then the 3000-step return) is kept in
        best.pt. Runs in the learner's thread, so the weights are those being tested."""
        from dirl.il import evaluate_policy

        ev = evaluate_policy(learner.policy(), cfg.track, cfg.reward, cfg.eval_steps, cfg.seed, laps=1,
                             action_repeat=cfg.action_repeat)
        ev = {k: v for k, v in ev.items() if k != "trajectory"}
        col = holder["collector"]
        score = test_score(ev)
        if state["best"] is None or score > state["best"]:
            state["best"] = score
            save_checkpoint(rl / "best.pt", {"learner": learner.state_dict_all(), "env_steps": col.steps,
                                             "test": ev, "format": "dirl-rl-checkpoint-1", "algo": algo})
        return ev

    def on_update(n, row):
        if tb is not None:
            for k, v in row.items():
                if k not in ("update",):
                    tb.add_scalar(f"update/{k}", v, row["env_steps"])
        if time.time() - state["last_ck"] > cfg.checkpoint_every_s:
            checkpoint()

    def on_start(learner, collector):
        holder["learner"], holder["collector"] = learner, collector
        for t in collector.tests:  # resumed: best.pt holds the best of these
            score = test_score(t)
            state["best"] = score if state["best"] is None else max(state["best"], score)

    interrupted = {"flag": False}

    def stop_requested():
        return interrupted["flag"]

    old = signal.getsignal(signal.SIGINT)

    def on_sigint(signum, frame):
        interrupted["flag"] = True

    signal.signal(signal.SIGINT, on_sigint)
    try:
        res = train_ddpg(dcfg, il_net, progress=bar, on_update=on_update, should_stop=stop_requested,
                         resume=resume, on_start=on_start, evaluate=evaluate)
    finally:
        signal.signal(signal.SIGINT, old)
    checkpoint()
    bar.close()
    write_csv(rl / "episodes.csv", res["episodes"])
    write_csv(rl / "updates.csv", res["updates"])
    write_csv(rl / "tests.csv", res["evals"])
    if tb is not None:
        for e in res["episodes"]:
            tb.add_scalar("episode/return", e["return"], e["episode"])
            tb.add_scalar("episode/mean_speed_kmh", e["mean_speed_kmh"], e["episode"])
        tb.close()
    return res, interrupted["flag"]


#: Seed of the random start points of the final evaluation: the same points for every run.
EVAL_STARTS_SEED = 0


def evaluate_stage(cfg: TrainConfig, run: Path, policies: dict, bar: Bar) -> dict:
    """Each policy's test drive from the start line (`evaluate_policy`) and, with `eval_starts`,
    its mean 300-step return from that many random points (`dirl.yardstick.drive_from_starts`)
    as `return_300_starts` (a failed drive counts up to its failure; `fails_starts` of them)."""
    from dirl.il import evaluate_policy
    from dirl.yardstick import drive_from_starts, policy_driver

    tracks = [cfg.track] + [t for t in cfg.eval_tracks.split(",") if t.strip()]
    results = {}
    for t in tracks:
        for name, pol in policies.items():
            bar.log(f"[eval] {name} on {t}")
            ev = evaluate_policy(pol, t, cfg.reward, cfg.eval_steps, cfg.seed, laps=1, action_repeat=cfg.action_repeat)
            if cfg.eval_starts:
                starts = drive_from_starts(t, cfg.eval_starts, 300, policy_driver(pol),
                                           cfg.action_repeat, cfg.reward, EVAL_STARTS_SEED)
                ev |= {"return_300_starts": float(starts["return"].mean()), "fails_starts": int(starts["failed"].sum())}
            results[(t, name)] = ev
    return results


def best_learner(run: Path, final):
    """The learner of the best greedy test drive (rl/best.pt; model selection as SB3's
    EvalCallback): a copy of `final` with those weights; None without a best.pt."""
    import copy

    from dirl.storage import load_checkpoint

    path = run / "rl" / "best.pt"
    if not path.is_file():
        return None
    ck = load_checkpoint(path)
    learner = copy.deepcopy(final)
    learner.load_state_dict_all(ck["learner"])
    return learner


def test_score(test: dict) -> tuple[bool, float]:
    """How test drives rank for best.pt: a completed lap first, then the 3000-step return."""
    return (test["laps"] >= 1, test["return_3000"])


def first_lap_test(tests: list[dict]) -> dict | None:
    """The first greedy test drive that completed a lap (its training episodes and env steps)."""
    return next((t for t in tests if int(t["laps"]) >= 1), None)


def write_report(cfg: TrainConfig, run: Path, il_rounds, rl_res, evals, wall: dict) -> dict:
    import dirl
    from dirl.report import (
        plot_learning_curves,
        plot_return_300,
        plot_speed_map,
        plot_trajectories,
        save_json,
        table,
    )

    rows = []
    for (t, name), ev in evals.items():
        rows.append({"track": t, "policy": name, "training episodes": len(rl_res["episodes"]) if (rl_res and name != "il") else 0,
                     "test steps": ev["steps"], "total reward": ev["return"], "return (300 steps)": ev["return_300"],
                     "return (3000 steps)": ev["return_3000"],
                     "return (300 steps, random starts)": ev.get("return_300_starts", float("nan")),
                     "failures (random starts)": ev.get("fails_starts", 0),
                     "distance (m)": ev["distance_m"], "lap time (s)": ev["lap_time_s"],
                     "avg speed (km/h)": ev["avg_speed_kmh"], "mean abs(trackPos)": ev["mean_abs_trackpos"],
                     "km/h in curves": ev["speed_curves_kmh"], "km/h on straights": ev["speed_straights_kmh"],
                     "abs(trackPos) in curves": ev["abs_trackpos_curves"],
                     "track completed": "yes" if ev["laps"] >= 1 else f"no ({ev['failure']})"})
    plots = []
    if rl_res:
        plots.append(plot_learning_curves({cfg.algo: rl_res["episodes"]}, run / "learning_curve.png",
                                          f"{cfg.algo} on {cfg.track}, reward {cfg.reward}"))
    r300: dict = {}
    for (t, name), ev in evals.items():
        r300.setdefault(t, {})[name] = ev["return_300"]
    plots.append(plot_return_300(r300, run / "return_300.png"))
    track = dirl.load_track(cfg.track)
    trajs = {name: ev["trajectory"] for (t, name), ev in evals.items() if t == cfg.track}
    plots.append(plot_trajectories(track, trajs, run / "trajectories.png"))
    main = trajs.get(cfg.algo) if cfg.algo in trajs else next(iter(trajs.values()))
    plots.append(plot_speed_map(track, main, run / "speed_map.png"))
    summary = {"config": dataclasses.asdict(cfg), "evaluation": rows, "timing_s": wall,
               "il_rounds": il_rounds,
               "rl": None if not rl_res else {"env_steps": rl_res["env_steps"], "episodes": len(rl_res["episodes"]),
                                               "env_steps_per_s": rl_res["env_steps_per_s"], "wall_s": rl_res["wall_s"],
                                               "first_lap_test": first_lap_test(rl_res["evals"]), "tests": rl_res["evals"]}}
    save_json(run / "summary.json", summary)
    np.savez(run / "trajectories.npz", **{name: ev["trajectory"] for (t, name), ev in evals.items() if t == cfg.track})
    save_json(run / "eval.json", {f"{t}|{n}": {k: v for k, v in ev.items() if k != "trajectory"} for (t, n), ev in evals.items()})
    cols = ["track", "policy", "training episodes", "test steps", "total reward", "return (300 steps)",
            "return (3000 steps)", *(["return (300 steps, random starts)", "failures (random starts)"] if cfg.eval_starts else []),
            "distance (m)", "lap time (s)", "avg speed (km/h)", "mean abs(trackPos)",
            "km/h in curves", "km/h on straights", "abs(trackPos) in curves", "track completed"]
    md = [f"# {cfg.algo} on {cfg.track} (reward {cfg.reward}, seed {cfg.seed})", ""]
    if cfg.action_repeat > 1:
        md += [f"Action repeat {cfg.action_repeat}: a step is one action held for {cfg.action_repeat} x 20 ms; "
               "every step count and the 300- and 3000-step returns count actions.", ""]
    md += ["## Test episodes (the paper's Table 7)", "", table(rows, cols), ""]
    if cfg.eval_starts:
        md += [f"Random starts: the mean 300-step return of {cfg.eval_starts} drives from random points of the track "
               "(on the axis, at rest; the same points for every run), each counted up to its failure; every other "
               "figure is the one test drive from the start line.", ""]
    if il_rounds:
        md += ["## IL rounds (DAgger)", "", table(il_rounds, ["round", "beta", "labels", "loss", "eval_distance_m",
                                                               "eval_laps", "eval_lap_time_s", "eval_mean_abs_trackpos",
                                                               "eval_failure", "selected"]), "",
               "The IL policy used afterwards is the selected round's (furthest test drive).", ""]
    if rl_res:
        fl = first_lap_test(rl_res["evals"])
        md += [f"RL: {rl_res['env_steps']} env steps, {len(rl_res['episodes'])} episodes, "
               f"{rl_res['env_steps_per_s']:.0f} env steps/s including learning (test drives excluded, "
               f"{rl_res['eval_s']:.0f} s). First completed lap of a greedy test drive: "
               + (f"after {fl['episodes']} training episodes ({fl['env_steps']} env steps)." if fl else "none."), "",
               "## Greedy test drives during training", "",
               table(rl_res["evals"], ["env_steps", "episodes", "distance_m", "laps", "lap_time_s", "return_300",
                                       "return_3000", "avg_speed_kmh", "failure"]), ""]
    md += ["## Timing", "", table([{"stage": k, "seconds": v} for k, v in wall.items()], ["stage", "seconds"]), ""]
    md += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    (run / "report.md").write_text("\n".join(md) + "\n")
    return summary


def run(cfg: TrainConfig) -> dict:
    import torch

    torch.set_num_threads(max(1, os.cpu_count() or 1))
    bar = Bar(cfg.progress)
    run_dir = run_dir_for(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(dataclasses.replace(cfg, resume="")), indent=2))
    bar.log(f"[dirl] run folder {run_dir}")
    wall = {}
    t0 = time.perf_counter()
    il_net, il_rounds = None, []
    if cfg.algo != "ddpg":
        il_net, il_rounds = il_stage(cfg, run_dir, bar)
    wall["il"] = time.perf_counter() - t0
    rl_res = None
    policies = {}
    from dirl.il import net_policy
    from dirl.nets import pick_device

    device = pick_device(cfg.device)
    if il_net is not None and (cfg.eval_il or cfg.algo in ("il", "dagger")):
        policies["il"] = net_policy(il_net.to(device), device)
    if cfg.algo in ("ddpg", "ddpg-features", "amddpg", "dirl"):
        t1 = time.perf_counter()
        rl_res, interrupted = rl_stage(cfg, run_dir, il_net, bar)
        wall["rl"] = time.perf_counter() - t1
        if interrupted:
            bar.log(f"[dirl] interrupted: checkpoint written; continue with --resume {run_dir}")
            raise SystemExit(130)
        policies[cfg.algo] = rl_res["learner"].policy()
        best = best_learner(run_dir, rl_res["learner"])
        if best is not None:
            policies[f"{cfg.algo}-best"] = best.policy()
    t2 = time.perf_counter()
    evals = evaluate_stage(cfg, run_dir, policies, bar)
    wall["evaluation"] = time.perf_counter() - t2
    wall["total"] = time.perf_counter() - t0
    summary = write_report(cfg, run_dir, il_rounds, rl_res, evals, wall)
    bar.log(f"[dirl] report: {run_dir / 'report.md'}")
    for r in summary["evaluation"]:
        bar.log(f"  {r['policy']:>14} on {r['track']}: return {r['total reward']:.0f} "
                f"(300 steps: {r['return (300 steps)']:.0f}), {r['distance (m)']:.0f} m, "
                f"{r['avg speed (km/h)']:.0f} km/h, completed: {r['track completed']}")
    bar.log(f"  total time {wall['total']:.0f} s")
    summary["run_dir"] = str(run_dir)
    return summary


def main(argv: list[str] | None = None) -> None:
    from dirl.nets import flush_denormals

    flush_denormals()
    cfg = parse_args(argv)
    try:
        run(cfg)
    except KeyboardInterrupt:  # outside the RL stage, which checkpoints on Ctrl-C itself
        print("[dirl] interrupted", file=sys.stderr)
        raise SystemExit(130) from None


if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
