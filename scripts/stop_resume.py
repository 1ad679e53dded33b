"""Stop and resume a rendering process (not in CI; docs/reliability.md has the latest figures).

A child process steps a batch of cars with camera images; this one stops it (SIGSTOP, as Ctrl-Z
or a debugger would) for longer than the renderer waits for a batch, resumes it (SIGCONT), and
repeats. The child must render on after every resume and exit 0. A renderer that timed a batch
by wall time would report "waiting for the device: The requested Wait timed out" after a stop
that fell inside a wait.

    python scripts/stop_resume.py                      # 3 stops of 125 s, 128 cars at 128x128
    python scripts/stop_resume.py --stops 1 --seconds 10 --cars 8

Large batches make it likely that a stop falls inside a wait. Exits with the child's status.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

CHILD = r"""
import sys, time
import numpy as np
import dirl
cars, side, seconds = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3])
env = dirl.VecEnv("dirl-speedway", num_envs=cars, image=True, image_size=(side, side))
env.reset(seed=0)
action = np.tile(np.array([0.0, 0.5, 0.0], np.float32), (cars, 1))
end, steps = time.monotonic() + seconds, 0
while time.monotonic() < end:
    env.step(action)
    steps += 1
print(f"child: {steps} steps of {cars} cars, rendered on after every resume", flush=True)
"""


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--stops", type=int, default=3, help="how many times to stop the child (default 3)")
    p.add_argument("--seconds", type=float, default=125.0, help="how long each stop lasts (default 125)")
    p.add_argument("--cars", type=int, default=128, help="cars in the child's batch (default 128)")
    p.add_argument("--side", type=int, default=128, help="image side in pixels (default 128)")
    p.add_argument("--between", type=float, default=15.0, help="seconds of rendering between stops (default 15)")
    args = p.parse_args()
    run_for = 30 + args.stops * (args.seconds + args.between) + 30
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(args.cars), str(args.side), str(run_for)])
    time.sleep(30)
    for i in range(args.stops):
        if child.poll() is not None:
            break
        os.kill(child.pid, signal.SIGSTOP)
        print(f"stop {i + 1} of {args.stops} at {time.strftime('%H:%M:%S')}, for {args.seconds:g} s", flush=True)
        time.sleep(args.seconds)
        os.kill(child.pid, signal.SIGCONT)
        time.sleep(args.between)
    rc = child.wait()
    print(f"child exited with {rc}")
    return rc


if __name__ == "__main__":
    sys.exit(main())
