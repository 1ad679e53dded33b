"""What a DIRL run's critic says about the actions: dQ/da along a fixed drive.

Loads `<run>/rl/latest.pt` (or `--checkpoint`), drives the run's IL policy from the start line
(the same states for every run of one IL policy), and at each step evaluates the run's critic
at the run's actor's action: Q and its gradient with respect to steer, throttle and brake,
averaged in curves (d1 <= 10 m), approaching them (10-50 m) and on straights (> 50 m). eq7
should make the throttle gradient negative in and before curves; a critic that only learned
which actions go with which states (tiny exploration) gives gradients of one sign everywhere.

    python scripts/critic_gradients.py runs/<run> [--steps 300]
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from dirl.learn.evaluate import Starts, eq7_zones, net_policy, rollout


def main() -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    from reward_zones import run_from_command_line

    def arguments(p):
        p.add_argument("--steps", type=int, default=300, help="actions of the drive")
        return lambda a: None if a.steps >= 1 else f"--steps must be at least 1, got {a.steps}"
    args, learner, il, cfg = run_from_command_line(__doc__.splitlines()[0], arguments)
    agent = learner.agent
    critic = agent.critic.one  # DIRL has one actor-critic pair
    il_act = net_policy(il)
    rows = []

    def probe_then_il(obs: dict, env) -> np.ndarray:
        """The run's critic at the run's actor's action in this state; the IL policy drives on."""
        x = torch.from_numpy(learner.encode(obs["image"], obs["sensors"]))
        with torch.no_grad():
            a = agent.act(x)[0]
        a.requires_grad_(True)
        q = critic(agent.critic_encoder(x), a)
        (grad,) = torch.autograd.grad(q.sum(), a)
        s, names = obs["sensors"][0], env.sensor_names
        rows.append((s[names.index("speedX")], s[names.index("d1")], q.item(), *grad[0].tolist(), *a.detach()[0].tolist()))
        return il_act(obs, env)

    rollout(cfg.run.track, probe_then_il, Starts.line(), reward=cfg.run.reward, steps=args.steps,
            action_repeat=cfg.rl.action_repeat, laps=None, horizons=(), image_size=cfg.run.image_size, record=False)
    r = np.array(rows)
    print(f"{args.run.name} ({cfg.run.reward}), {len(r)} states of the IL policy's drive")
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
