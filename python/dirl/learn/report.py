"""Plots (PNG, matplotlib), the camera clip (GIF) and the markdown report of a run folder.

- `learning_curve.png`: average reward per episode against episodes (the paper's Figure 11),
  one line per algorithm.
- `test_starts_map.png`: overhead maps of the IL baseline and the trained policy from the test
  starts, coloured by speed, with a cross where a drive failed.
- `camera_<policy>.gif`: what the trained policy's camera sees from the start line.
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


def plot_test_starts_map(track: dirl.Track, drives: dict[str, tuple[list[np.ndarray], np.ndarray]], path: Path) -> Path:
    """drives: policy -> (per drive a trajectory (T, >=3: x, y, speed km/h), per drive whether
    it failed); one map per policy, each drive coloured by speed, a red cross where it failed,
    a dot where it started."""
    names = [n for n, (trajs, _) in drives.items() if trajs]
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 5.2), squeeze=False)
    vmax = max((float(t[:, 2].max()) for trajs, _ in drives.values() for t in trajs if len(t)), default=1.0)
    for ax, name in zip(axes[0], names, strict=True):
        trajs, failed = drives[name]
        failed = np.asarray(failed, bool)
        _track_outline(ax, track)
        sc = None
        for t, f in zip(trajs, failed, strict=True):
            if len(t):
                sc = ax.scatter(t[:, 0], t[:, 1], c=t[:, 2], s=1.5, cmap="viridis", vmin=0, vmax=vmax)
                ax.plot(t[0, 0], t[0, 1], "o", ms=2.5, color="k")
                if f:
                    ax.plot(t[-1, 0], t[-1, 1], "x", ms=7, mew=2, color="red")
        ax.set_aspect("equal")
        ax.set_title(f"{name}: {int(failed.sum())} of {len(failed)} test starts failed")
        ax.set_xticks([])
        ax.set_yticks([])
        if sc is not None:
            fig.colorbar(sc, ax=ax, label="speed (km/h)", shrink=0.8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def camera_clip(act, track, path: Path, action_repeat: int = 1, image_size=(64, 64), seconds: float = 16.0,
                every_s: float = 0.1) -> Path:
    """A GIF of the camera images a policy drives on from the start line, `seconds` long."""
    from dirl.learn.evaluate import CONTROL_DT, actions_in, rollout
    from dirl.view import save_gif

    every = max(1, round(every_s / (CONTROL_DT * action_repeat)))
    frames = []

    def keep(t, obs, env):
        if (t - 1) % every == 0:
            frames.append(obs["image"][0].transpose(1, 2, 0).copy())
    rollout(track, act, steps=actions_in(seconds, action_repeat), action_repeat=action_repeat, laps=None, horizons=(),
            image_size=image_size, record=False, on_step=keep)
    save_gif(frames, path, 3, max(1, round(1 / every_s)))
    return path


def ci_text(d: dict, digits: int = 0) -> str:
    """A paired difference (`evaluate.paired_difference`, `pooled_difference`) as "mean [low, high]"."""
    f = f"+,.{digits}f"
    return f"{d['mean']:{f}} [{d['ci95'][0]:{f}}, {d['ci95'][1]:{f}}]"


def row_ci_text(r: dict) -> str:
    """An evaluation row's paired difference to its baseline (`paired_mean`, `paired_ci95`) by
    `ci_text`; "(baseline)" for the baseline's row, "" for a row compared with nothing."""
    if "paired_mean" not in r:
        return "(baseline)" if "vs" not in r else ""
    return ci_text({"mean": r["paired_mean"], "ci95": r["paired_ci95"]})


def evaluation_rows(track: str, res: dict) -> list[dict]:
    """The report's rows of one track's `pipeline.evaluate_stage` result."""
    rows = []
    for r in res["rows"]:
        rows.append({"track": track, **r, "against baseline": row_ci_text(r) if r["policy"] != res["baseline"] else "(baseline)",
                     "headroom": r.get("headroom_captured", float("nan")),
                     "failures": f"{r['test_failures']}/{r['test_starts']}",
                     "laps (line, points)": f"{'yes' if r['start_line_lap'] else 'no'}, {r['lap_points_lapped']}/{r['lap_points']}"})
    return rows


def write_report(cfg, run: Path, il_rounds, rl_res, evals, wall: dict, first_lap_test, clip: Path | None = None) -> dict:
    """A run folder's summary.json, eval.json, report.md and plots; `evals`: the result of
    `pipeline.evaluate_stage`; `clip`: a camera clip to show."""
    from dirl.learn.config import to_dict

    algo, track_name = cfg.run.algo, cfg.run.track
    rows = [r for t, res in evals.items() for r in evaluation_rows(t, res)]
    plots = []
    if rl_res:
        plots.append(plot_learning_curves({algo: rl_res["episodes"]}, run / "learning_curve.png",
                                          f"{algo} on {track_name}, reward {cfg.run.reward}"))
    track = dirl.load_track(track_name)
    res = evals[track_name]
    main = algo if algo in res["evals"] else res["baseline"]
    shown = {n: (res["evals"][n].test.trajectories, res["evals"][n].test.failed) for n in dict.fromkeys([res["baseline"], main])}
    plots.append(plot_test_starts_map(track, shown, run / "test_starts_map.png"))
    summary = {"config": to_dict(cfg), "evaluation": rows, "timing_s": wall, "il_rounds": il_rounds,
               "reference": {t: r["reference"] for t, r in evals.items()},
               "baseline": {t: r["baseline"] for t, r in evals.items()},
               "rl": None if not rl_res else {"env_steps": rl_res["env_steps"], "episodes": len(rl_res["episodes"]),
                                               "env_steps_per_s": rl_res["env_steps_per_s"], "wall_s": rl_res["wall_s"],
                                               "updates": rl_res["num_updates"],
                                               "first_lap_test": first_lap_test(rl_res["evals"]), "tests": rl_res["evals"]}}
    save_json(run / "summary.json", summary)
    save_json(run / "eval.json", {f"{t}|{n}": {"test_returns": ev.returns, "test_failed": ev.test.failed,
                                               "test_distance_m": ev.test.distance_m, "lap_laps": ev.laps.laps,
                                               **{f"test_{k}": v for k, v in ev.per_start_zones().items()},
                                               **ev.summary()}
                                  for t, r in evals.items() for n, ev in r["evals"].items()})
    np.savez(run / "test_trajectories.npz", **{f"{n}__{i}": t for n, ev in res["evals"].items() if n != "reference"
                                               for i, t in enumerate(ev.test.trajectories)})
    k = cfg.rl.action_repeat
    h = cfg.eval.seconds
    md = [f"# {algo} on {track_name} (reward {cfg.run.reward}, seed {cfg.run.seed})", ""]
    if k > 1 and cfg.eval.il_at_k:
        md += [f"Action repeat {k}: an RL action is held for {k} x 20 ms. The IL policy is driven at its labels' "
               f"20 ms (`il`) and at the run's rate (`il@k{k}`); the better of the two on the test starts is the baseline.", ""]
    cols = ["track", "policy", "action_repeat", "test_return", "test_return_sd", "against baseline", "headroom",
            "failures", "distance_before_failure_m", "laps (line, points)", "lap_time_s", "km/h in curves",
            "abs(trackPos) in curves", "paper_return_300"]
    for r in rows:
        r["km/h in curves"], r["abs(trackPos) in curves"] = r["speed_curves_kmh"], r["abs_trackpos_curves"]
    md += ["## Evaluation", "", table(rows, cols), "",
           f"Each policy drives from the same {cfg.eval.starts} test starts (points of the track drawn with "
           f"`evaluate.TEST_SEED`, on the axis, at rest), {h:g} s each, counted up to a failure. `test_return`: their "
           f"mean return (sd across starts); `against baseline`: the mean of the per-start differences to the baseline "
           f"with a bootstrap 95% CI; `headroom`: (R - R_baseline) / (R_reference - R_baseline), the reference driver "
           f"being the best of a fixed family of hand-written drivers searched on the selection starts "
           f"(`dirl.learn.yardstick`). `laps`: a lap from the start line, and from the 4 lap points (1/8, 3/8, 5/8, "
           f"7/8 of the lap). The RL policy (the test drive kept in best.pt) and DAgger rounds were chosen on another set of starts "
           f"(`evaluate.SELECTION_SEED`); nothing was chosen or tuned on the test starts.", "",
           "`paper_return_300`: the paper's own measure, the return over the first 300 actions from the start line; "
           "it is one stretch of one track (a standing start and the first straight), so it is context, not the "
           "verdict.", ""]
    md += ["## Where the return is earned", "",
           table(rows, ["track", "policy", "test_return", "test_return_straight", "test_return_approach",
                        "test_return_curve", "speed_straights_kmh", "speed_curves_kmh", "speed_error_curves_kmh"]), "",
           "The test return split by eq7's zones (by the distance d1 to the next curve after each action: straight "
           "d1 > 50 m, approach 10-50 m, curve <= 10 m), the mean speed on the straights and in the curves, and "
           "`speed_error_curves_kmh`, the mean abs(speed - 50 km/h) in the curves, which eq7's curve term charges "
           "(its reward there is 50 - abs(speed - 50)).", ""]
    if il_rounds:
        md += ["## IL rounds (DAgger)", "", table(il_rounds, ["round", "beta", "labels", "loss", "eval_selection_return",
                                                               "eval_selection_failures", "eval_distance_m", "eval_laps",
                                                               "eval_lap_time_s", "eval_failure", "selected"]), "",
               "The round kept is the one with the fewest failures from the selection starts, then the higher mean "
               "return over them (`evaluate.selection_score`).", ""]
    if rl_res:
        from dirl.learn.evaluate import checkpoint_score

        fl = first_lap_test(rl_res["evals"])
        sel = max(rl_res["evals"], key=checkpoint_score, default=None)  # the test drive best.pt keeps
        md += [f"RL: {rl_res['env_steps']} env steps, {len(rl_res['episodes'])} episodes, {rl_res['num_updates']} updates, "
               f"{rl_res['env_steps_per_s']:.0f} env steps/s including learning (test drives excluded, "
               f"{rl_res['eval_s']:.0f} s). First completed lap of a greedy test drive from the start line: "
               + (f"after {fl['episodes']} training episodes ({fl['env_steps']} env steps)." if fl else "none."), "",
               "## Greedy test drives during training", "",
               f"From the start line and from {cfg.eval.selection_starts} selection starts. The run's policy `{algo}` "
               "(rl/best.pt) is the test with the highest selection return (failures count through it)"
               + (f": the one after {sel['env_steps']} env steps" if sel else "")
               + f"; `{algo}-final` is the actor at the end of training.", "",
               table(rl_res["evals"], ["env_steps", "episodes", "selection_return", "selection_failures", "distance_m",
                                       "laps", "lap_time_s", "return_300", "failure"]), ""]
    if clip is not None:
        md += ["## Camera", "", f"The camera of `{clip.stem.removeprefix('camera_')}` from the start line:", "",
               f"![camera]({clip.name})", ""]
    md += ["## Timing", "", table([{"stage": s, "seconds": v} for s, v in wall.items()], ["stage", "seconds"]), ""]
    md += ["## Plots", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    (run / "report.md").write_text("\n".join(md) + "\n")
    return summary
