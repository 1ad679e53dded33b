"""The algorithms of the paper's comparison, each a `DDPG` agent built differently, and what
the replay ring stores for it.

- `dirl`: the IL checkpoint's `PerceptionNet` is the encoder (frozen; with `rl.encoder_lr` > 0
  a copy is fine-tuned with the actor and the ring stores images); the actor is the IL
  `ActionNet`, with its weights; the critic starts random; optionally the IL anchor.
- `ddpg-features`: the same frozen IL encoder, a random actor (the value of the actor's
  initialisation, alone).
- `ddpg`: the paper's "traditional DDPG": the same networks from random initialisation, trained
  end to end from images (`rl.pixel_encoder`: one encoder trained by the critic and read by the
  actor, or one each).
- `amddpg`: aggregated multi-DDPG: K sub-policies on the frozen IL encoder's features, random
  actors, each with its own share of the cars, trained from one replay; the aggregate policy's
  action is the mean of theirs.

With `rl.critic_sensors` (`TrainConfig.critic_sees_sensors`) the stored observation is the
features followed by `CRITIC_SENSORS`, scaled: the critic reads all of it, the actor only the
features.
"""
from __future__ import annotations

import copy
from typing import Callable

import numpy as np
import torch
from torch import nn

import dirl
from dirl.learn.config import FROZEN_ENCODER_ALGOS, TrainConfig
from dirl.learn.nets import ActionNet, ILNet, PerceptionNet
from dirl.learn.rl.agent import DDPG

#: What an asymmetric critic sees besides the features (`rl.critic_sensors`): SCR sensors and
#: the factor that brings each to about [-1, 1] (range finders and d1 to [0, 2]).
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
        # contiguous: the actor's matrix product then takes the same kernel, and gives the same
        # bits, as on features stored alone (a strided view can round differently)
        return x[:, : self.n].contiguous()


def build_agent(cfg: TrainConfig, il_net: ILNet | None) -> tuple[DDPG, nn.Module | None, int]:
    """(agent, frozen encoder or None when the ring stores images, floats a stored observation
    holds when it stores features)."""
    algo, rl, net_cfg = cfg.run.algo, cfg.rl, (il_net.cfg if il_net is not None else None)
    if algo in FROZEN_ENCODER_ALGOS and il_net is None:
        raise ValueError(f"algo {algo} needs an IL stage (its perception network)")
    fdim = net_cfg.feature_dim if net_cfg else 50
    sensors = cfg.critic_sees_sensors
    sdim = fdim + (len(CRITIC_SENSORS) if sensors else 0)
    common = dict(gamma=rl.gamma, n_step=rl.n_step, tau=rl.tau, actor_lr=rl.actor_lr, critic_lr=rl.critic_lr,
                  critic_hidden=rl.critic_hidden)
    features = FirstColumns(fdim) if sensors else None
    frozen = None
    if algo in FROZEN_ENCODER_ALGOS:
        frozen = copy.deepcopy(il_net.perception).eval().requires_grad_(False)
    if algo == "dirl":
        actor = copy.deepcopy(il_net.action)
        anchor = None
        if rl.encoder_lr > 0:  # the ring stores images; the actor's encoder learns, the critic's too
            anchor = copy.deepcopy(nn.Sequential(il_net.perception, il_net.action)) if rl.il_anchor > 0 else None
            agent = DDPG([actor], fdim, **common, critic_encoder=copy.deepcopy(il_net.perception),
                         actor_encoder=copy.deepcopy(il_net.perception), actor_encoder_lr=rl.encoder_lr,
                         anchor=anchor, il_anchor=rl.il_anchor, il_anchor_dims=rl.il_anchor_dims)
            return agent, None, sdim
        if rl.il_anchor > 0:
            anchor = copy.deepcopy(il_net.action)
            anchor = nn.Sequential(FirstColumns(fdim), anchor) if sensors else anchor
        agent = DDPG([actor], sdim, **common, actor_encoder=features, anchor=anchor, il_anchor=rl.il_anchor,
                     il_anchor_dims=rl.il_anchor_dims)
    elif algo in ("ddpg-features", "amddpg"):
        k = rl.amddpg_k if algo == "amddpg" else 1
        agent = DDPG([ActionNet(net_cfg) for _ in range(k)], sdim, **common, actor_encoder=features)
    elif algo == "ddpg":
        net_cfg = dirl_net_config(cfg)
        if rl.pixel_encoder == "shared":
            agent = DDPG([ActionNet(net_cfg)], fdim, **common, critic_encoder=PerceptionNet(net_cfg), shared_encoder=True)
        else:
            agent = DDPG([ActionNet(net_cfg)], fdim, **common, critic_encoder=PerceptionNet(net_cfg),
                         actor_encoder=PerceptionNet(net_cfg))
    else:
        raise ValueError(f"algo {algo!r} has no RL stage")
    return agent, frozen, sdim


def dirl_net_config(cfg: TrainConfig):
    from dirl.learn.nets import NetConfig

    return NetConfig(image_size=tuple(cfg.run.image_size))


class Learner:
    """An algorithm's agent, the frozen encoder (if any) and what the ring stores: features
    (with the critic's sensors), or images."""

    def __init__(self, cfg: TrainConfig, il_net: ILNet | None, device: torch.device):
        self.cfg = cfg
        self.device = device
        self.agent, self.encoder, self.stored_dim = build_agent(cfg, il_net)
        self.agent.to(device)
        if self.encoder is not None:
            self.encoder.to(device)
        self.stores_images = self.encoder is None
        self.sensor_columns = self.sensor_scale = None
        if cfg.critic_sees_sensors:
            self.sensor_columns = np.array([dirl.SENSOR_NAMES.index(k) for k in CRITIC_SENSORS])
            self.sensor_scale = np.array(list(CRITIC_SENSORS.values()), np.float32)
        self._sample = None
        self.published: tuple[int, list[torch.Tensor]] = (0, [])

    @property
    def obs_shape(self) -> tuple[int, ...]:
        return (3, *self.cfg.run.image_size) if self.stores_images else (self.stored_dim,)

    @torch.no_grad()
    def encode(self, images: np.ndarray, sensors: np.ndarray | None = None) -> np.ndarray:
        """What the ring stores for these observations: the images, or the frozen encoder's
        features followed (with `critic_sensors`) by the scaled sensors (zeros without them:
        the actor never reads those columns)."""
        if self.stores_images:
            return images
        feats = self.encoder(torch.from_numpy(images).to(self.device)).cpu().numpy()
        if self.sensor_columns is None:
            return feats
        extra = np.zeros((len(feats), len(self.sensor_columns)), np.float32)
        if sensors is not None:
            extra[:] = np.nan_to_num(sensors[:, self.sensor_columns] * self.sensor_scale)
        return np.concatenate([feats, extra], axis=1)

    def update(self, ring, train_actor: bool) -> dict[str, torch.Tensor]:
        """One update of every member, each on its own `batch_size` transitions from `ring`."""
        rl = self.cfg.rl
        self._sample = b = ring.sample(rl.batch_size * self.agent.k, out=self._sample)
        dev = self.device
        t = lambda x: torch.from_numpy(x).to(dev, non_blocking=True)  # noqa: E731
        stats = self.agent.update(t(b["obs"]), t(b["actions"]), t(b["rewards"]) * rl.reward_scale, t(b["next_obs"]),
                                  t(b["terminated"]).to(torch.float32), train_actor=train_actor)
        self.publish()
        return stats

    # The collector acts with its own copy of the actor, refreshed from what the learner
    # publishes after each update: it never waits for the learner, nor reads half-updated weights.
    def acting_modules(self) -> nn.ModuleList:
        a = self.agent
        return nn.ModuleList([a.actor, a.critic_encoder if a.shared_encoder else a.actor_encoder])

    def publish(self) -> None:
        params = [p.detach().clone() for p in self.acting_modules().parameters() if p.requires_grad]
        self.published = (self.published[0] + 1, params)

    def actor_copy(self) -> "ActingCopy":
        return ActingCopy(self)

    @torch.no_grad()
    def act(self, stored: np.ndarray, member_of_car: np.ndarray | None = None) -> np.ndarray:
        return act_with(self.agent, self.device, stored, member_of_car)

    def policy(self) -> Callable[[dict, object], np.ndarray]:
        """The aggregated deterministic policy on raw observations (images only), for evaluation."""
        from dirl.learn.evaluate import per_car

        return per_car(lambda obs, env=None: self.act(self.encode(obs["image"])))

    def state(self) -> dict:
        return self.agent.full_state()

    def load_state(self, d: dict) -> None:
        self.agent.load_full_state(d)
        self.publish()


@torch.no_grad()
def act_with(agent: DDPG, device, stored: np.ndarray, member_of_car: np.ndarray | None) -> np.ndarray:
    """Each car's member's action (training), or the mean of the members' (None: evaluation)."""
    outs = agent.act(torch.from_numpy(stored).to(device))  # (K, N, 3)
    if member_of_car is None:
        return outs.mean(0).cpu().numpy()
    return outs[torch.from_numpy(member_of_car), torch.arange(outs.shape[1])].cpu().numpy()


class ActingCopy:
    """The collector's copy of the learner's actor (and its encoder, when that learns)."""

    def __init__(self, learner: Learner):
        self.learner = learner
        self.device = learner.device
        self.agent = copy.deepcopy(learner.agent)  # only its acting modules are used and refreshed
        self.params = [p for p in Learner.acting_modules(self).parameters() if p.requires_grad]
        self.version = 0

    def acting_modules(self) -> nn.ModuleList:
        return Learner.acting_modules(self)

    @torch.no_grad()
    def refresh(self) -> None:
        version, params = self.learner.published
        if version != self.version and params:
            torch._foreach_copy_(self.params, params)
            self.version = version

    def act(self, stored: np.ndarray, member_of_car: np.ndarray | None = None) -> np.ndarray:
        self.refresh()
        return act_with(self.agent, self.device, stored, member_of_car)
