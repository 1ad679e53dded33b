"""`python -m dirl.view`: a driver drives a lap and the camera's frames are recorded: the
expert, or a trained policy of a run folder.

    python -m dirl.view --track g-track-1 --out lap.gif [--grid frames.png] [--overhead map.png]
    python -m dirl.view --track /path/to/track.xml --appearance-seed 7
    python -m dirl.view --track dirl-technical --visual-randomization [STRENGTH]
    python -m dirl.view --run runs/<run> --policy dirl --out dirl.gif

`--run RUN --policy il|dirl|dirl-final` drives a run folder's IL policy (its il.pt, at 20 ms a
step), its RL policy (rl/best.pt, the test drive chosen on the selection starts; rl/latest.pt
in a run without test drives) or the RL actor at the end of training (rl/latest.pt), at the
run's action repeat, on the run's track unless `--track` names another; `dirl` stands for the
run's RL algorithm (ddpg, amddpg, ...). This needs the `learn` extra (torch).

`--track` takes any track: a built-in or installed TORCS name (`dirl.list_tracks()`) or a
track file. The colours are the fixed look (the surfaces the track file names) unless
`--appearance-seed N` draws them from seed N (the `appearance_seed` domain randomisation).
`--visual-randomization` turns on the per-car, per-episode randomisation of colours,
brightness, sky, light and camera height and pitch (`visual_randomization`; strength 1, or
the number given, in (0, 1]); `--seed` picks the look.

Writes an animated GIF of what the car's camera sees (and an MP4 next to it when `ffmpeg` is
installed), a PNG grid of frames, and an overhead view of the track with the driven path.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
from pathlib import Path

import numpy as np

import dirl


def record(track: str, steps: int, every: int, size: int | tuple[int, int], seed: int = 0, appearance_seed: int | None = None,
           visual_randomization: float | None = None, act=None, action_repeat: int = 1):
    """A lap from the start line (`dirl.learn.evaluate.rollout`, which needs no torch) by `act`
    (default: the expert): every `every`-th camera frame, the driven path and the track."""
    from dirl.learn.evaluate import rollout
    from dirl.learn.yardstick import expert

    frames = []

    def keep(t, obs, env):
        if (t - 1) % every == 0:
            frames.append(obs["image"][0].transpose(1, 2, 0).copy())
    size = (size, size) if isinstance(size, int) else tuple(size)
    drives = rollout(track, act or expert, steps=steps, laps=1, horizons=(), image_size=size, on_step=keep,
                     action_repeat=action_repeat,
                     env_options={"appearance_seed": appearance_seed, "visual_randomization": visual_randomization,
                                  "seed": seed})
    return frames, drives.trajectories[0][:, :2], dirl.load_track(track), drives.row(0)


POLICIES = ("il", "dirl", "dirl-final")


def run_policy(run: Path, policy: str):
    """(act, action repeat, track, image size) of a run folder's `policy` (one of POLICIES)."""
    from dirl.learn.config import saved_config
    from dirl.learn.pipeline import il_file_for, policy_from_files

    cfg = saved_config(run)
    il_path = il_file_for(cfg, run)
    il_file = il_path if il_path.is_file() else None
    if policy == "il":
        if il_file is None:
            raise SystemExit(f"--policy il: {run} has no IL policy ({il_path} is missing)")
        return policy_from_files(cfg, il_file), 1, cfg.run.track, cfg.run.image_size
    ck = run / "rl" / ("best.pt" if policy == "dirl" and (run / "rl" / "best.pt").is_file() else "latest.pt")
    if not ck.is_file():
        raise SystemExit(f"--policy {policy}: {run} has no {ck.relative_to(run)} (a run of {cfg.run.algo})")
    return policy_from_files(cfg, il_file, ck), cfg.rl.action_repeat, cfg.run.track, cfg.run.image_size


def save_gif(frames, path: Path, scale: int, fps: int) -> None:
    from PIL import Image

    imgs = [Image.fromarray(f).resize((f.shape[1] * scale, f.shape[0] * scale), Image.NEAREST) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0)


def save_mp4(frames, path: Path, scale: int, fps: int) -> bool:
    ffmpeg = shutil.which("ffmpeg")
    if ffmpeg is None:
        return False
    h, w = frames[0].shape[:2]
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{w}x{h}",
           "-r", str(fps), "-i", "-", "-vf", f"scale={w * scale}:{h * scale}:flags=neighbor",
           "-pix_fmt", "yuv420p", str(path)]
    subprocess.run(cmd, input=b"".join(f.tobytes() for f in frames), check=True)
    return True


def save_grid(frames, path: Path, n: int = 16) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pick = [frames[int(i)] for i in np.linspace(0, len(frames) - 1, min(n, len(frames)))]
    cols = 4
    rows = (len(pick) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(2 * cols, 2 * rows))
    for ax in np.ravel(axes):
        ax.axis("off")
    for ax, f in zip(np.ravel(axes), pick, strict=False):  # the grid may have spare cells
        ax.imshow(f, interpolation="nearest")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dirl.view", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--track", default="", help=f"track name or TORCS track file (default: the run's, else {dirl.DEFAULT_TRACK})")
    p.add_argument("--run", default="", help="a run folder of python -m dirl.train: drive its --policy")
    p.add_argument("--policy", choices=POLICIES, default="dirl", help="with --run: il, dirl (rl/best.pt) or dirl-final (rl/latest.pt)")
    p.add_argument("--appearance-seed", type=int, default=None, metavar="N",
                   help="randomise the colours and light from seed N (default: the fixed look)")
    p.add_argument("--visual-randomization", type=float, nargs="?", const=1.0, default=None, metavar="STRENGTH",
                   help="per-car visual randomisation (colours, sky, light, camera jitter) at STRENGTH in (0, 1] "
                        "(default when given: 1; off without it)")
    p.add_argument("--seed", type=int, default=0, help="the env's seed (the randomised look is drawn from it)")
    p.add_argument("--out", default="lap.gif", help="animated GIF of the camera's frames")
    p.add_argument("--grid", default="", help="PNG grid of frames (default: <out>_grid.png)")
    p.add_argument("--overhead", default="", help="PNG overhead map with the path (default: <out>_map.png)")
    p.add_argument("--steps", type=int, default=6000, help="longest drive (actions)")
    p.add_argument("--every", type=int, default=5, help="keep one frame every N actions")
    p.add_argument("--size", type=int, default=64, help="image size (pixels; a run's policy sees the run's)")
    p.add_argument("--scale", type=int, default=3, help="upscaling of the GIF")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    act, k, track_name, size = None, 1, a.track or dirl.DEFAULT_TRACK, (a.size, a.size)
    who = "expert"
    if a.run:
        act, k, run_track, size = run_policy(Path(a.run), a.policy)
        track_name, who = a.track or run_track, a.policy
    frames, path, track, row = record(track_name, a.steps, a.every, size, seed=a.seed, appearance_seed=a.appearance_seed,
                                      visual_randomization=a.visual_randomization, act=act, action_repeat=k)
    fps = max(1, round(50 / (a.every * k)))
    save_gif(frames, out, a.scale, fps)
    mp4 = out.with_suffix(".mp4")
    made_mp4 = save_mp4(frames, mp4, a.scale, fps)
    grid = Path(a.grid or out.with_name(out.stem + "_grid.png"))
    save_grid(frames, grid)
    from dirl.learn.report import plot_trajectories

    overhead = Path(a.overhead or out.with_name(out.stem + "_map.png"))
    plot_trajectories(track, {who: path}, overhead)
    print(f"{who} on {track.name}: {row['distance_m']:.0f} m, laps {row['laps']}, {row['failure']}; "
          f"{len(frames)} frames -> {out}" + (f", {mp4}" if made_mp4 else " (no ffmpeg: no MP4)") + f"; {grid}; {overhead}")


if __name__ == "__main__":
    main()
