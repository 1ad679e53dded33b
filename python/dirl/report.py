"""Plots (PNG, matplotlib) and the markdown report of a run folder.

- `learning_curve.png`: average reward per episode against episodes (the paper's Figure 11),
  one line per algorithm.
- `return_300.png`: IL against DIRL, return over the first 300 steps, per track (Figure 12).
- `trajectories.png`: the driven paths over an overhead map of the track (Figure 13).
- `speed_map.png`: speed along the lap, coloured on the map.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import dirl  # noqa: E402


def read_csv(path: Path) -> list[dict]:
    if not Path(path).is_file():
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def write_csv(path: Path, rows: list[dict]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def smooth(y: np.ndarray, k: int = 10) -> np.ndarray:
    if len(y) < 2:
        return y
    k = max(1, min(k, len(y)))
    c = np.cumsum(np.insert(y, 0, 0.0))
    out = np.empty_like(y, dtype=float)
    for i in range(len(y)):
        lo = max(0, i - k + 1)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def plot_learning_curves(curves: dict[str, list[dict]], path: Path, title: str = "") -> Path:
    """curves: algo -> episode rows (with `return` and `length`)."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for algo, rows in curves.items():
        if not rows:
            continue
        r = np.array([float(x["return"]) / max(1, int(x["length"])) for x in rows])
        ax.plot(np.arange(1, len(r) + 1), smooth(r), label=algo)
    ax.set_xlabel("training episode")
    ax.set_ylabel("average reward per step (smoothed)")
    ax.set_title(title or "learning curves")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_return_300(values: dict[str, dict[str, float]], path: Path) -> Path:
    """values: track -> {policy: return over the first 300 steps}."""
    tracks = list(values)
    policies = sorted({p for v in values.values() for p in v})
    fig, ax = plt.subplots(figsize=(max(5, 2 + 1.8 * len(tracks)), 4))
    w = 0.8 / max(1, len(policies))
    for j, p in enumerate(policies):
        ax.bar(np.arange(len(tracks)) + j * w, [values[t].get(p, np.nan) for t in tracks], w, label=p)
    ax.set_xticks(np.arange(len(tracks)) + w * (len(policies) - 1) / 2, tracks)
    ax.set_ylabel("return over the first 300 steps")
    ax.legend()
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _track_outline(ax, track: dirl.Track) -> None:
    c = track.centerline(2.0)
    xy = np.vstack([c[:, :2], c[:1, :2]])
    d = np.diff(xy, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], 1)
    n /= np.linalg.norm(n, axis=1, keepdims=True) + 1e-12
    half = track.width / 2
    for sgn in (1, -1):
        e = xy[:-1] + sgn * half * n
        ax.plot(e[:, 0], e[:, 1], color="0.55", lw=0.8)
    ax.plot(xy[:, 0], xy[:, 1], color="0.8", lw=0.5, ls="--")


def plot_trajectories(track: dirl.Track, trajs: dict[str, np.ndarray], path: Path) -> Path:
    """trajs: policy -> (T, >=2) array of x, y."""
    fig, ax = plt.subplots(figsize=(6, 6))
    _track_outline(ax, track)
    for name, t in trajs.items():
        if len(t):
            ax.plot(t[:, 0], t[:, 1], lw=1.2, label=name)
            ax.plot(t[-1, 0], t[-1, 1], "x", color=ax.lines[-1].get_color())
    ax.set_aspect("equal")
    ax.set_title(f"trajectories on {track.name}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_speed_map(track: dirl.Track, traj: np.ndarray, path: Path, title: str = "") -> Path:
    """traj: (T, >=3) x, y, speed km/h."""
    fig, ax = plt.subplots(figsize=(6.5, 6))
    _track_outline(ax, track)
    if len(traj):
        sc = ax.scatter(traj[:, 0], traj[:, 1], c=traj[:, 2], s=3, cmap="viridis")
        fig.colorbar(sc, ax=ax, label="speed (km/h)")
    ax.set_aspect("equal")
    ax.set_title(title or f"speed along the lap, {track.name}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def table(rows: list[dict], cols: list[str]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.1f}" if abs(v) >= 10 else f"{v:.3g}"
        return str(v)

    out = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |")
    return "\n".join(out)


def save_json(path: Path, obj) -> None:
    def conv(o):
        if isinstance(o, (np.floating, np.integer)):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        raise TypeError(type(o))

    Path(path).write_text(json.dumps(obj, indent=2, default=conv))
