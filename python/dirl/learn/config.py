"""Every option of a dirl training run, in one tree: `TrainConfig(run, il, rl, eval)`.

Each field below holds its name, default, help (its docstring) and check (`__post_init__`).
Nothing else restates them: the command line of `python -m dirl.train` is generated from the
tree by tyro (`--rl.batch-size 256`), TOML and YAML files use the same keys in the same
sections (`[rl] batch_size = 256`), and a run folder's `config.toml` is the tree as the run
used it, from which `--resume` rebuilds the run.

    cfg = TrainConfig()                                  # the defaults: DIRL on dirl-speedway
    cfg = load_file("my.toml")                           # a file over the defaults
    cfg = replace(cfg, rl=replace(cfg.rl, steps=40_000))
    save_file(cfg, "run/config.toml"); assert load_file("run/config.toml") == cfg
"""
from __future__ import annotations

import math
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Literal

import dirl
from dirl.learn.evaluate import LAP_SECONDS, TEST_SECONDS
from dirl.learn.rl.noise import CONTROL_DT

Algo = Literal["il", "dagger", "ddpg", "ddpg-features", "amddpg", "dirl"]
RL_ALGOS = ("ddpg", "ddpg-features", "amddpg", "dirl")
#: The algorithms on the frozen IL encoder: the ring stores its features, not images.
FROZEN_ENCODER_ALGOS = ("dirl", "ddpg-features", "amddpg")
Reward = Literal["eq6", "eq6-limit50", "eq7"]
Triple = tuple[float, float, float]


def _check(ok: bool, option: str, msg: str) -> None:
    if not ok:
        raise ValueError(f"{option}: {msg}")


def _finite(*xs: float) -> bool:
    return all(isinstance(x, (int, float)) and math.isfinite(x) for x in xs)


@dataclass(frozen=True)
class RunConfig:
    """What is trained where, and how the run is carried out."""

    algo: Algo = "dirl"
    """il (behavioural cloning), dagger, ddpg (from pixels), ddpg-features, amddpg or dirl."""
    track: str = "dirl-speedway"
    """A built-in track name, an installed TORCS track name or a track XML path."""
    tracks: tuple[str, ...] = ()
    """More training tracks beside run.track: IL and RL then drive all of them in one
    multi-track batch (car i on track i mod the number of tracks), each labelled by the expert
    on its own track."""
    reward: Reward = "eq7"
    """The paper's reward: eq6, eq6-limit50 or eq7."""
    seed: int = 0
    """Seed of everything: envs, networks, sampling."""
    device: str = "auto"
    """auto (CUDA when present), cpu, cuda, cuda:1, ..."""
    image_size: tuple[int, int] = (64, 64)
    """Camera image (height, width) of every stage."""
    out: str = "runs"
    """Folder for run folders."""
    il_checkpoint: str = ""
    """Reuse a trained IL stage (an il.pt) instead of training one."""
    threaded: bool = True
    """Collect and learn in parallel threads; False alternates in one thread (reproducible)."""
    checkpoint_every_s: float = 30.0
    """Seconds between RL checkpoints."""
    progress: bool = True
    """Show a progress bar."""

    def __post_init__(self):
        _check(self.reward in typing.get_args(Reward), "run.reward", f"one of {typing.get_args(Reward)}, got {self.reward!r}")
        _check(self.algo in typing.get_args(Algo), "run.algo", f"one of {typing.get_args(Algo)}, got {self.algo!r}")
        _check(len(self.image_size) == 2 and min(self.image_size) >= 32, "run.image_size", f"two sizes >= 32, got {self.image_size}")
        _check(_finite(self.checkpoint_every_s) and self.checkpoint_every_s > 0, "run.checkpoint_every_s", "must be > 0")


@dataclass(frozen=True)
class ILConfig:
    """Imitation learning: expert demonstrations, then DAgger rounds (docs/learning.md)."""

    labels: int = 3000
    """Expert labels collected per round; round 0 is the expert's demonstrations."""
    dagger_rounds: int = 5
    """DAgger rounds after round 0 (algo il: none, plain behavioural cloning)."""
    beta0: float = 0.5
    """Probability that a car executes the expert's action in round 1."""
    beta_decay: float = 0.5
    """beta_k = beta0 * beta_decay ** (k - 1) in round k >= 1; round 0 has beta 1."""
    num_envs: int = 4
    """Cars collecting in parallel (few, so that each drives long stretches at speed)."""
    perturb: float = 0.3
    """Random-start perturbation in [0, 1] (lateral offset and heading error)."""
    expert_speed: float = 0.7
    """The demonstrator drives at this fraction of the expert's full speed."""
    epochs: int = 8
    """Passes over the aggregate after each round, up to max_updates."""
    max_updates: int = 600
    """At most this many gradient steps per round (0: no cap), so every round costs about the same."""
    batch_size: int = 64
    lr: float = 1e-3
    """Adam's learning rate."""
    visual_randomization: float = 0.0
    """Strength in [0, 1] of the collecting cars' visual domain randomisation: colours,
    brightness, sky, light and camera jitter drawn per car and episode (docs/rendering.md; 0: off)."""
    affordances: float = 1.0
    """Weight of an affordance loss: the features also learn the speed, trackPos, angle and
    distance to the next curve, which the RL actor reading them then knows (0: off)."""

    def __post_init__(self):
        for name in ("labels", "num_envs", "epochs", "batch_size"):
            _check(getattr(self, name) >= 1, f"il.{name}", "must be at least 1")
        _check(self.dagger_rounds >= 0 and self.max_updates >= 0, "il.dagger_rounds/max_updates", "must be >= 0")
        _check(_finite(self.beta0, self.beta_decay) and 0 <= self.beta0 <= 1 and 0 <= self.beta_decay <= 1,
               "il.beta0/beta_decay", "must be in [0, 1]")
        _check(_finite(self.perturb) and 0 <= self.perturb <= 1, "il.perturb", "must be in [0, 1]")
        _check(_finite(self.expert_speed) and 0 < self.expert_speed <= 1, "il.expert_speed", "must be in (0, 1]")
        _check(_finite(self.lr) and self.lr > 0, "il.lr", "must be > 0")
        _check(_finite(self.visual_randomization) and 0 <= self.visual_randomization <= 1, "il.visual_randomization",
               f"must be in [0, 1], got {self.visual_randomization}")
        _check(_finite(self.affordances) and self.affordances >= 0, "il.affordances", f"must be a finite number >= 0, got {self.affordances}")


@dataclass(frozen=True)
class RLConfig:
    """The RL stage: DDPG, DIRL or AMDDPG from images (docs/learning.md has the formulas)."""

    steps: int = 160_000
    """Environment steps (actions), summed over cars."""
    episodes: int = 0
    """Also stop after this many finished training episodes (0: no limit)."""
    num_envs: int = 32
    """Cars collecting experience in parallel."""
    batch_size: int = 512
    """Transitions per gradient update."""
    updates_per_step: float = 0.25
    """Gradient updates per environment step: the replay ratio (samples per env step) is
    batch_size x this, 128 by default (docs/benchmarks.md has the measurements)."""
    buffer_size: int = 100_000
    """Transitions the replay ring holds."""
    warmup_steps: int = 500
    """Environment steps collected before the first update."""
    critic_warmup: int = 4000
    """Environment steps after warmup_steps in which only the critic learns (0: none)."""
    gamma: float = 0.97
    """Discount per action: a horizon of about 1 / (1 - gamma) actions, 33 (1.3 s at k = 2)."""
    tau: float = 0.08
    """Soft target update rate, per update. With updates_per_step u the targets follow the
    online nets over about 1 / (tau u) env steps: 50 by default."""
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    encoder_lr: float = 0.0
    """dirl: fine-tune the IL encoder at this rate (0: frozen; the ring then stores features)."""
    noise: float = 1.0
    """Initial scale of the OU exploration noise, falling linearly to a tenth over the run (the
    same for every algorithm)."""
    ou_theta: Triple = (0.6, 1.0, 1.0)
    """Mean-reversion rates (1/s) of the OU noise of steer, throttle and brake."""
    ou_mu: Triple = (0.0, 0.0, 0.0)
    """Means of the OU noise of steer, throttle and brake (0: easing off and braking are
    explored as much as accelerating)."""
    ou_sigma: Triple = (0.1, 0.3, 0.3)
    """Sigmas of the OU noise of steer, throttle and brake (stationary spread sigma / sqrt(2 theta)):
    the speed is explored more than the steering."""
    reward_scale: float = 1.0
    """The learner's rewards are the env's times this (every log keeps the env's)."""
    n_step: int = 3
    """Rewards summed into one stored transition, which bootstraps with gamma ** n (1: one-step)."""
    action_repeat: int = 2
    """Each action is held for this many 20 ms control steps (rewards summed); every RL and
    test-drive step count then counts actions. The IL stage stays at 20 ms."""
    critic_sensors: bool = True
    """Asymmetric actor-critic: the critic also sees the true state; the actor, and so the
    policy, sees only the image. Only where the ring stores the frozen encoder's features
    (dirl with rl.encoder_lr 0, ddpg-features, amddpg); DDPG from pixels and a fine-tuned
    encoder ignore it (`TrainConfig.critic_sees_sensors`)."""
    critic_hidden: int = 256
    """Units of each of the critic's two hidden layers."""
    il_anchor: float = 1.0
    """dirl: weight of the pull of the actor towards the IL actor, TD3+BC's form (0: plain DDPG)."""
    il_anchor_dims: Triple = (1.0, 0.1, 0.1)
    """dirl: relative weights of that pull on steer, throttle and brake (the steering held
    10x harder than the speed, which is free to change)."""
    pixel_encoder: Literal["shared", "separate"] = "shared"
    """ddpg: one encoder trained by the critic, read by the actor (DrQ-v2), or one each."""
    amddpg_k: int = 3
    """amddpg: sub-policies, trained as one batched computation."""
    max_episode_steps: int = 300
    """Training episodes are truncated after this many actions (12 s at k = 2: with 32 cars and
    160,000 env steps each car starts about sixteen times, from rest, as every test drive does)."""
    random_start: bool = True
    """Training episodes start at random points of the track."""

    def __post_init__(self):
        for name in ("num_envs", "batch_size", "buffer_size", "critic_hidden", "amddpg_k", "max_episode_steps"):
            _check(getattr(self, name) >= 1, f"rl.{name}", "must be at least 1")
        _check(self.steps >= 0 and self.episodes >= 0 and self.steps + self.episodes >= 1, "rl.steps",
               "rl.steps or rl.episodes must be at least 1")
        _check(self.warmup_steps >= 0 and self.critic_warmup >= 0, "rl.warmup_steps/critic_warmup", "must be >= 0")
        _check(_finite(self.updates_per_step) and 0 < self.updates_per_step <= 64, "rl.updates_per_step", "must be in (0, 64]")
        _check(_finite(self.gamma) and 0 <= self.gamma < 1, "rl.gamma", "must be in [0, 1)")
        _check(_finite(self.tau) and 0 < self.tau <= 1, "rl.tau", "must be in (0, 1]")
        for name in ("actor_lr", "critic_lr", "reward_scale"):
            _check(_finite(getattr(self, name)) and getattr(self, name) > 0, f"rl.{name}", "must be > 0")
        _check(_finite(self.encoder_lr, self.il_anchor) and self.encoder_lr >= 0 and self.il_anchor >= 0,
               "rl.encoder_lr/il_anchor", "must be >= 0")
        _check(_finite(self.noise) and self.noise >= 0, "rl.noise", f"must be >= 0, got {self.noise}")
        for name, low in (("ou_theta", 0.0), ("ou_mu", -math.inf), ("ou_sigma", 0.0), ("il_anchor_dims", 0.0)):
            xs = getattr(self, name)
            _check(len(xs) == 3 and _finite(*xs) and all(x >= low for x in xs), f"rl.{name}",
                   f"three finite numbers{'' if low == -math.inf else ' >= 0'} (steer, throttle, brake), got {xs}")
        _check(min(self.ou_theta) > 0, "rl.ou_theta", f"three numbers > 0, got {self.ou_theta}")
        _check(1 <= self.n_step <= 100, "rl.n_step", f"must be in 1..100, got {self.n_step}")
        _check(1 <= self.action_repeat <= 100, "rl.action_repeat", f"must be in 1..100, got {self.action_repeat}")
        _check(self.pixel_encoder in ("shared", "separate"), "rl.pixel_encoder", f"shared or separate, got {self.pixel_encoder!r}")


@dataclass(frozen=True)
class EvalConfig:
    """Test drives during training and the final evaluation (docs/learning.md, "Evaluation")."""

    lap_seconds: float = LAP_SECONDS
    """Longest drive from the start line or a lap point, in simulated seconds, the same at every
    control rate (60,000 actions at action repeat 1, 15,000 at 4); every such drive also stops
    after one second per 8 m of track and 60 s more."""
    every: int = 10_000
    """A greedy test drive every this many RL env steps, and one before learning (0: none)."""
    seconds: float = TEST_SECONDS
    """Length of every drive from the selection and test starts, in simulated seconds (the
    same for every control rate: 1,200 actions at action repeat 1, 300 at 4)."""
    selection_starts: int = 64
    """The RL stage's test drives also drive from this many points of the track
    (`evaluate.SELECTION_SEED`), and the run's RL policy (best.pt) is chosen on them (the
    highest mean return; 0: on the start line's drive alone). The reference driver is searched
    on them too."""
    dagger_starts: int = 16
    """DAgger's round tests drive from the first this many selection starts, and the round
    kept is chosen on them (fewer failures, then the higher mean return; 0: on the start line's
    drive alone)."""
    starts: int = 32
    """The final evaluation drives each policy from this many test starts (`evaluate.TEST_SEED`,
    the same for every run and never used for a choice), and one lap from the start line and
    from 4 fixed points."""
    reference: bool = True
    """Also search the reference driver on the selection starts and drive it from the test
    starts (the headroom: (R_policy - R_IL) / (R_reference - R_IL))."""
    tracks: tuple[str, ...] = ()
    """Tracks to test on besides the training tracks."""
    selection_tracks: tuple[str, ...] = ()
    """Tracks whose selection starts choose best.pt and the DAgger round (failures summed,
    returns averaged over all of them); empty: the training tracks."""
    il: bool = True
    """Also test the IL policy (at its trained control rate and at the run's) as the baseline."""
    il_at_k: bool = True
    """Drive the IL policy at the run's action repeat too (`il@k<k>`), and make the baseline the
    better of its two rates on each track's test starts (False: IL at its labels' 20 ms only)."""
    final: bool = True
    """Also test the RL actor at the end of training (rl/latest.pt, `<algo>-final`) beside the
    run's policy, the test drive chosen on the selection starts (rl/best.pt)."""
    workers: int = 1
    """Processes of the final evaluation: with more than 1, that many (track, policy)
    evaluations are driven at once, each in a process of one PyTorch thread (the policies
    whose weights are checkpoint files; the others and the reference driver in the run's own
    process). Each evaluation is the same batch of cars as in one process, so the same figures.
    The workers are spawned: a script that calls `pipeline.run` needs `if __name__ == "__main__":`."""

    def __post_init__(self):
        _check(self.workers >= 1, "eval.workers", f"must be at least 1, got {self.workers}")
        _check(_finite(self.lap_seconds) and self.lap_seconds > 0, "eval.lap_seconds", f"must be > 0, got {self.lap_seconds}")
        _check(self.every >= 0 and self.selection_starts >= 0 and self.dagger_starts >= 0,
               "eval.every/selection_starts/dagger_starts", "must be >= 0")
        _check(self.starts >= 2, "eval.starts", f"must be at least 2 (a paired comparison), got {self.starts}")
        _check(_finite(self.seconds) and self.seconds > 0, "eval.seconds", f"must be > 0, got {self.seconds}")


@dataclass(frozen=True)
class TrainConfig:
    """A dirl training run: `python -m dirl.train`."""

    run: RunConfig = field(default_factory=RunConfig)
    il: ILConfig = field(default_factory=ILConfig)
    rl: RLConfig = field(default_factory=RLConfig)
    eval: EvalConfig = field(default_factory=EvalConfig)

    def __post_init__(self):
        if self.run.reward not in dirl.REWARDS:  # the simulator is the authority on its rewards
            raise ValueError(f"run.reward: one of {', '.join(dirl.REWARDS)}, got {self.run.reward!r}")
        n = len(self.train_tracks)
        _check(n == len(set(self.train_tracks)), "run.tracks", f"a track named twice in {self.train_tracks}")
        if n > 1:  # every training track needs a car of its own
            _check(self.il.num_envs >= n, "il.num_envs", f"at least one car per training track ({n}), got {self.il.num_envs}")
            _check(self.rl.num_envs >= n, "rl.num_envs", f"at least one car per training track ({n}), got {self.rl.num_envs}")

    @property
    def train_tracks(self) -> tuple[str, ...]:
        """The training tracks: run.track, then run.tracks."""
        return (self.run.track, *self.run.tracks)

    @property
    def selection_tracks(self) -> tuple[str, ...]:
        """The tracks that choose best.pt and the DAgger round (`eval.selection_tracks`)."""
        return self.eval.selection_tracks or self.train_tracks

    @property
    def test_tracks(self) -> tuple[str, ...]:
        """The tracks of the final evaluation: the training tracks, then `eval.tracks` (each once)."""
        return tuple(dict.fromkeys((*self.train_tracks, *self.eval.tracks)))

    @property
    def critic_sees_sensors(self) -> bool:
        """`rl.critic_sensors`, where the ring stores the frozen encoder's features (the sensors
        are stored beside them): dirl with rl.encoder_lr 0, ddpg-features and amddpg."""
        return self.rl.critic_sensors and self.run.algo in FROZEN_ENCODER_ALGOS and self.rl.encoder_lr == 0


QUICK = {"il": {"labels": 256, "dagger_rounds": 1, "epochs": 2},
         "rl": {"steps": 600, "critic_warmup": 100, "warmup_steps": 100, "buffer_size": 5000, "max_episode_steps": 100,
                "batch_size": 64,
                "num_envs": 4},
         "eval": {"lap_seconds": 12.0, "every": 300, "starts": 2, "selection_starts": 2, "dagger_starts": 2,
                  "seconds": 2.0}}
"""`--quick`: the same code on tiny budgets (smoke tests; a run takes about a minute)."""


def flatten(d: dict, prefix: str = "") -> dict:
    """A nested mapping of options as dotted names: {"rl": {"steps": 1}} -> {"rl.steps": 1}."""
    out = {}
    for k, v in d.items():
        out |= flatten(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v}
    return out


def nest(flat: dict) -> dict:
    """The inverse of `flatten`: dotted names to a nested mapping."""
    out: dict = {}
    for k, v in flat.items():
        *path, last = k.split(".")
        d = out
        for part in path:
            d = d.setdefault(part, {})
        d[last] = v
    return out


def merge(*ds: dict) -> dict:
    """Nested mappings of options merged left to right (a later one's values win, key by key)."""
    out: dict = {}
    for d in ds:
        for k, v in d.items():
            out[k] = merge(out.get(k, {}), v) if isinstance(v, dict) else v
    return out


def track_list(tracks) -> list:
    """`tracks` as a list: one track (a name, path or `dirl.Track`) or several."""
    return [tracks] if isinstance(tracks, (str, Path, dirl.Track)) else list(tracks)


def track_args(tracks) -> dict:
    """The `dirl.VecEnv` arguments of a batch on `tracks` (one track, or several)."""
    tracks = track_list(tracks)
    return {"track": tracks[0]} if len(tracks) == 1 else {"tracks": tracks}


def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def from_dict(cls, d: dict, base=None, where: str = ""):
    """`cls` (a config dataclass) from a nested mapping of its keys, over `base` (default:
    the defaults). Unknown keys, wrong types and failed checks raise ValueError naming the key."""
    base = base if base is not None else cls()
    if not isinstance(d, dict):
        raise ValueError(f"{where or 'config'}: expected a table of options, got {type(d).__name__}")
    hints = _hints(cls)
    names = {f.name for f in fields(cls)}
    d = {str(k).replace("-", "_"): v for k, v in d.items()}
    if unknown := sorted(set(d) - names):
        raise ValueError(f"unknown option(s) {', '.join(f'{where}{k}' for k in unknown)}")
    changes = {}
    for k, v in d.items():
        typ = hints[k]
        if is_dataclass(typ):
            changes[k] = from_dict(typ, v, getattr(base, k), f"{where}{k}.")
        else:
            changes[k] = _coerce(v, typ, f"{where}{k}")
    return replace(base, **changes)


def _coerce(v, typ, key: str):
    origin, args = typing.get_origin(typ), typing.get_args(typ)
    if typ in (float,) and isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    if origin is tuple:
        if not isinstance(v, (list, tuple)):
            raise ValueError(f"{key}: expected a list, got {v!r}")
        inner = args[0] if args[-1] is Ellipsis else None
        if inner is None and len(v) != len(args):
            raise ValueError(f"{key}: expected {len(args)} values, got {len(v)}")
        return tuple(_coerce(x, inner or args[i], key) for i, x in enumerate(v))
    if origin in (typing.Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        return _coerce(v, next(a for a in args if a is not type(None)), key)
    if origin is Literal:
        if v not in args:
            raise ValueError(f"{key}: one of {', '.join(map(str, args))}, got {v!r}")
        return v
    if typ in (int, float, str, bool) and not (isinstance(v, typ) and (typ is not int or not isinstance(v, bool))):
        raise ValueError(f"{key}: expected {typ.__name__}, got {v!r}")
    return v


def to_dict(cfg) -> dict:
    """The nested mapping of a config (tuples as lists; None fields left out, as TOML has no null)."""
    out = {}
    for f in fields(cfg):
        v = getattr(cfg, f.name)
        if is_dataclass(v):
            out[f.name] = to_dict(v)
        elif v is not None:
            out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


def read_file(path: str | Path) -> dict:
    """The mapping in a .toml, .yaml or .yml file."""
    path = Path(path)
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        import yaml

        d = yaml.safe_load(text) or {}
    elif path.suffix == ".toml":
        d = tomllib.loads(text)
    else:
        raise ValueError(f"{path}: expected a .toml, .yaml or .yml file")
    return d


def _lap_seconds(steps, d: dict) -> float:
    """eval.steps, the lap drives' limit in actions at the run's action repeat, in seconds."""
    rl = d.get("rl") if isinstance(d.get("rl"), dict) else {}
    return steps * CONTROL_DT * rl.get("action_repeat", RLConfig.action_repeat)


#: Options renamed since run folders were written: (section, old key) -> (new key, the new value
#: from the old one and the whole file, or None: the same). A run folder's saved config is read
#: with them (`saved_config`); a config file a user writes is not.
RENAMED = {("eval", "best"): ("final", None),  # best.pt became the run's policy; the other one tested beside it
           ("eval", "steps"): ("lap_seconds", _lap_seconds)}  # the same time at every control rate


def load_file(path: str | Path, base: TrainConfig | None = None, *, renamed: bool = False) -> TrainConfig:
    """A TrainConfig from a file, over `base` (default: the defaults); with `renamed`, the old
    names of `RENAMED` are read as the new ones."""
    try:
        d = read_file(path)
        for (section, old), (new, convert) in RENAMED.items() if renamed else ():
            if isinstance(d.get(section), dict) and old in d[section]:
                value = d[section].pop(old)
                d[section][new] = value if convert is None else convert(value, d)
        return from_dict(TrainConfig, d, base)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"{path}: {e}") from None


def save_file(cfg: TrainConfig, path: str | Path) -> None:
    import tomli_w

    Path(path).write_text(tomli_w.dumps(to_dict(cfg)))


def with_quick(cfg: TrainConfig) -> TrainConfig:
    return from_dict(TrainConfig, QUICK, cfg)


def option_names(cls=TrainConfig, prefix: str = "") -> list[str]:
    """Every option as its dotted name (`rl.batch_size`)."""
    out = []
    for f in fields(cls):
        typ = _hints(cls)[f.name]
        out += option_names(typ, f"{prefix}{f.name}.") if is_dataclass(typ) else [prefix + f.name]
    return out


def cli(argv: list[str] | None, description: str) -> tuple[TrainConfig, str]:
    """`python -m dirl.train`'s command line: (config, run folder to resume or ""). Precedence:
    the defaults < `--resume RUN`'s config.toml < `--config FILE` < `--quick` < the options given."""
    import argparse
    import sys

    import tyro

    argv = list(sys.argv[1:] if argv is None else argv)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", default="")
    pre.add_argument("--resume", default="")
    pre.add_argument("--quick", action="store_true")
    known, rest = pre.parse_known_args(argv)
    try:
        base = TrainConfig()
        if known.resume:
            base = saved_config(Path(known.resume))
        if known.config:
            base = load_file(known.config, base)
        if known.quick and not known.resume:
            base = with_quick(base)
        cfg = tyro.cli(TrainConfig, args=rest, default=base, prog="python -m dirl.train", description=description)
    except ValueError as e:
        raise SystemExit(f"python -m dirl.train: {e}") from None
    return cfg, known.resume


def saved_config(run: Path) -> TrainConfig:
    """The config a run folder was trained with (its config.toml); an older run folder, or one
    without it, raises ValueError saying why it cannot be resumed."""
    path = Path(run) / "config.toml"
    if not path.is_file():
        if (Path(run) / "config.json").is_file():
            raise ValueError(f"{run} was written by an earlier dirl (a flat config.json, options since renamed or "
                             "removed): it cannot be resumed; its il/il.pt still serves as --run.il-checkpoint")
        raise ValueError(f"{run}: no config.toml; not a run folder of python -m dirl.train")
    return load_file(path, renamed=True)


__all__ = ["flatten", "nest", "merge", "track_list", "track_args", "TrainConfig", "RunConfig", "ILConfig", "RLConfig", "EvalConfig", "QUICK", "load_file", "save_file",
           "from_dict", "to_dict", "with_quick", "option_names", "cli", "saved_config"]
