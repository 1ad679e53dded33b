"""The IL network on the CPU with dirl's ELU (`dirl.learn.nets.ELU`) against `torch.nn.ELU`, the
same weights, interleaved in one process: the forward pass of the batches a rollout and the
collectors infer, an IL gradient step, and (`--track`) one policy's evaluation drives end to end.

    python benches/python/bench_nets.py [--threads 1] [--repeats 5] [--track aalborg --checkpoint RUN/il/il.pt]

Prints medians over the repeats and the ratio nn.ELU / dirl's ELU (above 1: dirl's is faster).
The network is randomly initialised unless `--checkpoint` names an IL checkpoint (the passes'
time does not depend on the weights; an evaluation's does, through how far the policy drives)."""
from __future__ import annotations

import argparse
import copy
import statistics
import time

import numpy as np
import torch

from dirl.learn import nets


def with_torch_elu(net: torch.nn.Module) -> torch.nn.Module:
    """A copy of `net` with every dirl ELU replaced by torch.nn.ELU."""
    out = copy.deepcopy(net)
    for mod in out.modules():
        for name, child in mod.named_children():
            if isinstance(child, nets.ELU):
                setattr(mod, name, torch.nn.ELU())
    return out


def timed(fn, n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n


def forward(net, batch: int):
    x = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (batch, 3, 64, 64), dtype=np.uint8))

    def go():
        with torch.no_grad():
            net(x)
    return go


def train_step(net, batch: int):
    x = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (batch, 3, 64, 64), dtype=np.uint8))
    opt = torch.optim.Adam(net.parameters(), 1e-4)

    def go():
        opt.zero_grad()
        net(x).square().mean().backward()
        opt.step()
    return go


def evaluation(net, track: str):
    from dirl.learn.evaluate import evaluate_policy, net_policy

    return lambda: evaluate_policy(net_policy(net), track, starts=16)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--threads", type=int, default=1, help="PyTorch threads")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--track", default="", help="also time one evaluation (16 test starts, 5 lap drives) on this track")
    ap.add_argument("--checkpoint", default="", help="an IL checkpoint (il.pt) to time instead of random weights")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    if args.checkpoint:
        from dirl.learn.split import load_il_checkpoint

        ours = load_il_checkpoint(args.checkpoint)[0].eval()
    else:
        ours = nets.ILNet().eval()
    theirs = with_torch_elu(ours)
    x = torch.from_numpy(np.random.default_rng(1).integers(0, 256, (64, 3, 64, 64), dtype=np.uint8))
    with torch.no_grad():
        diff = (ours(x) - theirs(x)).abs().max().item()
    print(f"threads {args.threads}; largest difference of the two nets' actions on 64 images: {diff:.1e}")
    cases = [(f"forward, batch {b}", forward, b, n) for b, n in ((1, 200), (5, 100), (16, 50), (32, 30))]
    cases += [(f"IL gradient step, batch {b}", train_step, b, n) for b, n in ((64, 10), (256, 3))]
    if args.track:
        cases.append((f"evaluation on {args.track} (16 starts, 5 laps)", evaluation, args.track, 1))
    print("| case | torch.nn.ELU | dirl ELU | ratio |\n|---|---:|---:|---:|")
    for label, make, arg, n in cases:
        times = {"torch": [], "dirl": []}
        fns = {"torch": make(theirs if make is not train_step else copy.deepcopy(theirs).train(), arg),
               "dirl": make(ours if make is not train_step else copy.deepcopy(ours).train(), arg)}
        for fn in fns.values():
            fn()  # warm-up
        for _ in range(args.repeats):
            for k, fn in fns.items():
                times[k].append(timed(fn, n))
        a, b = statistics.median(times["torch"]), statistics.median(times["dirl"])
        unit, s = ("s", 1.0) if a > 1 else ("ms", 1e3)
        print(f"| {label} | {a * s:.2f} {unit} | {b * s:.2f} {unit} | {a / b:.2f}x |", flush=True)


if __name__ == "__main__":
    main()
