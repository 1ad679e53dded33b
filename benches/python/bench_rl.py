"""RL training throughput: environment steps per second *including learning* for each of the
DDPG family (dirl, amddpg, ddpg from pixels), side by side in the same run with the peer that
bounds them: the same 4 cars stepped with images and the IL network's actions but no learning.
The IL network is randomly initialised (throughput does not depend on its weights); test
drives are off.

    python benches/python/bench_rl.py [--steps 4000] [--algos dirl,amddpg,ddpg,ddpg-separate] [--threaded]

`ddpg-separate` is ddpg from pixels with an encoder each for the actor and the critic
(`pixel_encoder="separate"`); `ddpg` shares one (the default).
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

import dirl
from dirl.ddpg import DDPGConfig, train_ddpg
from dirl.nets import ILNet, flush_denormals


def collect_only(cfg: DDPGConfig, il_net: ILNet, steps: int) -> float:
    """Env steps/s of the collector's work alone: render, encode, act, step."""
    env = dirl.VecEnv(cfg.track, num_envs=cfg.num_envs, seed=0, random_start=True, image=True,
                      max_steps=cfg.max_episode_steps)
    obs, _ = env.reset(seed=0)
    done, t0 = 0, time.perf_counter()
    with torch.no_grad():
        while done < steps:
            a = il_net(torch.from_numpy(obs["image"])).numpy()
            obs, *_ = env.step(a.astype(np.float32))
            done += cfg.num_envs
    return done / (time.perf_counter() - t0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=4000, help="env steps a measurement (after 500 of warm-up)")
    p.add_argument("--algos", default="dirl,amddpg,ddpg,ddpg-separate")
    p.add_argument("--threaded", action=argparse.BooleanOptionalAction, default=True,
                   help="collect in a background thread while learning (dirl.train's default)")
    args = p.parse_args()
    flush_denormals()  # as dirl.train does
    torch.manual_seed(0)
    torch.set_num_threads(2)
    il_net = ILNet().eval()
    base = DDPGConfig(total_steps=args.steps + 500, warmup_steps=500, eval_every_steps=0, threaded=args.threaded,
                      critic_warmup_steps=0, tau=0.005)
    rows = [("collection only (IL actions, no learning)", collect_only(base, il_net, args.steps))]
    for name in args.algos.split(","):
        algo = name.removesuffix("-separate")
        cfg = dataclasses.replace(base, algo=algo, il_anchor=10.0 if algo == "dirl" else 0.0,
                                  pixel_encoder="separate" if name.endswith("-separate") else "shared")
        res = train_ddpg(cfg, il_net if algo != "ddpg" else None)
        rows.append((f"{name} (learning, {res['num_updates']} updates)", res["env_steps_per_s"]))
    print(f"{'what':<48} {'env steps/s':>12} {'vs collection':>14}")
    for name, sps in rows:
        print(f"{name:<48} {sps:>12.1f} {sps / rows[0][1]:>13.2f}x")


if __name__ == "__main__":
    main()
