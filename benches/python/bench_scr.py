"""Throughput of the SCR server (dirl.scr) in lockstep with a Python client on localhost.

    python benches/python/bench_scr.py [--ticks 3000] [--repeats 3] [--track PATH]

The server runs as its own process (`python -m dirl.scr`, as a TORCS user would start it); the
client is a plain-socket SCR client in this process that parses every message (float() of every
value, as snakeoil does) and drives with steer-to-centre. Measured: ticks per second with and
without --vision, next to a bare `VecEnv(num_envs=1).step` loop (same image setting) in this
process, so the protocol's cost shows as a ratio. Prints a markdown table (medians).
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import socket
import statistics
import subprocess
import sys
import time

import numpy as np

import dirl

FIELD = re.compile(rb"\(([^()]*)\)")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def parse(data: bytes) -> dict:
    out = {}
    for body in FIELD.findall(data):
        name, *vals = body.split(b" ")
        out[name.decode()] = [float(v) for v in vals]
    return out


def client_run(port: int, ticks: int) -> tuple[float, int]:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(10)
    addr = ("127.0.0.1", port)
    for _ in range(100):  # the server process may still be starting
        sock.sendto(
            b"SCR(init -90 -75 -60 -45 -30 -20 -15 -10 -5 0 5 10 15 20 30 45 60 75 90)", addr
        )
        try:
            sock.settimeout(0.5)
            if sock.recvfrom(131072)[0].startswith(b"***identified***"):
                break
        except TimeoutError:
            continue
    else:
        raise RuntimeError("server did not answer the handshake")
    sock.settimeout(10)
    size = 0
    n = 0
    t0 = time.perf_counter()
    while True:
        data = sock.recvfrom(131072)[0]
        if data.startswith(b"***"):
            break
        s = parse(data)
        size = max(size, len(data))
        steer = s["angle"][0] * 2.5 - s["trackPos"][0] * 0.6
        accel = 1.0 if s["speedX"][0] < 100 else 0.0
        g = 1 if s["rpm"][0] < 7000 or s["gear"][0] < 1 else int(s["gear"][0]) + 1
        sock.sendto(
            b"(accel %.3f)(brake 0)(gear %d)(steer %.4f)(clutch 0)(meta 0)"
            % (accel, min(g, 6), steer),
            addr,
        )
        n += 1
    dt = time.perf_counter() - t0
    sock.close()
    return n / dt, size


def server_rate(track: str, ticks: int, vision: bool) -> tuple[float, int]:
    port = free_port()
    cmd = [
        sys.executable,
        "-m",
        "dirl.scr",
        "--track",
        track,
        "--port",
        str(port),
        "--max-steps",
        str(ticks),
    ]
    if vision:
        cmd.append("--vision")
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        return client_run(port, ticks)
    finally:
        p.wait(timeout=30)


def bare_rate(track, ticks: int, vision: bool) -> float:
    env = dirl.VecEnv(track, num_envs=1, seed=0, max_steps=2**31 - 1, image=vision)
    env.reset(seed=0)
    a = np.array([[0.0, 0.5, 0.0]], np.float32)
    t0 = time.perf_counter()
    for _ in range(ticks):
        obs, *_ = env.step(a)
        s = obs["sensors"][0].tolist()  # noqa: F841 (what any Python user does with it)
    return ticks / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--track",
        default=str(
            os.path.join(
                os.path.dirname(__file__), "..", "..", "..", "shared", "tracks", "g-track-1.xml"
            )
        ),
    )
    a = ap.parse_args()
    track = a.track if os.path.exists(a.track) else dirl.DEFAULT_TRACK
    print(
        f"# {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, track {track}, "
        f"{a.ticks} ticks a run, medians of {a.repeats}; "
        f"DIRL_RENDER_BACKEND={os.environ.get('DIRL_RENDER_BACKEND', 'auto')}"
    )
    print(
        "| mode | SCR lockstep ticks/s | bare VecEnv(1) steps/s | ratio | largest message (bytes) |"
    )
    print("|---|---:|---:|---:|---:|")
    for vision in (False, True):
        srv, bare, size = [], [], 0
        for _ in range(a.repeats):  # in turns, the machine is noisy
            r, sz = server_rate(track, a.ticks, vision)
            srv.append(r)
            size = max(size, sz)
            bare.append(bare_rate(track, a.ticks, vision))
        ms, mb = statistics.median(srv), statistics.median(bare)
        print(
            f"| {'vision (64x64 img)' if vision else 'sensors only'} | {ms:,.0f} | {mb:,.0f} | "
            f"{ms / mb:.2f} | {size:,} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
