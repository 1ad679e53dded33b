"""The split: the trained IL network becomes a perception network (the encoder the RL stage
reads images with) and an action network (the actor DIRL starts from). `il.pt` holds the two
parts as two state dicts, so the split is what is saved, and loading it is the split.

    ILNet(x) == ActionNet(PerceptionNet(x))            (exactly: the same modules)
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from dirl.learn.nets import ILNet, NetConfig
from dirl.learn.storage import load_checkpoint, save_checkpoint

FORMAT = "dirl-il-checkpoint-1"


def save_il_checkpoint(path: Path, net: ILNet, il_config: dict, rounds: list[dict]) -> None:
    """Both parts of the IL net (and its affordance head, if any), the shapes and the IL options."""
    clean = [{k: (float(v) if isinstance(v, (np.floating, float)) else v) for k, v in r.items()} for r in rounds]
    ck = {"format": FORMAT, "net_config": net.cfg.to_dict(), "perception": net.perception.state_dict(),
          "action": net.action.state_dict(), "il_config": il_config, "rounds": clean}
    if net.affordance is not None:
        ck["affordance"] = net.affordance.state_dict()
    save_checkpoint(path, ck)


def load_il_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> tuple[ILNet, dict]:
    """The IL net (perception + action parts) and the checkpoint's other contents."""
    ck = load_checkpoint(path, map_location=device)
    if ck.get("format") != FORMAT:
        raise ValueError(f"{path}: not a dirl IL checkpoint (format {ck.get('format')!r})")
    net = ILNet(NetConfig.from_dict(ck["net_config"]))
    net.perception.load_state_dict(ck["perception"])
    net.action.load_state_dict(ck["action"])
    if net.affordance is not None:
        if "affordance" not in ck:
            raise ValueError(f"{path}: its net_config has an affordance head but the checkpoint holds no weights for it")
        net.affordance.load_state_dict(ck["affordance"])
    return net.to(device).eval(), ck
