"""The expert on every track of Debian's torcs-data: does it lap from the start line?

For each track (default: every `<category>/<name>/<name>.xml` under
/usr/share/games/torcs/tracks; or the tracks named, built-in names, installed names or files)
one car (image=False, default physics, `--expert-speed`) starts on the start line, at rest,
and the expert drives until it completes a lap (info `lap` >= 1) or its episode ends:
terminated (off the road, a barrier, backwards, a stall) or truncated (`max_steps`, set from the
track's length at `--min-kmh`). Prints one row per track: the lap time and average speed, or
where and why the episode ended (distance raced, distFromStart, trackPos, speedX, angle, the
flags of info, the curve there), then a summary.

    python scripts/expert_all_tracks.py [TRACK ...] [--expert-speed 1.0] [--jobs 2] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import dirl

TORCS_TRACKS = Path("/usr/share/games/torcs/tracks")
FLAGS = ("crashed", "off_track", "backwards", "stalled")


def torcs_track_files(root: Path = TORCS_TRACKS) -> list[Path]:
    """Every `<category>/<name>/<name>.xml` under `root`, sorted."""
    return sorted(p for p in root.glob("*/*/*.xml") if p.stem == p.parent.name)


def max_steps_for(length: float, min_kmh: float) -> int:
    """Control steps (20 ms) of a lap of `length` m at `min_kmh`, plus 10 s to pull away."""
    return int(length / (min_kmh / 3.6) / 0.02) + 500


def curve_at(track, s: float) -> str:
    """The centre line at `s`: "straight" or "left/right R m" (and the banking, if any)."""
    *_, k, bank = track.pose_at(s)
    kind = "straight" if abs(k) < 1e-6 else f"{'left' if k > 0 else 'right'} R {1 / abs(k):.0f} m"
    return kind + (f", bank {math.degrees(bank):.1f} deg" if abs(bank) > 1e-3 else "")


def expert_lap(track, expert_speed: float = 1.0, min_kmh: float = 40.0) -> dict:
    """Drives one lap of `track` (a name or path) with the expert; returns what happened."""
    env = dirl.VecEnv(str(track), num_envs=1, seed=0, image=False, threads=1, expert_speed=expert_speed,
                      max_steps=max_steps_for(dirl.load_track(track).length, min_kmh))
    env.reset(seed=0)
    names = env.sensor_names
    col = {n: names.index(n) for n in ("distFromStart", "trackPos", "speedX", "angle")}
    length = env.track.length
    top = 0.0
    while True:
        obs, _, term, trunc, info = env.step(env.expert_actions())
        x = obs["sensors"][0]
        top = max(top, float(x[col["speedX"]]))
        if info["lap"][0] >= 1:
            lap_time = float(info["lap_time"][0])
            return {"ok": True, "length": length, "lap_time": lap_time, "avg_kmh": length / lap_time * 3.6,
                    "top_kmh": top}
        if term[0] or trunc[0]:
            s = float(x[col["distFromStart"]])
            why = [f for f in FLAGS if info[f][0]] or (["truncated"] if trunc[0] else ["terminated"])
            return {"ok": False, "length": length, "why": "+".join(why), "dist_raced": float(info["dist_raced"][0]),
                    "s": s, "trackPos": float(x[col["trackPos"]]), "speedX": float(x[col["speedX"]]),
                    "angle": float(x[col["angle"]]), "time": float(info["steps"][0]) * 0.02,
                    "where": curve_at(env.track, s)}


def label(track: str | Path) -> str:
    p = Path(track)
    return f"{p.parent.parent.name}/{p.stem}" if p.suffix == ".xml" and p.stem == p.parent.name else p.stem


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tracks", nargs="*", help="track names or files (default: every torcs-data track)")
    ap.add_argument("--expert-speed", type=float, default=1.0)
    ap.add_argument("--min-kmh", type=float, default=40.0, help="max_steps: the track's length at this speed")
    ap.add_argument("--jobs", type=int, default=2, help="tracks driven at once (threads)")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    args = ap.parse_args()
    tracks = args.tracks or [str(p) for p in torcs_track_files()]
    if not tracks:
        raise SystemExit(f"no tracks: torcs-data is not installed under {TORCS_TRACKS}")
    t0 = time.perf_counter()
    with ThreadPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(lambda t: expert_lap(t, args.expert_speed, args.min_kmh), tracks))
    print(f"{'track':20s} {'length m':>9s} {'lap s':>8s} {'avg km/h':>9s} {'top km/h':>9s}  result")
    for t, r in zip(tracks, rows, strict=True):
        r["track"] = label(t)
        if r["ok"]:
            print(f"{r['track']:20s} {r['length']:9.1f} {r['lap_time']:8.2f} {r['avg_kmh']:9.1f} {r['top_kmh']:9.1f}  lap")
        else:
            print(f"{r['track']:20s} {r['length']:9.1f} {'-':>8s} {'-':>9s} {'-':>9s}  {r['why']} after {r['time']:.1f} s, "
                  f"{r['dist_raced']:.0f} m raced, at {r['s']:.0f} m ({r['where']}): trackPos {r['trackPos']:+.2f}, "
                  f"speedX {r['speedX']:.0f} km/h, angle {r['angle']:+.2f} rad")
    laps = [r for r in rows if r["ok"]]
    print(f"\n{len(laps)} of {len(rows)} tracks lapped ({time.perf_counter() - t0:.0f} s)")
    if laps:
        slow = min(laps, key=lambda r: r["avg_kmh"])
        fast = max(laps, key=lambda r: r["avg_kmh"])
        print(f"slowest: {slow['track']} {slow['avg_kmh']:.1f} km/h; fastest: {fast['track']} {fast['avg_kmh']:.1f} km/h")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
