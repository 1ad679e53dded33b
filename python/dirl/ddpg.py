"""DDPG, DIRL and AMDDPG on the dirl simulator, from images, with transitions in the Rust
`ReplayRing`.

Algorithms (`algo`):
- `dirl`: the IL checkpoint's `PerceptionNet` is the encoder (frozen by default, or fine-tuned
  at `encoder_lr`); the actor has `ActionNet`'s structure and starts from its weights; the
  critic Q(features, action) starts random. Optionally `critic_warmup_steps` updates of the
  critic alone before the actor learns, and (`il_anchor`) a pull of the actor towards the IL
  actor, in TD3+BC's form.
- `ddpg-features`: the same frozen IL encoder, a randomly initialised actor (isolates the value
  of the actor initialisation).
- `ddpg`: the paper's "traditional DDPG": the same networks from random initialisation, trained
  end to end from images (the ring stores images). `pixel_encoder` "shared" (default): one
  PerceptionNet, trained by the critic's loss, whose features (detached) the actor reads, the
  form of DDPG from pixels in DrQ-v2 (Yarats et al. 2021; SAC-AE, Yarats et al. 2019, found the
  actor's gradients in the encoder harmful); half the cost of "separate": the actor and the
  critic each have their own PerceptionNet, the actor's trained by the actor's loss.
- `amddpg`: aggregated multi-DDPG (Aggregated Multi-deep Deterministic Policy Gradient for
  Self-driving Policy, IOV 2018; Wu and Li 2020, Deep Ensemble Reinforcement Learning with
  Multiple DDPG): K sub-policies, each an actor-critic pair with its own targets and its own
  share of the cars, all trained from one centralised replay; the aggregated policy's action is
  the mean of the sub-policies' actions. Here the sub-policies act on the frozen IL encoder's
  features with random actors (like `ddpg-features`), so that it differs from DIRL only in the
  actor initialisation and the aggregation.

Targets: y = r + gamma (1 - terminated) Q'(s', mu'(s')): terminations do not bootstrap,
truncations (time limits) do, from their true final observation (the ring keeps it). With
`n_step` = n > 1 the collector stores n-step transitions (s_t, a_t, R, s_t+n) with
R = r_t + gamma r_t+1 + ... + gamma^(n-1) r_t+n-1 and the target is R + gamma^n (1 - terminated)
Q'(s_t+n, mu'(s_t+n)) (Sutton 1988; as in D4PG, Barth-Maron et al. 2018, and Rainbow): an
episode's last n - 1 steps are stored with their shorter sums when it terminated (no bootstrap,
so exact), and dropped when it was truncated (their bootstrap would need gamma^m, m < n).

Exploration: an Ornstein-Uhlenbeck process per car and action dimension,
dx = theta (mu - x) dt + sigma sqrt(dt) N(0, 1) with dt = 0.02 s x action_repeat (steer theta 0.6 mu 0 sigma
0.3; throttle 1.0, 0.5, 0.1; brake 1.0, -0.1, 0.05), added to the actor's action scaled by a
factor that falls linearly from `noise_start` to `noise_end` over `noise_decay_steps` steps.
"""
from __future__ import annotations

import copy
import math
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np
import torch
from torch import nn

import dirl
from dirl.nets import ActionNet, Critic, ILNet, NetConfig, PerceptionNet, pick_device

ALGOS = ("dirl", "ddpg-features", "ddpg", "amddpg")
#: The algorithms on the frozen IL encoder: the ring stores its features, not images.
FROZEN_ENCODER_ALGOS = ("dirl", "ddpg-features", "amddpg")
PIXEL_ENCODERS = ("shared", "separate")
_ACTION_LOW = torch.as_tensor(dirl.envs.ACTION_LOW, dtype=torch.float32)
_ACTION_HIGH = torch.as_tensor(dirl.envs.ACTION_HIGH, dtype=torch.float32)
Progress = Callable[[str, dict], None]


def _quiet(stage: str, stats: dict) -> None:
    pass


@dataclass
class DDPGConfig:
    """DDPG hyperparameters (defaults from the DDPG-on-TORCS literature where it has them)."""

    algo: str = "dirl"
    gamma: float = 0.99
    tau: float = 0.001
    """Soft target update rate."""
    actor_lr: float = 1e-4
    critic_lr: float = 1e-3
    encoder_lr: float = 0.0
    """0: the IL encoder stays frozen; > 0: it is fine-tuned at this rate (dirl only)."""
    batch_size: int = 32
    buffer_size: int = 100_000
    num_envs: int = 4
    total_steps: int = 20_000
    """Environment steps summed over cars."""
    episodes: int = 0
    """Stop after this many finished episodes (0: no limit)."""
    warmup_steps: int = 500
    """Environment steps collected before the first update."""
    updates_per_step: float = 1.0
    """Gradient updates per environment step (per car)."""
    critic_warmup_steps: int = 0
    """Updates of the critic alone (actor frozen) before the actor learns."""
    il_anchor: float = 0.0
    """dirl only: weight w of a pull of the actor towards the IL actor it started from. 0: plain
    DDPG, actor loss -Q(s, mu(s)); w > 0: -Q(s, mu(s)) / mean|Q| + w mean((mu(s) - mu_IL(s))^2),
    the form of TD3+BC (Fujimoto and Gu 2021; w = 1 / alpha, their alpha 2.5 is w 0.4), with the
    frozen IL actor in place of the data's actions."""
    il_anchor_dims: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Relative weights of the pull on steer, throttle and brake: the pull is
    mean(sum_d c_d (mu_d - mu_IL_d)^2) / 3, the plain mean square with (1, 1, 1). Lower values
    for throttle and brake let the reward reshape the speed while the steering stays IL's."""
    il_steering: bool = False
    """dirl only (frozen encoder): the actor steers exactly as the frozen IL actor and learns
    only throttle and brake (`ILSteering`)."""
    il_steering_margin: float = 0.0
    """With `il_steering`: the learned steering may differ from the IL actor's by at most this
    (`ILSteering`'s margin; 0: exactly IL's)."""
    twin_q: bool = False
    """TD3's clipped double Q (Fujimoto et al. 2018): two critics, targets from the smaller
    of their target networks' values; the actor follows the first."""
    target_noise: float = 0.0
    """TD3's target policy smoothing: Gaussian noise of this standard deviation (clipped to
    2.5 of it) on the target actions, so the critic cannot rely on a sharp peak in a (0: off)."""
    reward_scale: float = 1.0
    """The learner's rewards are the env's times this (the ring and every log keep the env's):
    eq7 pays ~100 a step at speed, so Q ~ 100 / (1 - gamma) = 10^4 unscaled."""
    noise_start: float = 1.0
    noise_end: float = 0.1
    noise_decay_steps: int = 20_000
    ou_theta: tuple[float, float, float] = (0.6, 1.0, 1.0)
    ou_mu: tuple[float, float, float] = (0.0, 0.5, -0.1)
    ou_sigma: tuple[float, float, float] = (0.3, 0.1, 0.05)
    ou_dt: float = 0.02
    """Seconds of one control step; the noise advances `action_repeat` of them per action."""
    action_repeat: int = 1
    """Each action is held for this many 20 ms control steps (the env sums their rewards);
    every step count here (total, warm-up, episode length, test drives) counts actions."""
    n_step: int = 1
    """Steps summed into one stored transition (1: plain one-step targets); see the module doc."""
    amddpg_k: int = 3
    pixel_encoder: str = "shared"
    """ddpg only: "shared" (one encoder, trained by the critic) or "separate" (one each)."""
    critic_hidden: int = 256
    critic_sensors: bool = False
    """Asymmetric actor-critic (Pinto et al. 2018), for the algorithms on the frozen encoder:
    the critic also sees the true state (`CRITIC_SENSORS`), the actor still only the image
    features. The critic is used in training only, so the policy stays vision-only."""
    actor_speed: bool = False
    """The actor also reads the car's speed (speedX, a speedometer beside the camera; needs
    `critic_sensors`, whose stored columns hold it): `with_speed_input`. The policy then sees
    the image and one number; with dirl it starts exactly as the IL actor."""
    max_episode_steps: int = 1500
    """Episodes of the training cars are truncated after this many steps."""
    eval_every_steps: int = 10_000
    """A greedy test drive (no noise) every this many env steps, and one before learning starts
    (0: none); the runs' "first lap" figures come from these."""
    reward: str = "eq7"
    track: str = dirl.DEFAULT_TRACK
    seed: int = 0
    device: str = "auto"
    threaded: bool = True
    """Collect in a background thread while the learner updates (both cores busy); False:
    alternate in one thread (reproducible)."""
    image_size: tuple[int, int] = (64, 64)
    random_start: bool = True
    net: NetConfig = field(default_factory=NetConfig)


class OUNoise:
    """Ornstein-Uhlenbeck noise for `n` cars x 3 action dimensions, integrated exactly with the
    Euler-Maruyama step dx = theta (mu - x) dt + sigma sqrt(dt) N(0, 1)."""

    def __init__(self, n: int, theta, mu, sigma, dt: float, rng: np.random.Generator):
        self.theta = np.asarray(theta, np.float64)
        self.mu = np.asarray(mu, np.float64)
        self.sigma = np.asarray(sigma, np.float64)
        self.dt = dt
        self.rng = rng
        self.x = np.tile(self.mu, (n, 1))

    def reset(self, mask: np.ndarray | None = None) -> None:
        if mask is None:
            self.x[:] = self.mu
        else:
            self.x[mask] = self.mu

    def sample(self) -> np.ndarray:
        dw = self.rng.standard_normal(self.x.shape) * math.sqrt(self.dt)
        self.x = self.x + self.theta * (self.mu - self.x) * self.dt + self.sigma * dw
        return self.x.astype(np.float32)


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    with torch.no_grad():
        for t, s in zip(target.parameters(), source.parameters(), strict=True):
            t.mul_(1.0 - tau).add_(s, alpha=tau)


#: What an asymmetric critic sees besides the features (`DDPGConfig.critic_sensors`): SCR
#: sensors and the factor that brings each to about [-1, 1] (range finders and d1 to [0, 2]).
CRITIC_SENSORS: dict[str, float] = {
    "angle": 1.0, "trackPos": 1.0, "speedX": 0.01, "speedY": 0.01, "d1": 0.01, "rpm": 1e-4, "gear": 1 / 6,
    **{f"track_{i}": 0.01 for i in range(19)},
}


class FirstColumns(nn.Module):
    """x[:, :n]: the image features of a stored observation that also holds sensors."""

    def __init__(self, n: int):
        super().__init__()
        self.n = n

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, : self.n]


class FeaturesAndSpeed(nn.Module):
    """[x[:, :n], x[:, c]]: the image features and the speed column of a stored observation."""

    def __init__(self, n: int, speed_column: int):
        super().__init__()
        self.n = n
        self.c = speed_column

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([x[:, : self.n], x[:, self.c : self.c + 1]], dim=1)


def with_speed_input(action: ActionNet) -> ActionNet:
    """An `ActionNet` on (features, speed) that computes exactly what `action` computes on the
    features: its weights copied, the speed's weights zero (the gradient moves them)."""
    cfg = action.cfg
    out = ActionNet(replace(cfg, feature_dim=cfg.feature_dim + 1))
    with torch.no_grad():
        out.fc3[0].weight.zero_()
        out.fc3[0].weight[:, : cfg.feature_dim] = action.fc3[0].weight
        out.fc3[0].bias.copy_(action.fc3[0].bias)
        out.heads.load_state_dict(action.heads.state_dict())
    return out


class ILSteering(nn.Module):
    """An actor whose steering is the frozen IL actor's and whose throttle and brake are learned:
    the reward may reshape the speed but not the line. (A pull on the steering alone cannot
    hold it: the three heads share their hidden layer, so moving the speed moves the steering.)
    With a `margin` m > 0 the line may move a little: steer = s_IL + m tanh((s - s_IL) / m),
    s the learned actor's own steering, so |steer - s_IL| <= m whatever the actor learns (and
    steer ~ s where s is close to s_IL)."""

    def __init__(self, il_actor: nn.Module, actor: nn.Module, margin: float = 0.0):
        super().__init__()
        self.il = il_actor.requires_grad_(False)
        self.actor = actor
        self.margin = margin

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            il_steer = self.il(features)[:, :1]
        out = self.actor(features)
        steer = il_steer
        if self.margin > 0:
            steer = il_steer + self.margin * torch.tanh((out[:, :1] - il_steer) / self.margin)
        return torch.cat([steer, out[:, 1:]], dim=1)


class ActorCritic(nn.Module):
    """One DDPG agent on encoded observations: actor, critic and their targets. `encoder`
    maps what the ring stores to features (identity for stored features)."""

    def __init__(self, cfg: DDPGConfig, feature_dim: int, actor: ActionNet | None = None,
                 actor_encoder: nn.Module | None = None, critic_encoder: nn.Module | None = None,
                 anchor: nn.Module | None = None, shared_encoder: bool = False):
        """`shared_encoder`: the actor reads the critic encoder's features (detached), and
        only the critic's loss trains that encoder; `actor_encoder` must then be None."""
        super().__init__()
        if shared_encoder and actor_encoder is not None:
            raise ValueError("a shared encoder is the critic's: pass no actor_encoder")
        self.shared_encoder = shared_encoder
        self.actor = actor if actor is not None else ActionNet(cfg.net)
        self.anchor = anchor
        """The frozen IL policy the actor is pulled towards (on what the ring stores), or None."""
        if anchor is not None:
            anchor.requires_grad_(False)
        self.critic = Critic(feature_dim, 3, cfg.critic_hidden)
        self.critic_encoder = critic_encoder or nn.Identity()
        self.actor_target = copy.deepcopy(self.actor)
        self.critic_target = copy.deepcopy(self.critic)
        self.critic_encoder_target = copy.deepcopy(self.critic_encoder)
        if shared_encoder:  # the same modules under both names
            self.actor_encoder = self.critic_encoder
            self.actor_encoder_target = self.critic_encoder_target
        else:
            self.actor_encoder = actor_encoder or nn.Identity()
            self.actor_encoder_target = copy.deepcopy(self.actor_encoder)
        for m in (self.actor_target, self.critic_target, self.actor_encoder_target, self.critic_encoder_target):
            m.requires_grad_(False)
        self.critic2 = Critic(feature_dim, 3, cfg.critic_hidden) if cfg.twin_q else None
        self.critic2_target = copy.deepcopy(self.critic2).requires_grad_(False) if cfg.twin_q else None
        actor_params = list(self.actor.parameters())
        if not shared_encoder:
            actor_params += list(self.actor_encoder.parameters())
        self.actor_opt = torch.optim.Adam(actor_params, lr=cfg.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic_parameters(), lr=cfg.critic_lr)
        self.cfg = cfg
        self.updates = 0

    def critic_parameters(self) -> list[nn.Parameter]:
        """What the critic optimiser updates: the critic(s) and the critic's encoder."""
        ps = list(self.critic.parameters()) + list(self.critic_encoder.parameters())
        return ps + (list(self.critic2.parameters()) if self.critic2 is not None else [])

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return self.actor(self.actor_encoder(obs))

    def update(self, batch: dict[str, torch.Tensor], train_actor: bool = True) -> dict[str, float]:
        cfg = self.cfg
        obs, act, rew = batch["obs"], batch["actions"], batch["rewards"]
        nxt, term = batch["next_obs"], batch["terminated"]
        with torch.no_grad():
            next_feats = self.critic_encoder_target(nxt)
            next_act = self.actor_target(next_feats if self.shared_encoder else self.actor_encoder_target(nxt))
            if cfg.target_noise > 0:
                eps = (torch.randn_like(next_act) * cfg.target_noise).clamp(-2.5 * cfg.target_noise, 2.5 * cfg.target_noise)
                next_act = (next_act + eps).clamp(_ACTION_LOW.to(next_act), _ACTION_HIGH.to(next_act))
            q_next = self.critic_target(next_feats, next_act)
            if self.critic2_target is not None:
                q_next = torch.min(q_next, self.critic2_target(next_feats, next_act))
            y = rew + cfg.gamma ** cfg.n_step * (1.0 - term) * q_next
        feats = self.critic_encoder(obs)
        q = self.critic(feats, act)
        critic_loss = nn.functional.mse_loss(q, y)
        if self.critic2 is not None:
            critic_loss = critic_loss + nn.functional.mse_loss(self.critic2(feats, act), y)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        out = {"critic_loss": critic_loss.item(), "q": q.mean().item()}
        if train_actor:
            # The critic's features from before its step, as in DrQ-v2: an encoder forward less.
            feats_c = feats.detach()
            mu = self.actor(feats_c) if self.shared_encoder else self.act(obs)
            q_mu = self.critic(feats_c, mu)
            if self.anchor is None:
                actor_loss = -q_mu.mean()
            else:
                with torch.no_grad():
                    mu_il = self.anchor(obs)
                    q_size = q_mu.abs().mean().clamp_min(1e-6)
                dims = torch.as_tensor(cfg.il_anchor_dims, dtype=mu.dtype, device=mu.device)
                pull = ((mu - mu_il) ** 2 * dims).mean()
                actor_loss = -q_mu.mean() / q_size + cfg.il_anchor * pull
                out["il_pull"] = pull.item()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            out["actor_loss"] = actor_loss.item()
            soft_update(self.actor_target, self.actor, cfg.tau)
            if not self.shared_encoder:
                soft_update(self.actor_encoder_target, self.actor_encoder, cfg.tau)
        soft_update(self.critic_target, self.critic, cfg.tau)
        if self.critic2 is not None:
            soft_update(self.critic2_target, self.critic2, cfg.tau)
        soft_update(self.critic_encoder_target, self.critic_encoder, cfg.tau)
        self.updates += 1
        return out


class Learner:
    """The agents of one algorithm, the frozen encoder (if any) and what the ring stores."""

    def __init__(self, cfg: DDPGConfig, il_net: ILNet | None, device: torch.device):
        if cfg.algo not in ALGOS:
            raise ValueError(f"unknown algo {cfg.algo!r}; expected one of {', '.join(ALGOS)}")
        if cfg.pixel_encoder not in PIXEL_ENCODERS:
            raise ValueError(f"unknown pixel_encoder {cfg.pixel_encoder!r}; expected one of {', '.join(PIXEL_ENCODERS)}")
        self.cfg = cfg
        self.device = device
        self.encoder: nn.Module | None = None
        if cfg.algo in FROZEN_ENCODER_ALGOS:
            if il_net is None:
                raise ValueError(f"algo {cfg.algo} needs an IL checkpoint (its perception network)")
            self.encoder = copy.deepcopy(il_net.perception).to(device).eval()
            self.encoder.requires_grad_(False)
        fdim = cfg.net.feature_dim
        self.sensor_columns = None
        self.sensor_scale = None
        if cfg.il_steering and (cfg.algo != "dirl" or cfg.encoder_lr > 0):
            raise ValueError("il_steering needs algo dirl with the frozen encoder (encoder_lr 0)")
        if not (0 <= cfg.il_steering_margin < 2) or (cfg.il_steering_margin and not cfg.il_steering):
            raise ValueError(f"il_steering_margin must be in [0, 2) and needs il_steering, got {cfg.il_steering_margin}")
        if cfg.actor_speed and not cfg.critic_sensors:
            raise ValueError("actor_speed needs critic_sensors (the stored observation then holds the speed)")
        if cfg.critic_sensors:
            if cfg.algo not in FROZEN_ENCODER_ALGOS or cfg.encoder_lr > 0:
                raise ValueError("critic_sensors needs a frozen encoder: algo dirl (encoder_lr 0), ddpg-features or amddpg")
            self.sensor_columns = np.array([dirl.SENSOR_NAMES.index(k) for k in CRITIC_SENSORS])
            self.sensor_scale = np.array(list(CRITIC_SENSORS.values()), np.float32)
        # What the critic reads (the stored observation) and what the actor reads of it.
        cdim = fdim + (len(CRITIC_SENSORS) if cfg.critic_sensors else 0)
        self.stored_dim = cdim
        """Floats a stored observation holds when the ring stores features."""
        features_of = (lambda: FirstColumns(fdim)) if cfg.critic_sensors else (lambda: None)
        new_actor = lambda: ActionNet(cfg.net)  # noqa: E731
        if cfg.actor_speed:
            speed_column = fdim + list(CRITIC_SENSORS).index("speedX")
            features_of = lambda: FeaturesAndSpeed(fdim, speed_column)  # noqa: E731
            new_actor = lambda: ActionNet(replace(cfg.net, feature_dim=fdim + 1))  # noqa: E731
        if cfg.algo == "dirl":
            actor = copy.deepcopy(il_net.action)
            if cfg.actor_speed:
                actor = with_speed_input(actor)
            if cfg.il_steering:
                il_actor = copy.deepcopy(il_net.action)
                if cfg.actor_speed:  # the IL actor reads the features alone
                    il_actor = nn.Sequential(FirstColumns(fdim), il_actor)
                actor = ILSteering(il_actor, actor, cfg.il_steering_margin)
            actor_encoder = features_of()
            if cfg.encoder_lr > 0:
                # Fine-tune a copy of the encoder with the actor (the frozen one still feeds the
                # critic and the ring).
                actor_encoder = copy.deepcopy(il_net.perception)
            anchor = None
            if cfg.il_anchor > 0:  # the IL policy on what the ring stores (features, or images)
                anchor = copy.deepcopy(il_net.action if cfg.encoder_lr == 0 else nn.Sequential(il_net.perception, il_net.action))
                if cfg.critic_sensors:
                    anchor = nn.Sequential(FirstColumns(fdim), anchor)
            self.agents = [ActorCritic(cfg, cdim, actor=actor, actor_encoder=actor_encoder, anchor=anchor)]
            if cfg.encoder_lr > 0:
                a = self.agents[0]
                a.actor_opt = torch.optim.Adam([
                    {"params": a.actor.parameters(), "lr": cfg.actor_lr},
                    {"params": a.actor_encoder.parameters(), "lr": cfg.encoder_lr},
                ])
                self.encoder = None  # the ring stores images so the actor's encoder can learn
                self.agents[0].critic_encoder = copy.deepcopy(il_net.perception)
                self.agents[0].critic_encoder_target = copy.deepcopy(il_net.perception).requires_grad_(False)
                self.agents[0].critic_opt = torch.optim.Adam(a.critic_parameters(), lr=cfg.critic_lr)
        elif cfg.algo == "ddpg-features":
            self.agents = [ActorCritic(cfg, cdim, actor=new_actor(), actor_encoder=features_of())]
        elif cfg.algo == "amddpg":
            self.agents = [ActorCritic(cfg, cdim, actor=new_actor(), actor_encoder=features_of()) for _ in range(cfg.amddpg_k)]
        elif cfg.pixel_encoder == "shared":  # ddpg from pixels
            self.agents = [ActorCritic(cfg, fdim, critic_encoder=PerceptionNet(cfg.net), shared_encoder=True)]
        else:
            self.agents = [ActorCritic(cfg, fdim, actor_encoder=PerceptionNet(cfg.net), critic_encoder=PerceptionNet(cfg.net))]
        for a in self.agents:
            a.to(device)
        self.stores_images = self.encoder is None

    @property
    def obs_shape(self) -> tuple[int, ...]:
        if self.stores_images:
            return (3, *self.cfg.image_size)
        return (self.stored_dim,)

    @torch.no_grad()
    def encode(self, images: np.ndarray, sensors: np.ndarray | None = None) -> np.ndarray:
        """What the ring stores for `images`: the images, or the frozen encoder's features,
        followed with `critic_sensors` by the scaled `CRITIC_SENSORS` columns of `sensors`
        (zeros without them: the actor never reads those columns)."""
        if self.stores_images:
            return images
        x = torch.from_numpy(images).to(self.device)
        feats = self.encoder(x).cpu().numpy().astype(np.float32)
        if self.sensor_columns is None:
            return feats
        extra = np.zeros((len(feats), len(self.sensor_columns)), np.float32)
        if sensors is not None:
            extra[:] = np.nan_to_num(sensors[:, self.sensor_columns] * self.sensor_scale)
        return np.concatenate([feats, extra], axis=1)

    @torch.no_grad()
    def act(self, stored: np.ndarray, agent_of_env: np.ndarray | None = None) -> np.ndarray:
        """Deterministic actions for stored observations: each car's own agent (training), or
        the aggregate mean of all agents (agent_of_env None: evaluation)."""
        x = torch.from_numpy(stored).to(self.device)
        outs = torch.stack([a.act(x) for a in self.agents])  # (K, N, 3)
        if agent_of_env is None or len(self.agents) == 1:
            return outs.mean(0).cpu().numpy() if agent_of_env is None else outs[0].cpu().numpy()
        idx = torch.from_numpy(agent_of_env).to(self.device)
        return outs[idx, torch.arange(x.shape[0], device=self.device)].cpu().numpy()

    def policy(self) -> Callable[[dict], np.ndarray]:
        """The aggregated deterministic policy on raw observations, for evaluation."""
        if self.cfg.actor_speed:
            return lambda obs: self.act(self.encode(obs["image"], obs["sensors"])).astype(np.float32)
        return lambda obs: self.act(self.encode(obs["image"])).astype(np.float32)  # the actor reads no sensors

    def update(self, ring, updates_done: int) -> dict[str, float]:
        out = {}
        for k, agent in enumerate(self.agents):
            b = ring.sample(self.cfg.batch_size)
            batch = {
                "obs": torch.from_numpy(b["obs"]).to(self.device),
                "actions": torch.from_numpy(b["actions"]).to(self.device),
                "rewards": torch.from_numpy(b["rewards"] * np.float32(self.cfg.reward_scale)).to(self.device),
                "next_obs": torch.from_numpy(b["next_obs"]).to(self.device),
                "terminated": torch.from_numpy(b["terminated"].astype(np.float32)).to(self.device),
            }
            stats = agent.update(batch, train_actor=updates_done >= self.cfg.critic_warmup_steps)
            if k == 0:
                out = stats
        return out

    def state_dict_all(self) -> dict:
        return {f"agent{k}": {"module": a.state_dict(), "actor_opt": a.actor_opt.state_dict(),
                              "critic_opt": a.critic_opt.state_dict(), "updates": a.updates}
                for k, a in enumerate(self.agents)}

    def load_state_dict_all(self, d: dict) -> None:
        for k, a in enumerate(self.agents):
            s = d[f"agent{k}"]
            a.load_state_dict(s["module"])
            a.actor_opt.load_state_dict(s["actor_opt"])
            a.critic_opt.load_state_dict(s["critic_opt"])
            a.updates = int(s["updates"])


def noise_scale(cfg: DDPGConfig, step: int) -> float:
    frac = min(1.0, step / max(1, cfg.noise_decay_steps))
    return cfg.noise_start + (cfg.noise_end - cfg.noise_start) * frac


class NStepAccumulator:
    """Turns each car's one-step transitions into n-step ones (the module doc says how episode
    ends are treated); with n = 1 it passes every transition through unchanged."""

    def __init__(self, n: int, gamma: float, num_envs: int):
        if n < 1:
            raise ValueError(f"n_step must be at least 1, got {n}")
        self.n = n
        self.discounts = gamma ** np.arange(n)
        self.pending: list[list[tuple]] = [[] for _ in range(num_envs)]
        """Per car, (obs, action, reward) of the steps not yet stored, oldest first."""

    def add(self, cars: np.ndarray, obs, actions, rewards, terminated, truncated, next_obs) -> tuple | None:
        """One step of the cars `cars` (row j of each array is car cars[j]). Returns what is
        ready to store, as the arrays (obs, actions, rewards, terminated, truncated, next_obs)
        of `ReplayRing.add_batch`, or None."""
        out = []
        for j, car in enumerate(cars):
            p = self.pending[car]
            p.append((obs[j], actions[j], float(rewards[j])))
            term, trunc = bool(terminated[j]), bool(truncated[j])
            if term:  # every pending step, with its remaining rewards: none bootstraps
                ready = len(p)
            else:
                ready = 1 if len(p) == self.n else 0
            for _ in range(ready):
                ret = float(np.dot(self.discounts[: len(p)], [r for _, _, r in p]))
                out.append((p[0][0], p[0][1], ret, term, trunc and len(p) == self.n, next_obs[j]))
                p.pop(0)
            if term or trunc:
                p.clear()
        if not out:
            return None
        o, a, r, te, tr, nx = zip(*out, strict=True)
        return (np.stack(o), np.stack(a), np.array(r, np.float32), np.array(te), np.array(tr), np.stack(nx))


class Collector:
    """Steps the training cars with the learner's actions plus OU noise and feeds the ring.
    Keeps per-episode statistics. Thread-safe enough for one collector thread and one learner:
    the learner only reads counters and appends nothing here."""

    def __init__(self, cfg: DDPGConfig, learner: Learner, ring, rng: np.random.Generator):
        self.cfg = cfg
        self.learner = learner
        self.ring = ring
        self.env = dirl.VecEnv(cfg.track, num_envs=cfg.num_envs, seed=cfg.seed, reward=cfg.reward,
                               max_steps=cfg.max_episode_steps * cfg.action_repeat, random_start=cfg.random_start,
                               image=True, image_size=cfg.image_size, action_repeat=cfg.action_repeat)
        obs, _ = self.env.reset(seed=cfg.seed)
        self.stored = learner.encode(obs["image"], obs["sensors"])
        self.noise = OUNoise(cfg.num_envs, cfg.ou_theta, cfg.ou_mu, cfg.ou_sigma, cfg.ou_dt * cfg.action_repeat, rng)
        self.agent_of_env = np.arange(cfg.num_envs) % len(learner.agents)
        self.ended = np.zeros(cfg.num_envs, bool)
        self.n_step = NStepAccumulator(cfg.n_step, cfg.gamma, cfg.num_envs)
        self.steps = 0
        self.ep_return = np.zeros(cfg.num_envs)
        self.ep_len = np.zeros(cfg.num_envs, int)
        self.ep_speed = np.zeros(cfg.num_envs)
        self.episodes: list[dict] = []
        self.tests: list[dict] = []
        """Greedy test drives so far (filled by `train_ddpg`)."""
        self.actor_lock = threading.Lock()
        self.step_lock = threading.Lock()
        self.i_speed = self.env.sensor_names.index("speedX")

    def step(self) -> None:
        with self.step_lock:
            self._step()

    def _step(self) -> None:
        cfg = self.cfg
        with self.actor_lock:
            a = self.learner.act(self.stored, self.agent_of_env)
        a = a + noise_scale(cfg, self.steps) * self.noise.sample()
        a = np.clip(a, dirl.envs.ACTION_LOW, dirl.envs.ACTION_HIGH).astype(np.float32)
        obs, r, term, trunc, info = self.env.step(a)
        with self.actor_lock:
            nxt = self.learner.encode(obs["image"], obs["sensors"])
        keep = ~self.ended  # the step after an episode end is the reset step: not a transition
        if keep.any():
            ready = self.n_step.add(np.flatnonzero(keep), self.stored[keep], a[keep], r[keep], term[keep],
                                    trunc[keep], nxt[keep])
            if ready is not None:
                self.ring.add_batch(*ready)
        self.steps += int(keep.sum())
        self.ep_return[keep] += r[keep]
        self.ep_len[keep] += 1
        self.ep_speed[keep] += obs["sensors"][keep, self.i_speed]
        done = (term | trunc) & keep
        for i in np.flatnonzero(done):
            self.episodes.append({
                "episode": len(self.episodes), "env_steps": self.steps, "return": float(self.ep_return[i]),
                "length": int(self.ep_len[i]), "distance_m": float(info["dist_raced"][i]),
                "laps": int(info["lap"][i]), "crashed": bool(info["crashed"][i]),
                "off_track": bool(info["off_track"][i]), "stalled": bool(info["stalled"][i]),
                "truncated": bool(trunc[i]),
                "mean_speed_kmh": float(self.ep_speed[i] / max(1, self.ep_len[i])),
            })
        self.ep_return[self.ended] = 0.0
        self.ep_len[self.ended] = 0
        self.ep_speed[self.ended] = 0.0
        self.noise.reset(self.ended)
        self.ended = term | trunc
        self.stored = nxt


def train_ddpg(cfg: DDPGConfig, il_net: ILNet | None, progress: Progress = _quiet,
               on_update: Callable[[int, dict], None] | None = None,
               should_stop: Callable[[], bool] = lambda: False,
               resume: dict | None = None,
               on_start: Callable[[Learner, Collector], None] | None = None,
               evaluate: Callable[[Learner], dict] | None = None) -> dict:
    """Trains until `total_steps` env steps (or `episodes` episodes). `evaluate(learner)` runs
    a greedy test drive every `eval_every_steps` env steps (in the learner's thread, so the
    weights do not change under it). Returns the learner, the ring, per-episode, per-update and
    per-test logs and throughput."""
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    device = pick_device(cfg.device)
    learner = Learner(cfg, il_net, device)
    ring = resume["ring"] if resume else dirl.ReplayRing(
        cfg.buffer_size, learner.obs_shape, np.uint8 if learner.stores_images else np.float32, seed=cfg.seed)
    if resume:
        learner.load_state_dict_all(resume["learner"])
    col = Collector(cfg, learner, ring, rng)
    eval_s = 0.0
    if resume:
        col.steps = int(resume["env_steps"])
        col.episodes = list(resume["episodes"])
        col.tests = list(resume.get("tests", []))
    evals = col.tests
    next_eval = (len(evals) * cfg.eval_every_steps) if cfg.eval_every_steps else None

    def maybe_evaluate(final: bool = False) -> None:
        nonlocal next_eval, eval_s
        if evaluate is None or next_eval is None or (col.steps < next_eval and not final):
            return
        if final and evals and evals[-1]["env_steps"] == col.steps:
            return
        te = time.perf_counter()
        ev = evaluate(learner)
        eval_s += time.perf_counter() - te
        evals.append({"test": len(evals), "env_steps": col.steps, "episodes": len(col.episodes),
                      "updates": updates, **ev})
        progress("test", evals[-1])
        next_eval = (col.steps // cfg.eval_every_steps + 1) * cfg.eval_every_steps
    if on_start is not None:
        on_start(learner, col)
    updates_log: list[dict] = []
    updates = sum(a.updates for a in learner.agents) // len(learner.agents)
    t0 = time.perf_counter()
    steps0 = col.steps
    stop = threading.Event()
    error: list[BaseException] = []

    def done() -> bool:
        return (col.steps >= cfg.total_steps or (cfg.episodes and len(col.episodes) >= cfg.episodes)
                or should_stop())

    def collect_loop():
        try:
            while not stop.is_set() and not done():
                # Stay at most a little ahead of the learner's update ratio.
                want = (col.steps - cfg.warmup_steps) * cfg.updates_per_step
                if col.steps > cfg.warmup_steps and updates < want - 4 * cfg.num_envs * max(1.0, cfg.updates_per_step):
                    time.sleep(0.001)
                    continue
                col.step()
        except BaseException as e:  # surfaced in the learner thread
            error.append(e)
            stop.set()

    maybe_evaluate()  # the initial policy, before any experience
    thread = None
    if cfg.threaded:
        thread = threading.Thread(target=collect_loop, name="dirl-collector", daemon=True)
        thread.start()
    last_report = 0.0
    while not done() and not stop.is_set():
        maybe_evaluate()
        if not cfg.threaded:
            col.step()
        ready = col.steps >= cfg.warmup_steps and len(ring) >= cfg.batch_size
        want = (col.steps - cfg.warmup_steps) * cfg.updates_per_step
        if ready and updates < want:
            with col.actor_lock:  # the collector never acts with half-updated weights
                stats = learner.update(ring, updates)
            updates += 1
            if updates % 50 == 0:
                row = {"update": updates, "env_steps": col.steps, **stats}
                updates_log.append(row)
                if on_update:
                    on_update(updates, row)
        elif cfg.threaded:
            time.sleep(0.0005)
        now = time.perf_counter()
        if now - last_report > 0.5:
            last_report = now
            recent = [e["return"] for e in col.episodes[-10:]]
            progress("ddpg", {"env_steps": col.steps, "of": cfg.total_steps, "episodes": len(col.episodes),
                              "recent_return": float(np.mean(recent)) if recent else float("nan"),
                              "sps": (col.steps - steps0) / max(1e-9, now - t0 - eval_s), "updates": updates})
    stop.set()
    if thread is not None:
        thread.join()
    if error:
        raise error[0]
    if not should_stop():
        maybe_evaluate(final=True)
    wall = time.perf_counter() - t0
    return {"learner": learner, "ring": ring, "episodes": col.episodes, "updates": updates_log, "evals": evals,
            "env_steps": col.steps, "wall_s": wall, "eval_s": eval_s,
            "env_steps_per_s": (col.steps - steps0) / max(wall - eval_s, 1e-9),
            "num_updates": updates}
