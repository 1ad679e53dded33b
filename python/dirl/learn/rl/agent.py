"""The DDPG agent: K actor-critic pairs on encoded observations, updated as one computation.

K = 1 is DDPG (and DIRL, which differs only in where its actor starts); K > 1 are AMDDPG's
sub-policies, each with its own actor, critic, targets and share of the batch. The update, for
a batch of (s, a, R, s', terminated) with R the sum of n discounted rewards:

    y       = R + gamma^n (1 - terminated) Q'(s', mu'(s'))        (truncations bootstrap)
    critic  : minimise mean (Q(s, a) - y)^2
    actor   : minimise -mean Q(s, mu(s))                           (il_anchor = 0), or
              -mean Q(s, mu(s)) / mean |Q| + w mean(sum_d c_d (mu_d(s) - mu_IL_d(s))^2) / 3
    targets : theta' <- (1 - tau) theta' + tau theta

`critic_encoder` maps what the ring stores to the critic's input (identity for stored
features; a PerceptionNet for DDPG from pixels); `actor_encoder` to the actor's (None: the
actor reads the critic encoder's features, detached, and only the critic's loss trains that
encoder, DrQ-v2's form).
"""
from __future__ import annotations

import copy

import torch
from torch import nn

from dirl.learn.nets import Critic, Ensemble


def adam(groups: list[dict]) -> torch.optim.Adam:
    """Adam with the fused kernel (one kernel over all parameters; CPU and CUDA)."""
    groups = [g for g in groups if g["params"]]
    try:
        return torch.optim.Adam(groups, fused=True)
    except (RuntimeError, TypeError, ValueError):  # a device without the fused kernel
        return torch.optim.Adam(groups, foreach=True)


def _trainable(m: nn.Module | None) -> list[nn.Parameter]:
    return [] if m is None else [p for p in m.parameters() if p.requires_grad]


class DDPG(nn.Module):
    def __init__(self, actors: list[nn.Module], critic_dim: int, *, gamma: float, n_step: int, tau: float,
                 actor_lr: float, critic_lr: float, critic_hidden: int = 256, critic_encoder: nn.Module | None = None,
                 actor_encoder: nn.Module | None = None, shared_encoder: bool = False, actor_encoder_lr: float | None = None,
                 anchor: nn.Module | None = None, il_anchor: float = 0.0, il_anchor_dims=(1.0, 1.0, 1.0)):
        super().__init__()
        if shared_encoder and actor_encoder is not None:
            raise ValueError("a shared encoder is the critic's: pass no actor_encoder")
        self.k = len(actors)
        self.discount = gamma ** n_step
        self.tau = tau
        self.shared_encoder = shared_encoder
        self.actor = Ensemble(actors)
        self.critic = Ensemble([Critic(critic_dim, 3, critic_hidden) for _ in actors])
        self.critic_encoder = critic_encoder or nn.Identity()
        self.actor_encoder = None if shared_encoder else (actor_encoder or nn.Identity())
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.critic_encoder_target = copy.deepcopy(self.critic_encoder).requires_grad_(False)
        self.actor_encoder_target = None if shared_encoder else copy.deepcopy(self.actor_encoder).requires_grad_(False)
        self.anchor = anchor.requires_grad_(False) if anchor is not None else None
        """The frozen IL policy (on what the ring stores) the actor is pulled towards, or None."""
        self.il_anchor = il_anchor
        self.register_buffer("anchor_dims", torch.as_tensor(il_anchor_dims, dtype=torch.float32))
        self.actor_params = _trainable(self.actor) + _trainable(self.actor_encoder)
        self.actor_opt = adam([{"params": _trainable(self.actor), "lr": actor_lr},
                               {"params": _trainable(self.actor_encoder), "lr": actor_encoder_lr or actor_lr}])
        self.critic_opt = adam([{"params": _trainable(self.critic) + _trainable(self.critic_encoder), "lr": critic_lr}])
        self._pairs = {"actor": self._target_pairs(("actor", "actor_encoder")),
                       "critic": self._target_pairs(("critic", "critic_encoder"))}
        self.updates = 0

    def _target_pairs(self, names) -> tuple[list, list]:
        targets, sources = [], []
        for n in names:
            src, tgt = getattr(self, n), getattr(self, f"{n}_target")
            if src is None:
                continue
            for t, s in zip(tgt.parameters(), src.parameters(), strict=True):
                if s.requires_grad:
                    targets.append(t)
                    sources.append(s)
        return targets, sources

    def actor_features(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic_encoder(obs) if self.shared_encoder else self.actor_encoder(obs)

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """(K, M, 3): every member's action for each of M stored observations."""
        f = self.actor_features(obs)
        return self.actor(f.unsqueeze(0).expand(self.k, *f.shape))

    def _soft_update(self, which: str) -> None:
        targets, sources = self._pairs[which]
        if targets:
            torch._foreach_lerp_(targets, sources, self.tau)

    def update(self, obs, actions, rewards, next_obs, terminated, train_actor: bool = True) -> dict[str, torch.Tensor]:
        """One update on a batch of K x B transitions (member k learns from rows k B ... (k + 1) B - 1).
        Returns detached statistics (tensors: reading them is left to the caller, off the hot path)."""
        k, b = self.k, len(rewards) // self.k
        split = lambda x: x.reshape(k, b, *x.shape[1:])  # noqa: E731
        with torch.no_grad():
            f_next = split(self.critic_encoder_target(next_obs))
            fa_next = f_next if self.shared_encoder else split(self.actor_encoder_target(next_obs))
            y = split(rewards) + self.discount * (1.0 - split(terminated)) * self.critic_target(f_next, self.actor_target(fa_next))
        f = split(self.critic_encoder(obs))
        q = self.critic(f, split(actions))
        critic_loss = ((q - y) ** 2).mean(1).sum()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        self._soft_update("critic")
        stats = {"critic_loss": critic_loss.detach() / k, "q": q.detach().mean()}
        if train_actor:
            fa = f.detach() if self.shared_encoder else split(self.actor_encoder(obs))
            mu = self.actor(fa)
            q_mu = self.critic(f.detach(), mu)
            if self.anchor is None:
                actor_loss = -q_mu.mean(1).sum()
            else:
                with torch.no_grad():
                    mu_il = split(self.anchor(obs))
                    q_size = q_mu.abs().mean(1).clamp_min(1e-6)
                pull = ((mu - mu_il) ** 2 * self.anchor_dims).mean(dim=(1, 2))
                actor_loss = (-q_mu.mean(1) / q_size + self.il_anchor * pull).sum()
                stats["il_pull"] = pull.detach().mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self.actor_params)
            self.actor_opt.step()
            self._soft_update("actor")
            stats["actor_loss"] = actor_loss.detach() / k
        self.updates += 1
        return stats

    def full_state(self) -> dict:
        return {"module": self.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "updates": self.updates}

    def load_full_state(self, d: dict) -> None:
        self.load_state_dict(d["module"])
        self.actor_opt.load_state_dict(d["actor_opt"])
        self.critic_opt.load_state_dict(d["critic_opt"])
        self.updates = int(d["updates"])
