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


def write_report(cfg, run: Path, il_rounds, rl_res, evals, wall: dict, first_lap_test) -> dict:
    """A run folder's summary.json, eval.json, trajectories.npz, report.md and plots."""
    from dirl.learn.config import to_dict

    algo, track_name = cfg.run.algo, cfg.run.track
    rows = []
    for (t, name), ev in evals.items():
        rows.append({"track": t, "policy": name, "training episodes": len(rl_res["episodes"]) if (rl_res and name != "il") else 0,
                     "test steps": ev["steps"], "total reward": ev["return"], "return (300 steps)": ev["return_300"],
                     "return (3000 steps)": ev["return_3000"],
                     "return (300 steps, random starts)": ev.get("return_300_starts", float("nan")),
                     "failures (random starts)": ev.get("fails_starts", 0),
                     "distance (m)": ev["distance_m"], "lap time (s)": ev["lap_time_s"],
                     "avg speed (km/h)": ev["avg_speed_kmh"], "mean abs(trackPos)": ev["mean_abs_trackpos"],
                     "km/h in curves": ev["speed_curves_kmh"], "km/h on straights": ev["speed_straights_kmh"],
                     "abs(trackPos) in curves": ev["abs_trackpos_curves"],
                     "track completed": "yes" if ev["laps"] >= 1 else f"no ({ev['failure']})"})
    plots = []
    if rl_res:
        plots.append(plot_learning_curves({algo: rl_res["episodes"]}, run / "learning_curve.png",
                                          f"{algo} on {track_name}, reward {cfg.run.reward}"))
    r300: dict = {}
    for (t, name), ev in evals.items():
        r300.setdefault(t, {})[name] = ev["return_300"]
    plots.append(plot_return_300(r300, run / "return_300.png"))
    track = dirl.load_track(track_name)
    trajs = {name: ev["trajectory"] for (t, name), ev in evals.items() if t == track_name}
    plots.append(plot_trajectories(track, trajs, run / "trajectories.png"))
    main = trajs.get(algo) if algo in trajs else next(iter(trajs.values()))
    plots.append(plot_speed_map(track, main, run / "speed_map.png"))
    summary = {"config": to_dict(cfg), "evaluation": rows, "timing_s": wall, "il_rounds": il_rounds,
               "rl": None if not rl_res else {"env_steps": rl_res["env_steps"], "episodes": len(rl_res["episodes"]),
                                               "env_steps_per_s": rl_res["env_steps_per_s"], "wall_s": rl_res["wall_s"],
                                               "updates": rl_res["num_updates"],
                                               "first_lap_test": first_lap_test(rl_res["evals"]), "tests": rl_res["evals"]}}
    save_json(run / "summary.json", summary)
    np.savez(run / "trajectories.npz", **trajs)
    save_json(run / "eval.json", {f"{t}|{n}": {k: v for k, v in ev.items() if k != "trajectory"} for (t, n), ev in evals.items()})
    cols = ["track", "policy", "training episodes", "test steps", "total reward", "return (300 steps)",
            "return (3000 steps)", *(["return (300 steps, random starts)", "failures (random starts)"] if cfg.eval.starts else []),
            "distance (m)", "lap time (s)", "avg speed (km/h)", "mean abs(trackPos)",
            "km/h in curves", "km/h on straights", "abs(trackPos) in curves", "track completed"]
    k = cfg.rl.action_repeat
    md = [f"# {algo} on {track_name} (reward {cfg.run.reward}, seed {cfg.run.seed})", ""]
    if k > 1:
        md += [f"Action repeat {k}: a step is one action held for {k} x 20 ms; "
               "every step count and the 300- and 3000-step returns count actions.", ""]
    md += ["## Test episodes (the paper's Table 7)", "", table(rows, cols), ""]
    if cfg.eval.starts:
        md += [f"Random starts: the mean 300-step return of {cfg.eval.starts} drives from random points of the track "
               "(on the axis, at rest; the same points for every run), each counted up to its failure; every other "
               "figure is the one test drive from the start line.", ""]
    if il_rounds:
        md += ["## IL rounds (DAgger)", "", table(il_rounds, ["round", "beta", "labels", "loss", "eval_distance_m",
                                                               "eval_laps", "eval_lap_time_s", "eval_return_300",
                                                               "eval_failure", "selected"]), "",
               "The IL policy used afterwards is the selected round's (a lap first, then the shorter lap time or the "
               "longer distance, then the 300-step return).", ""]
    if rl_res:
        fl = first_lap_test(rl_res["evals"])
        md += [f"RL: {rl_res['env_steps']} env steps, {len(rl_res['episodes'])} episodes, {rl_res['num_updates']} updates, "
               f"{rl_res['env_steps_per_s']:.0f} env steps/s including learning (test drives excluded, "
               f"{rl_res['eval_s']:.0f} s). First completed lap of a greedy test drive: "
               + (f"after {fl['episodes']} training episodes ({fl['env_steps']} env steps)." if fl else "none."), "",
               "## Greedy test drives during training", "",
               table(rl_res["evals"], ["env_steps", "episodes", "distance_m", "laps", "lap_time_s", "return_300",
                                       "return_3000", "avg_speed_kmh", "failure"]), ""]
    md += ["## Timing", "", table([{"stage": s, "seconds": v} for s, v in wall.items()], ["stage", "seconds"]), ""]
    md += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    (run / "report.md").write_text("\n".join(md) + "\n")
    return summary
