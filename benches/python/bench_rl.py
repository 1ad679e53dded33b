"""RL training throughput: environment steps per second *including learning*, for the default
config of each algorithm of the DDPG family (dirl, amddpg, ddpg from pixels), beside the peer
that bounds them (the same cars stepped with images and the IL network's actions, no learning)
and beside the learner of an earlier commit, run in the same process tree on the same machine.

    python benches/python/bench_rl.py [--steps 6000] [--algos dirl,amddpg,ddpg] [--baseline REV]

`--baseline REV` (default 389181e, the learner before the redesign: 4 cars, one update of 32 a
step): `git archive REV` of python/ and benches/ into a temporary folder, this build's
`dirl._core` copied beside it, and REV's own benches/python/bench_rl.py run there in a
subprocess. The IL network is randomly initialised (throughput does not depend on its weights);
test drives are off; the actor learns from the first update (no critic warm-up).
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def collect_only(num_envs: int, seconds: float = 4.0) -> float:
    """Env steps/s of the collector's work alone: render, encode, act, step."""
    import torch

    import dirl
    from dirl.learn.nets import ILNet

    net = ILNet().eval()
    env = dirl.VecEnv("dirl-speedway", num_envs=num_envs, seed=0, random_start=True, image=True, max_steps=1500)
    obs, _ = env.reset(seed=0)
    done, t0 = 0, time.perf_counter()
    with torch.no_grad():
        while time.perf_counter() - t0 < seconds:
            obs, *_ = env.step(net(torch.from_numpy(obs["image"])).numpy())
            done += num_envs
    return done / (time.perf_counter() - t0)


def current(algo: str, steps: int, threaded: bool) -> tuple[float, int]:
    from dirl.learn.config import TrainConfig, from_dict
    from dirl.learn.nets import ILNet
    from dirl.learn.rl.loop import make_state, train_rl

    cfg = from_dict(TrainConfig, {"run": {"algo": algo, "threaded": threaded},
                                  "rl": {"steps": steps + 500, "warmup_steps": 500, "critic_warmup": 0},
                                  "eval": {"every": 0}})
    st = make_state(cfg, ILNet().eval() if algo != "ddpg" else None)
    res = train_rl(cfg, st)
    return res["env_steps_per_s"], res["num_updates"]


def baseline(rev: str, algos: list[str], steps: int, threaded: bool) -> dict[str, float]:
    """REV's learner, each algorithm's env steps/s, from REV's own bench in a subprocess."""
    import dirl._core as core

    tmp = Path(tempfile.mkdtemp(prefix="dirl-baseline-"))
    try:
        tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "python", "benches"], check=True,
                             capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tmp)], input=tar, check=True)
        shutil.copy(core.__file__, tmp / "python" / "dirl" / Path(core.__file__).name)
        env = {**os.environ, "PYTHONPATH": str(tmp / "python")}
        out = subprocess.run([sys.executable, str(tmp / "benches" / "python" / "bench_rl.py"), "--steps", str(steps),
                              "--algos", ",".join(algos), "--threaded" if threaded else "--no-threaded"],
                             env=env, cwd=tmp, capture_output=True, text=True, check=True).stdout
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    found = {}
    for line in out.splitlines():
        if m := re.match(r"(\S+) \(learning, \d+ updates\)\s+([\d.]+)", line.strip()):
            found[m.group(1)] = float(m.group(2))
    return found


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=6000, help="env steps a measurement (after 500 of warm-up)")
    p.add_argument("--baseline-steps", type=int, default=2000, help="env steps of a baseline measurement")
    p.add_argument("--algos", default="dirl,amddpg,ddpg")
    p.add_argument("--baseline", default="389181e", help="git revision of the learner to compare with ('' for none)")
    p.add_argument("--threaded", action=argparse.BooleanOptionalAction, default=True)
    args = p.parse_args()
    import torch

    from dirl.learn.config import RLConfig
    from dirl.learn.nets import flush_denormals

    flush_denormals()  # as dirl.train does
    torch.manual_seed(0)
    torch.set_num_threads(os.cpu_count() or 1)
    algos = args.algos.split(",")
    old = baseline(args.baseline, algos, args.baseline_steps, args.threaded) if args.baseline else {}
    rl = RLConfig()
    rows = [(f"collection only ({rl.num_envs} cars, IL actions, no learning)", collect_only(rl.num_envs), None)]
    for algo in algos:
        sps, updates = current(algo, args.steps, args.threaded)
        rows.append((f"{algo} ({updates} updates of {rl.batch_size})", sps, old.get(algo)))
    print(f"{os.cpu_count()} CPUs, torch {torch.__version__}, {rl.num_envs} cars, batch {rl.batch_size}, "
          f"{rl.updates_per_step:g} updates a step; baseline {args.baseline or 'none'}")
    print(f"{'what':<56} {'env steps/s':>12} {'vs collection':>14} {'baseline':>10} {'vs baseline':>12}")
    for name, sps, base in rows:
        b = f"{base:>10.1f} {sps / base:>11.2f}x" if base else f"{'':>10} {'':>12}"
        print(f"{name:<56} {sps:>12.1f} {sps / rows[0][1]:>13.2f}x {b}")


if __name__ == "__main__":
    main()
