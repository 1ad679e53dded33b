"""`python -m dirl.experiments paper --quick`, serial against `--ray` (a Ray started on this
machine, every core, `--ray-cpus` a run), back to back in one invocation, each in a fresh
study folder and a subprocess of its own; prints both wall times, the ratio and each run's
time on Ray (runs.json).

    python benches/python/bench_ray.py [--tracks a,b,c] [--algos ...] [--ray-cpus 1] [--order serial,ray]

The defaults are those of `paper --quick` (its three tracks, every algorithm, one IL seed).
The serial study uses every core for PyTorch in each run; on Ray each run has `--ray-cpus`
CPUs and as many threads, so that several runs share the machine.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def study(args: list[str], out: Path) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "dirl.experiments", "paper", "--quick", "--seeds", "1", "--no-progress",
                        "--out", str(out), *args], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"the study failed ({' '.join(args)}):\n{r.stderr[-3000:]}")
    return wall


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tracks", default="", help="paper's --tracks (default: its own)")
    p.add_argument("--algos", default="", help="paper's --algos (default: every algorithm)")
    p.add_argument("--ray-cpus", type=float, default=1.0, help="CPUs (and PyTorch threads) a run declares on Ray")
    p.add_argument("--order", default="serial,ray", help="which study runs first")
    a = p.parse_args()
    common = [*(["--tracks", a.tracks] if a.tracks else []), *(["--algos", a.algos] if a.algos else [])]
    cpu = next((ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                if ln.startswith("model name")), platform.processor()) if Path("/proc/cpuinfo").is_file() else platform.processor()
    print(f"machine: {os.cpu_count()} CPUs ({cpu}); load average before: {os.getloadavg()[0]:.2f}", flush=True)
    walls, per_run = {}, []
    with tempfile.TemporaryDirectory() as tmp:
        for which in a.order.split(","):
            extra = ["--ray", "--ray-cpus", f"{a.ray_cpus:g}"] if which == "ray" else []
            walls[which] = study(common + extra, Path(tmp) / which)
            print(f"{which}: {walls[which]:.1f} s (load average {os.getloadavg()[0]:.2f})", flush=True)
            if which == "ray":
                per_run = json.loads((Path(tmp) / which / "runs.json").read_text())
    print(f"serial / ray: {walls['serial'] / walls['ray']:.2f}x")
    if per_run:
        print("runs on Ray (s): " + ", ".join(f"{o['name']} {o['wall_s']:.0f}" for o in per_run))


if __name__ == "__main__":
    main()
