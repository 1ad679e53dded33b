"""Imitation learning from images: the nine-layer CNN trained with MSE on expert labels, with
DAgger (Ross et al. 2011).

Round 0 lets the expert drive (beta = 1) and records `il.labels` (image, expert action) pairs.
Each later round k lets the current network drive, except that on each step each car executes
the expert's action with probability beta_k = beta0 * beta_decay ** (k - 1); the expert labels
every state visited; the new pairs join all earlier ones and the network is retrained on the
aggregate (warm-started). After each round the net drives from the start line and from the
first `eval.dagger_starts` selection starts (`evaluate.training_test`, at the labels' 20 ms); the
round kept is the best by `evaluate.selection_score`: fewer failures from those starts, then the
higher mean return over them. The test starts of the final evaluation play no part in the choice.

Affordances (`il.affordances` = w > 0): the features also feed a linear head trained to
predict `AFFORDANCES` of the labelled state (DeepDriving's "direct perception", Chen et al.
2015, as an auxiliary task): loss = mse(actions) + w mse(affordances). The policy is unchanged.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from dirl.learn.config import TrainConfig, to_dict
from dirl.learn.data import AFFORDANCES, collect, collect_env, save_il_dataset
from dirl.learn.evaluate import net_policy, selection_score, training_test
from dirl.learn.nets import ILNet, NetConfig, pick_device
from dirl.learn.split import save_il_checkpoint

Progress = Callable[[str, dict], None]


def _quiet(stage: str, stats: dict) -> None:
    pass


def beta_for_round(beta0: float, beta_decay: float, k: int) -> float:
    """The probability that a car executes the expert's action in round k."""
    return 1.0 if k == 0 else beta0 * beta_decay ** (k - 1)


def train(net: ILNet, images: np.ndarray, actions: np.ndarray, epochs: int, max_updates: int, batch_size: int,
          lr: float, device: torch.device, rng: np.random.Generator, affordances: np.ndarray | None = None,
          affordance_weight: float = 0.0, progress: Progress = _quiet) -> list[float]:
    """Fits `net` to (images, actions) with MSE for `epochs` epochs or `max_updates` steps
    (0: no cap), whichever comes first; returns each epoch's mean loss of the actions."""
    use_aff = net.affordance is not None and affordance_weight > 0
    if use_aff and (affordances is None or affordances.shape != (len(images), net.affordance.out_features)):
        raise ValueError(f"affordance targets must be ({len(images)}, {net.affordance.out_features}), "
                         f"got {None if affordances is None else affordances.shape}")
    net.train()
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    mse = nn.MSELoss()
    x_all, y_all = torch.from_numpy(images), torch.from_numpy(actions)
    aff_all = torch.from_numpy(affordances) if use_aff else None
    losses, updates, m = [], 0, len(images)
    for epoch in range(epochs):
        if max_updates and updates >= max_updates:
            break
        perm = rng.permutation(m)
        total = torch.zeros(())
        seen = 0
        for j in range(0, m, batch_size):
            if max_updates and updates >= max_updates:
                break
            updates += 1
            idx = torch.from_numpy(perm[j:j + batch_size])
            feats = net.perception(x_all[idx].to(device))
            loss = mse(net.action(feats), y_all[idx].to(device))
            full = loss + affordance_weight * mse(net.affordance(feats), aff_all[idx].to(device)) if use_aff else loss
            opt.zero_grad(set_to_none=True)
            full.backward()
            opt.step()
            total += loss.detach().cpu() * len(idx)
            seen += len(idx)
        losses.append(float(total) / max(1, seen))
        progress("train", {"epoch": epoch + 1, "of": epochs, "loss": losses[-1]})
    net.eval()
    return losses


def run_dagger(cfg: TrainConfig, out_dir: Path | None = None, progress: Progress = _quiet,
               rounds: int | None = None) -> dict:
    """Round 0 (the expert's demonstrations) then `il.dagger_rounds` DAgger rounds (`rounds`
    overrides). Returns the net of the round kept, the aggregate and a row per round."""
    il, run = cfg.il, cfg.run
    rounds = il.dagger_rounds if rounds is None else rounds
    torch.manual_seed(run.seed)
    rng = np.random.default_rng(run.seed)
    device = pick_device(run.device)
    net = ILNet(NetConfig(image_size=tuple(run.image_size), affordances=len(AFFORDANCES) if il.affordances > 0 else 0)).to(device)
    env = collect_env(cfg.train_tracks, il.num_envs, run.seed, run.reward, il.perturb, il.expert_speed, run.image_size,
                      il.visual_randomization)
    act = net_policy(net, device)
    images = np.zeros((0, 3, *run.image_size), np.uint8)
    actions = np.zeros((0, 3), np.float32)
    affordances = np.zeros((0, len(AFFORDANCES)), np.float32)
    rows, best, best_state = [], None, None
    for k in range(rounds + 1):
        beta = beta_for_round(il.beta0, il.beta_decay, k)
        progress("round", {"round": k, "beta": beta})
        imgs, acts, affs, cstats = collect(env, il.labels, beta, None if k == 0 else (lambda x: act({"image": x})),
                                           rng, progress)
        images, actions = np.concatenate([images, imgs]), np.concatenate([actions, acts])
        affordances = np.concatenate([affordances, affs])
        t0 = time.perf_counter()
        losses = train(net, images, actions, il.epochs, il.max_updates, il.batch_size, il.lr, device, rng,
                       affordances, il.affordances, progress)
        train_s = time.perf_counter() - t0
        ev = training_test(act, cfg.selection_tracks, reward=run.reward, starts=cfg.eval.dagger_starts, seconds=cfg.eval.seconds,
                           line_seconds=cfg.eval.lap_seconds, image_size=run.image_size)
        row = {"round": k, "beta": beta, "labels": len(actions), **cstats, "train_s": train_s, "loss": losses[-1],
               **{f"eval_{key}": v for key, v in ev.items() if key != "trajectory"}}
        rows.append(row)
        progress("round_done", row)
        if best is None or selection_score(ev) > best[0]:
            best = (selection_score(ev), k)
            best_state = {n: v.detach().clone() for n, v in net.state_dict().items()}
    net.load_state_dict(best_state)
    for r in rows:
        r["selected"] = r["round"] == best[1]
    if out_dir is not None:
        out_dir = Path(out_dir)
        save_il_dataset(out_dir / "dataset.npz", images, actions, affordances, cfg.train_tracks, run.seed)
        save_il_checkpoint(out_dir / "il.pt", net, {"il": to_dict(il), "run": to_dict(run)}, rows)
    return {"net": net, "images": images, "actions": actions, "affordances": affordances, "rounds": rows,
            "device": str(device), "selected_round": best[1]}


__all__ = ["run_dagger", "train", "beta_for_round"]
