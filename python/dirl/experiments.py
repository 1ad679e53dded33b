"""`python -m dirl.experiments paper`: the paper's comparison as one command.

On three tracks (TORCS's g-track-1 when it can be found — ../shared/tracks, $DIRL_SHARED_TRACKS
or an installed torcs-data — else dirl-speedway; then dirl-technical and dirl-spirals, or
`--tracks`): IL (DAgger), DDPG (from pixels), AMDDPG and DIRL with reward eq7, plus DIRL with
eq6 and eq6-limit50 on the first track; `--seeds N` repeats with seeds 0..N-1. One IL stage per
track and seed is trained and shared by IL, DIRL and AMDDPG. Writes `experiment.md` with the
figures, the Table 7 analogue and, beside each of the paper's claims, what this run measured.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from dirl import train as T
from dirl.report import plot_learning_curves, plot_return_300, plot_speed_map, plot_trajectories, read_csv, save_json, table


def default_tracks() -> list[str]:
    first = "dirl-speedway"
    candidates = []
    if os.environ.get("DIRL_SHARED_TRACKS"):
        candidates.append(Path(os.environ["DIRL_SHARED_TRACKS"]) / "g-track-1.xml")
    here = Path(__file__).resolve()
    for up in (here.parents[2], Path.cwd()):
        candidates.append(up.parent / "shared" / "tracks" / "g-track-1.xml")
    candidates.append(Path("/usr/share/games/torcs/tracks/road/g-track-1/g-track-1.xml"))
    for c in candidates:
        if c.is_file():
            first = str(c)
            break
    return [first, "dirl-technical", "dirl-spirals"]


def track_label(t: str) -> str:
    return Path(t).stem if t.endswith(".xml") else t


def first_lap_episode(episodes: list[dict]) -> int | None:
    for i, e in enumerate(episodes):
        if int(e["laps"]) >= 1:
            return i + 1
    return None


def run_paper(tracks: list[str], seeds: int, quick: bool, out: Path, steps: int | None, progress: bool) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict = {}
    for seed in range(seeds):
        for ti, track in enumerate(tracks):
            base = dict(track=track, seed=seed, quick=quick, out=str(out / "runs"), progress=progress, reward="eq7")
            if steps:
                base["steps"] = steps
            il = T.run(T.apply(T.TrainConfig(), {**base, "algo": "dagger"} | ({} if not quick else T.QUICK)))
            il_ck = str(Path(il["run_dir"]) / "il" / "il.pt")
            jobs = [("ddpg", "eq7"), ("amddpg", "eq7"), ("dirl", "eq7")]
            if ti == 0:
                jobs += [("dirl", "eq6"), ("dirl", "eq6-limit50")]
            results[(seed, track, "il", "eq7")] = il
            for algo, reward in jobs:
                cfg = {**base, "algo": algo, "reward": reward, "il_checkpoint": il_ck if algo != "ddpg" else "",
                       "eval_il": False}
                if quick:
                    cfg |= {k: v for k, v in T.QUICK.items() if k != "steps" or not steps}
                results[(seed, track, algo, reward)] = T.run(T.apply(T.TrainConfig(), cfg))
    wall = time.perf_counter() - t0
    return write_experiment_report(out, tracks, seeds, results, wall)


def _eval_row(summary: dict, policy: str) -> dict:
    for r in summary["evaluation"]:
        if r["policy"] == policy and r["track"] == summary["config"]["track"]:
            return r
    return {}


def write_experiment_report(out: Path, tracks: list[str], seeds: int, results: dict, wall: float) -> Path:
    rows, curves, r300 = [], {}, {}
    lap_eps: dict = {}
    for (seed, track, algo, reward), s in results.items():
        name = algo if reward == "eq7" else f"{algo}-{reward}"
        policy = "il" if algo == "il" else algo
        ev = _eval_row(s, policy)
        run_dir = Path(s["run_dir"])
        episodes = read_csv(run_dir / "rl" / "episodes.csv")
        fl = first_lap_episode(episodes) if episodes else None
        lap_eps.setdefault((track, name), []).append(fl)
        rows.append({"seed": seed, "track": track_label(track), "algorithm": name,
                     "training episodes": len(episodes), "first lap at episode": fl if fl else "-",
                     "test steps": ev.get("test steps", 0), "total reward": ev.get("total reward", float("nan")),
                     "return (300 steps)": ev.get("return (300 steps)", float("nan")),
                     "avg speed (km/h)": ev.get("avg speed (km/h)", float("nan")),
                     "track completed": ev.get("track completed", "?")})
        if reward == "eq7" and seed == 0 and episodes:
            curves.setdefault(track, {})[algo] = episodes
        if reward == "eq7" and algo in ("il", "dirl"):
            r300.setdefault(track_label(track), {}).setdefault(algo, []).append(ev.get("return (300 steps)", np.nan))
    r300m = {t: {p: float(np.nanmean(v)) for p, v in d.items()} for t, d in r300.items()}
    plots = []
    for track, c in curves.items():
        plots.append(plot_learning_curves(c, out / f"learning_curves_{track_label(track)}.png",
                                          f"reward eq7, {track_label(track)}"))
    plots.append(plot_return_300(r300m, out / "il_vs_dirl_return_300.png"))
    import dirl

    t1 = tracks[0]
    trajs = {}
    for algo in ("il", "dirl"):
        s = results.get((0, t1, algo, "eq7"))
        if s is not None:
            ev_path = Path(s["run_dir"]) / "trajectories.npz"
            if ev_path.is_file():
                with np.load(ev_path) as z:
                    trajs[algo] = z[algo if algo in z.files else z.files[0]]
    if trajs:
        plots.append(plot_trajectories(dirl.load_track(t1), trajs, out / "trajectories_il_vs_dirl.png"))
        if "dirl" in trajs:
            plots.append(plot_speed_map(dirl.load_track(t1), trajs["dirl"], out / "speed_map_dirl.png"))
    claims = paper_claims(results, tracks, lap_eps, r300m)
    cols = ["seed", "track", "algorithm", "training episodes", "first lap at episode", "test steps",
            "total reward", "return (300 steps)", "avg speed (km/h)", "track completed"]
    md = ["# The paper's experiments, measured in dirl", "",
          f"Tracks: {', '.join(track_label(t) for t in tracks)}; seeds: {seeds}; wall time {wall / 60:.1f} min.", "",
          "## Claims of the paper and what this run measured", "", table(claims, ["claim", "measured", "holds"]), "",
          "## Test episodes (Table 7 analogue)", "", table(rows, cols), "", "## Figures", ""]
    md += [f"![{p.stem}]({p.name})" for p in plots]
    path = out / "experiment.md"
    path.write_text("\n".join(md) + "\n")
    save_json(out / "experiment.json", {"rows": rows, "claims": claims, "wall_s": wall})
    return path


def paper_claims(results, tracks, lap_eps, r300m) -> list[dict]:
    claims = []
    ratios = []
    for t in tracks:
        d = r300m.get(track_label(t), {})
        if "il" in d and "dirl" in d and d["il"] != 0:
            ratios.append((track_label(t), d["dirl"] / abs(d["il"]) if d["il"] > 0 else float("inf")))
    meas = ", ".join(f"{t}: {r:.2f}x" for t, r in ratios) or "n/a"
    claims.append({"claim": "DIRL's return over 300 steps is 30-60 % above IL's on each map",
                   "measured": meas, "holds": "yes" if ratios and all(r >= 1.3 for _, r in ratios) else "no"})
    parts, holds = [], []
    for t in tracks:
        de = [x for x in lap_eps.get((t, "dirl"), []) if x]
        for base in ("ddpg", "amddpg"):
            be = lap_eps.get((t, base), [])
            dm = np.mean(de) if de else None
            bm = np.mean([x for x in be if x]) if any(be) else None
            parts.append(f"{track_label(t)} {base}: {dm if dm else 'never'} vs {bm if bm else 'never'}")
            holds.append(dm is not None and (bm is None or dm <= 0.5 * bm))
    claims.append({"claim": "DIRL needs about half the training episodes of DDPG and AMDDPG (first lap)",
                   "measured": "; ".join(parts), "holds": "yes" if holds and all(holds) else "no"})
    done = []
    for (seed, t, algo, reward), s in results.items():
        if algo == "dirl" and reward == "eq7":
            done.append(_eval_row(s, "dirl").get("track completed") == "yes")
    claims.append({"claim": "DIRL completes every map", "measured": f"{sum(done)}/{len(done)} test laps completed",
                   "holds": "yes" if done and all(done) else "no"})
    claims.append(smoothness_claim(results, tracks[0]))
    return claims


def smoothness_claim(results, track) -> dict:
    out = {}
    for reward in ("eq7", "eq6"):
        s = results.get((0, track, "dirl", reward))
        if s is None:
            continue
        p = Path(s["run_dir"]) / "trajectories.npz"
        if not p.is_file():
            continue
        with np.load(p) as z:
            tr = z["dirl"]
        v, d1, pos = tr[:, 2], tr[:, 4], np.abs(tr[:, 3])
        out[reward] = (float(v[d1 <= 10].mean()) if (d1 <= 10).any() else np.nan,
                       float(v[d1 > 50].mean()) if (d1 > 50).any() else np.nan,
                       float(pos[d1 <= 10].mean()) if (d1 <= 10).any() else np.nan)
    if len(out) < 2:
        return {"claim": "reward (7) drives smoother than (6)", "measured": "n/a", "holds": "no"}
    a, b = out["eq7"], out["eq6"]
    holds = a[0] < b[0] and a[1] > b[1] and a[2] < b[2]
    return {"claim": "reward (7) drives smoother than (6): slower in curves, faster on straights",
            "measured": f"eq7: {a[0]:.0f} km/h in curves, {a[1]:.0f} on straights, abs(trackPos) {a[2]:.2f} in curves; "
                        f"eq6: {b[0]:.0f}, {b[1]:.0f}, {b[2]:.2f}",
            "holds": "yes" if holds else "no"}


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dirl.experiments", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", choices=["paper"])
    p.add_argument("--quick", action="store_true", help="tiny budgets (a few minutes; CI runs this)")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--tracks", default="", help="comma-separated tracks (default: g-track-1 or dirl-speedway, dirl-technical, dirl-spirals)")
    p.add_argument("--steps", type=int, default=0, help="RL steps per run (default: dirl.train's)")
    p.add_argument("--out", default="", help="output folder (default runs/experiments/paper__<timestamp>)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    a = p.parse_args(argv)
    tracks = [t.strip() for t in a.tracks.split(",") if t.strip()] or default_tracks()
    out = Path(a.out or f"runs/experiments/paper__{time.strftime('%Y%m%d-%H%M%S')}")
    path = run_paper(tracks, a.seeds, a.quick, out, a.steps or None, a.progress)
    print(f"[dirl] experiment report: {path}")


if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
