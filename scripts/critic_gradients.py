"""What a DDPG-family run's critic says about the actions: dQ/da along a fixed drive.

Loads `<run>/rl/latest.pt` (or `--checkpoint`), drives the run's IL policy from the start line
(the same states for every run of one IL policy), and at each step evaluates the run's critic
at the run's actor's action: Q and its gradient with respect to steer, throttle and brake,
averaged in curves (d1 <= 10 m), approaching them (10-50 m) and on straights (> 50 m). eq7
should make the throttle gradient negative in and before curves; a critic that only learned
which actions go with which states (tiny exploration) gives gradients of one sign everywhere.

    python scripts/critic_gradients.py runs/<run> [--steps 300]
"""
from __future__ import annotations

import numpy as np
import torch

import dirl
from dirl.il import eq7_zones
from dirl.train import dirl_run_from_command_line


def main() -> None:
    args, learner, il, cfg = dirl_run_from_command_line(__doc__.splitlines()[0], "actions of the drive")
    agent = learner.agents[0]
    env = dirl.VecEnv(cfg.track, num_envs=1, seed=0, reward=cfg.reward, action_repeat=cfg.action_repeat,
                      max_steps=10**6)
    obs, _ = env.reset(seed=0)
    i_v, i_d1 = env.sensor_names.index("speedX"), env.sensor_names.index("d1")
    rows = []
    for _ in range(args.steps):
        x = torch.from_numpy(learner.encode(obs["image"], obs["sensors"]))
        a = agent.act(x).detach().requires_grad_(True)
        q = agent.critic(agent.critic_encoder(x), a)
        (grad,) = torch.autograd.grad(q.sum(), a)
        rows.append((obs["sensors"][0, i_v], obs["sensors"][0, i_d1], q.item(), *grad[0].tolist(), *a.detach()[0].tolist()))
        with torch.no_grad():
            il_action = il(torch.from_numpy(obs["image"])).numpy()
        obs, _, term, _, _ = env.step(il_action)
        if term[0]:
            break
    r = np.array(rows)
    print(f"{args.run.name} ({cfg.reward}), {len(r)} states of the IL policy's drive")
    print("| zone | states | km/h | Q | dQ/dsteer | dQ/dthrottle | dQ/dbrake | share dQ/dthrottle < 0 | actor throttle | actor brake |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    zones = eq7_zones(r[:, 1])
    for name, m in (("curve (d1 <= 10)", zones["curve"]), ("approach (10-50)", zones["approach"]),
                    ("straight (> 50)", zones["straight"])):
        if m.any():
            z = r[m].mean(0)
            print(f"| {name} | {m.sum()} | {z[0]:.1f} | {z[2]:,.0f} | {z[3]:.0f} | {z[4]:.0f} | {z[5]:.0f} | "
                  f"{np.mean(r[m, 4] < 0):.2f} | {z[7]:.2f} | {z[8]:.2f} |")


if __name__ == "__main__":
    main()
