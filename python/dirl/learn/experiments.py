"""`python -m dirl.experiments paper`: the paper's comparison as one command;
`python -m dirl.experiments il`: DAgger against behavioural cloning with the same labels.

On three tracks (TORCS's g-track-1 when it can be found — ../shared/tracks, $DIRL_SHARED_TRACKS
or an installed torcs-data — else dirl-speedway; then dirl-technical and dirl-spirals, or
`--tracks`): IL (DAgger), DDPG (from pixels), AMDDPG and DIRL with reward eq7, plus DIRL with
eq6 and eq6-limit50 on the first track; `--seeds N` repeats with seeds 0..N-1. One IL stage per
track and seed is trained and shared by IL, DIRL and AMDDPG; each RL run has 20,000 env steps
unless `--steps` (about 90 minutes in all on 2 CPU cores). Writes `experiment.md` with the
figures, the Table 7 analogue and, beside each of the paper's claims, what this run measured
(beside each 300-step ratio, that of the reference plan steered by the IL policy,
`dirl.learn.yardstick`: what keeping the IL steering leaves to the speed; and DIRL's ratio over
the runs' 300-step drives from random points of the track, `eval.starts`: the start line is one
stretch). `--dirl-config FILE` (e.g. configs/dirl-speed.toml) gives the DIRL runs `dirl.train`
settings; of those, the ones that change what a step is or the shared IL stage
(`SHARED_BY_ALL_RUNS`: `rl.action_repeat` and the `il` section) go to every run, so that IL,
DDPG, AMDDPG and DIRL are measured in the same steps from the same IL stage.

`il` trains, on each track (g-track-1 and the built-in tracks by default), DAgger (beta 1, then
0.5, 0.25, ...) and behavioural cloning through the same loop with beta = 1 in every round: the
same labels per round, the same training after each round, the same test drive and the same
choice of the best round; only who drives while the expert labels differs. Writes `il.md`.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import dirl
from dirl.learn import pipeline as P
from dirl.learn.config import QUICK, TrainConfig, from_dict, load_file
from dirl.learn.report import (
    plot_learning_curves,
    plot_return_300,
    plot_speed_map,
    plot_trajectories,
    read_csv,
    save_json,
    table,
)


def default_tracks() -> list[str]:
    first = "dirl-speedway"
    candidates = []
    if os.environ.get("DIRL_SHARED_TRACKS"):
        candidates.append(Path(os.environ["DIRL_SHARED_TRACKS"]) / "g-track-1.xml")
    here = Path(__file__).resolve()
    for up in (here.parents[3], Path.cwd()):
        candidates.append(up.parent / "shared" / "tracks" / "g-track-1.xml")
    candidates.append(Path("/usr/share/games/torcs/tracks/road/g-track-1/g-track-1.xml"))
    for c in candidates:
        if c.is_file():
            first = str(c)
            break
    return [first, "dirl-technical", "dirl-spirals"]


def track_label(t: str) -> str:
    return Path(t).stem if t.endswith(".xml") else t


def first_lap_episodes(summary: dict) -> int | None:
    """Training episodes finished before the run's first greedy test drive that completed a lap
    (0: the initial policy already laps; None: no test drive lapped)."""
    fl = (summary.get("rl") or {}).get("first_lap_test")
    return None if fl is None else int(fl["episodes"])


PAPER_ALGOS = ("ddpg", "amddpg", "dirl")
SHARED_BY_ALL_RUNS = ("il", "rl.action_repeat")
"""Settings of `--dirl-config` that every run of the experiment gets (IL, DDPG, AMDDPG too): the
IL stage they share and what a step is."""
EXPERIMENT_OWNED = ("run.algo", "run.track", "run.seed", "run.reward", "rl.steps", "run.out", "run.il_checkpoint",
                    "run.progress", "eval.il")
"""What the experiment sets for each run itself; `--dirl-config` may not."""


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out |= _flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k: v}
    return out


def _nest(flat: dict) -> dict:
    out: dict = {}
    for k, v in flat.items():
        *path, last = k.split(".")
        d = out
        for p in path:
            d = d.setdefault(p, {})
        d[last] = v
    return out


def read_dirl_config(path: str) -> tuple[dict, dict]:
    """`--dirl-config`: (settings for every run, settings for the DIRL runs only), as nested
    mappings, checked now (unknown names, bad values) rather than after the first IL stage."""
    from dirl.learn.config import read_file

    d = read_file(path)
    try:
        cfg = load_file(path)
    except ValueError as e:
        raise SystemExit(f"--dirl-config {e}") from None
    if cfg.run.algo != "dirl":
        raise SystemExit(f"--dirl-config {path}: sets run.algo; its settings are for the dirl runs")
    flat = {k: v for k, v in _flat(d).items() if k != "run.algo"}
    if owned := sorted(k for k in flat if k in EXPERIMENT_OWNED):
        raise SystemExit(f"--dirl-config {path}: {', '.join(owned)} are set by the experiment for each run")
    shared = {k: v for k, v in flat.items() if any(k == s or k.startswith(s + ".") for s in SHARED_BY_ALL_RUNS)}
    return _nest(shared), _nest({k: v for k, v in flat.items() if k not in shared})


def _merge(*ds: dict) -> dict:
    out: dict = {}
    for d in ds:
        for k, v in d.items():
            out[k] = _merge(out.get(k, {}), v) if isinstance(v, dict) else v
    return out


PAPER_STEPS = 20_000
"""RL env steps of a run in `paper` unless `--steps`. `dirl.train` alone defaults to 40,000."""


def run_paper(tracks: list[str], seeds: int, quick: bool, out: Path, steps: int | None, progress: bool,
              il_from: str = "", algos: tuple[str, ...] = PAPER_ALGOS, dirl_config: str = "") -> Path:
    shared, dirl_only = read_dirl_config(dirl_config) if dirl_config else ({}, {})
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    results: dict = {}
    plans: dict = {}  # (seed, track) -> il_steering_plan_return
    action_repeat = shared.get("rl", {}).get("action_repeat", 1)
    for seed in range(seeds):
        for ti, track in enumerate(tracks):
            base = _merge(QUICK if quick else {}, {"run": {"track": track, "seed": seed, "out": str(out / "runs"),
                                                             "progress": progress, "reward": "eq7"}}, shared)
            if steps:
                base = _merge(base, {"rl": {"steps": steps}})
            reuse = Path(il_from) / f"{track_label(track)}__dagger__{seed}" / "il.pt" if il_from else None
            il_cfg = _merge(base, {"run": {"algo": "dagger"}})
            if reuse is not None and reuse.is_file():
                il_cfg = _merge(il_cfg, {"run": {"il_checkpoint": str(reuse)}})
            il = P.run(from_dict(TrainConfig, il_cfg))
            il_ck = il_cfg["run"].get("il_checkpoint") or str(Path(il["run_dir"]) / "il" / "il.pt")
            jobs = [(a, "eq7") for a in PAPER_ALGOS if a in algos]
            if ti == 0 and "dirl" in algos:
                jobs += [("dirl", "eq6"), ("dirl", "eq6-limit50")]
            results[(seed, track, "il", "eq7")] = il
            if "dirl" in algos:
                plans[(seed, track)] = il_steering_plan_return(il_ck, track, action_repeat)
            for algo, reward in jobs:
                cfg = _merge(base, dirl_only if algo == "dirl" else {},
                             {"run": {"algo": algo, "reward": reward, "il_checkpoint": il_ck if algo != "ddpg" else ""},
                              "eval": {"il": False}})
                results[(seed, track, algo, reward)] = P.run(from_dict(TrainConfig, cfg))
    wall = time.perf_counter() - t0
    notes = []
    if dirl_config:
        notes.append(f"DIRL settings from `{dirl_config}`: " + ", ".join(f"{k} = {v}" for k, v in _flat(dirl_only).items())
                     + (f"; for every run: {', '.join(f'{k} = {v}' for k, v in _flat(shared).items())}" if shared else "") + ".")
    if action_repeat > 1:
        notes.append(f"A step is one action held for {action_repeat} control steps of 20 ms "
                     "(its reward their sum); every step count and return here counts actions.")
    if shared.get("il") and il_from:
        notes.append(f"IL stages reused from `{il_from}` where they exist were trained as they were there "
                     "(the `il` settings apply only to IL stages trained here).")
    if plans:
        notes.append("In brackets beside the 300-step ratios: the reference driver (`dirl.learn.yardstick`: 50 km/h in "
                     "curves, braking at 8 m/s^2) steered by the IL policy, against the IL policy: what a DIRL actor that "
                     "keeps the IL steering earns by its speed alone.")
    notes.append("\"From random starts\": the same ratio of the mean 300-step returns from the runs' random start "
                 "points (`eval.starts`, the same points for every run): every other figure is one drive "
                 "from the start line, one stretch of the track.")
    return write_experiment_report(out, tracks, seeds, results, wall, notes, plans)


def il_steering_plan_return(il_checkpoint: str, track: str, action_repeat: int, steps: int = 300) -> float:
    """The eq7 return over `steps` actions from the start line of the reference plan (50 km/h
    in curves, braking at 8 m/s^2) steered by the IL policy of `il_checkpoint`."""
    from dirl.learn.evaluate import Starts, net_policy, rollout
    from dirl.learn.split import load_il_checkpoint
    from dirl.learn.yardstick import plan_with_steering

    net, _ = load_il_checkpoint(il_checkpoint)
    d = rollout(track, plan_with_steering(net_policy(net)), Starts.line(), steps=steps, action_repeat=action_repeat,
                laps=None, horizons=(steps,), record=False)
    return float(d.returns[steps][0])


def _eval_row(summary: dict, policy: str) -> dict:
    for r in summary["evaluation"]:
        if r["policy"] == policy and r["track"] == summary["config"]["run"]["track"]:
            return r
    return {}


def write_experiment_report(out: Path, tracks: list[str], seeds: int, results: dict, wall: float,
                            notes: list[str] = (), plans: dict | None = None) -> Path:
    """`plans`: (seed, track) -> the IL-steered eq7 plan's 300-step return, shown beside the
    300-step ratios."""
    rows, curves, r300 = [], {}, {}
    lap_eps: dict = {}
    for (seed, track, algo, reward), s in results.items():
        name = algo if reward == "eq7" else f"{algo}-{reward}"
        policy = "il" if algo == "il" else algo
        ev = _eval_row(s, policy)
        run_dir = Path(s["run_dir"])
        episodes = read_csv(run_dir / "rl" / "episodes.csv") if (run_dir / "rl" / "episodes.csv").is_file() else []
        fl = first_lap_episodes(s)
        if algo != "il":
            lap_eps.setdefault((track, name), []).append(fl)
        # The final policy, then (RL) the policy of its best greedy test drive (rl/best.pt).
        best = _eval_row(s, f"{policy}-best")
        for label, row in [(name, ev)] + ([(f"{name} (best test)", best)] if best else []):
            rows.append({"seed": seed, "track": track_label(track), "algorithm": label,
                         "training episodes": len(episodes), "first lap after episodes": "-" if fl is None else fl,
                         "test steps": row.get("test steps", 0), "total reward": row.get("total reward", float("nan")),
                         "return (300 steps)": row.get("return (300 steps)", float("nan")),
                         "return (3000 steps)": row.get("return (3000 steps)", float("nan")),
                         "lap time (s)": row.get("lap time (s)", float("nan")),
                         "avg speed (km/h)": row.get("avg speed (km/h)", float("nan")),
                         "track completed": row.get("track completed", "?")})
        if reward == "eq7" and seed == 0 and episodes:
            curves.setdefault(track, {})[algo] = episodes
        if reward == "eq7" and algo in ("il", "dirl"):
            for h, col in ((300, "return (300 steps)"), (3000, "return (3000 steps)"),
                           ("starts", "return (300 steps, random starts)")):
                r300.setdefault(h, {}).setdefault(track_label(track), {}).setdefault(algo, []).append(
                    ev.get(col, np.nan))
    r300m, r3000m, starts_m = ({t: {p: float(np.nanmean(v)) for p, v in d.items() if not np.isnan(v).all()}
                                for t, d in r300.get(h, {}).items()} for h in (300, 3000, "starts"))
    plots = []
    for track, c in curves.items():
        plots.append(plot_learning_curves(c, out / f"learning_curves_{track_label(track)}.png",
                                          f"reward eq7, {track_label(track)}"))
    plots.append(plot_return_300(r300m, out / "il_vs_dirl_return_300.png"))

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
    plan_means = {}
    for (_seed, track), ret in (plans or {}).items():
        plan_means.setdefault(track_label(track), []).append(ret)
    claims = paper_claims(results, tracks, lap_eps, r300m, r3000m,
                          {t: float(np.mean(v)) for t, v in plan_means.items()}, starts_m)
    cols = ["seed", "track", "algorithm", "training episodes", "first lap after episodes", "test steps",
            "total reward", "return (300 steps)", "return (3000 steps)", "lap time (s)", "avg speed (km/h)",
            "track completed"]
    md = ["# The paper's experiments, measured in dirl", "",
          f"Tracks: {', '.join(track_label(t) for t in tracks)}; seeds: {seeds}; wall time {wall / 60:.1f} min.", "",
          *[line for n in notes for line in (n, "")],
          "## Claims of the paper and what this run measured", "", table(claims, ["claim", "measured", "holds"]), "",
          "## Test episodes (Table 7 analogue)", "", table(rows, cols), "", "## Figures", ""]
    md += [f"![{p.stem}]({p.name})" for p in plots]
    path = out / "experiment.md"
    path.write_text("\n".join(md) + "\n")
    save_json(out / "experiment.json", {"rows": rows, "claims": claims, "wall_s": wall})
    return path


def _ratios(means: dict, tracks: list[str]) -> list[tuple[str, float]]:
    """(track, DIRL / IL) for the tracks with both; NaN where IL's return is not positive (a
    ratio to it says nothing, and such a track never counts as a claim that holds)."""
    ratios = []
    for t in tracks:
        d = means.get(track_label(t), {})
        if "il" in d and "dirl" in d:
            ratios.append((track_label(t), d["dirl"] / d["il"] if d["il"] > 0 else float("nan")))
    return ratios


def paper_claims(results, tracks, lap_eps, r300m, r3000m, plan_means: dict | None = None,
                 starts_m: dict | None = None) -> list[dict]:
    """`plan_means`: track -> the IL-steered eq7 plan's 300-step return; `starts_m`: track ->
    policy -> mean 300-step return from the random starts; both shown beside the 300-step ratios."""
    claims = []
    for h, means, note in ((300, r300m, ""), (3000, r3000m, " (dirl's longer horizon, not the paper's)")):
        ratios = _ratios(means, tracks)
        plan_ratios = _ratios({t: {"il": means[t]["il"], "dirl": plan_means[t]} for t in (plan_means or {})
                               if "il" in means.get(t, {})}, tracks) if h == 300 else []
        context = {t: f" (the eq7 plan with IL's steering: {r:.2f}x)" for t, r in plan_ratios}
        if h == 300:
            for t, r in _ratios(starts_m or {}, tracks):
                context[t] = context.get(t, "") + f" (from random starts: {r:.2f}x)"
        claims.append({"claim": f"DIRL's return over {h} steps is 30-60 % above IL's on each map{note}",
                       "measured": ", ".join(f"{t}: {r:.2f}x{context.get(t, '')}" for t, r in ratios) or "n/a",
                       "holds": "yes" if ratios and all(r >= 1.3 for _, r in ratios) else "no"})  # NaN >= 1.3 is False
    parts, holds = [], []
    for t in tracks:
        de = [x for x in lap_eps.get((t, "dirl"), []) if x is not None]
        dm = float(np.mean(de)) if de else None
        for base in ("ddpg", "amddpg"):
            if (t, base) not in lap_eps or (t, "dirl") not in lap_eps:
                parts.append(f"{track_label(t)}: {base if (t, base) not in lap_eps else 'DIRL'} not run")
                holds.append(False)
                continue
            be = [x for x in lap_eps[(t, base)] if x is not None]
            bm = float(np.mean(be)) if be else None
            fmt = lambda m: "never" if m is None else f"{m:g}"  # noqa: E731
            parts.append(f"{track_label(t)}: DIRL {fmt(dm)} vs {base} {fmt(bm)}")
            holds.append(dm is not None and (bm is None or dm < 0.5 * bm))
    claims.append({"claim": "DIRL needs about half the training episodes of DDPG and AMDDPG "
                            "(episodes before the first greedy test lap)",
                   "measured": "; ".join(parts), "holds": "yes" if holds and all(holds) else "no"})
    done, best_done = [], []
    for (_seed, _track, algo, reward), s in results.items():
        if algo == "dirl" and reward == "eq7":
            done.append(_eval_row(s, "dirl").get("track completed") == "yes")
            best_done.append(_eval_row(s, "dirl-best").get("track completed") == "yes")
    claims.append({"claim": "DIRL completes every map",
                   "measured": f"final policies: {sum(done)}/{len(done)} test laps completed; "
                               f"best test-drive policies: {sum(best_done)}/{len(best_done)}",
                   "holds": "yes" if done and all(done) else "no"})
    claims.append(smoothness_claim(results, tracks[0]))
    return claims


def smoothness_claim(results, track) -> dict:
    out = {}
    for reward in ("eq7", "eq6"):
        s = results.get((0, track, "dirl", reward))
        ev = _eval_row(s, "dirl") if s is not None else {}
        if ev:  # the test drive's curve statistics (dirl.learn.evaluate.zone_stats), from its report row
            out[reward] = (ev["km/h in curves"], ev["km/h on straights"], ev["abs(trackPos) in curves"])
    if len(out) < 2:
        return {"claim": "reward (7) drives smoother than (6)", "measured": "n/a", "holds": "no"}
    a, b = out["eq7"], out["eq6"]
    holds = a[0] < b[0] and a[1] > b[1] and a[2] < b[2]
    return {"claim": "reward (7) drives smoother than (6): slower in curves, faster on straights",
            "measured": f"eq7: {a[0]:.0f} km/h in curves, {a[1]:.0f} on straights, abs(trackPos) {a[2]:.2f} in curves; "
                        f"eq6: {b[0]:.0f}, {b[1]:.0f}, {b[2]:.2f}",
            "holds": "yes" if holds else "no"}


def _round_logger(what: str):
    def log(stage: str, st: dict) -> None:
        if stage == "round_done":
            print(f"[il] {what} round {st['round']}: {st['labels']} labels, drove {st['eval_distance_m']:.0f} m "
                  f"({st['eval_failure']}), laps {st['eval_laps']}", flush=True)
    return log


def run_il_study(tracks: list[str], seeds: int, quick: bool, out: Path,
                 methods: tuple[str, ...] = ("dagger", "bc"), **il_options) -> Path:
    from dirl.learn.dagger import run_dagger
    from dirl.learn.report import write_csv

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    for seed in range(seeds):
        for track in tracks:
            for method, beta0, decay in (("dagger", 0.5, 0.5), ("bc", 1.0, 1.0)):
                if method not in methods:
                    continue
                cfg = from_dict(TrainConfig, _merge(QUICK if quick else {}, {"run": {"track": track, "seed": seed},
                                                       "il": {"beta0": beta0, "beta_decay": decay, **il_options}}))
                t1 = time.perf_counter()
                res = run_dagger(cfg, out / f"{track_label(track)}__{method}__{seed}",
                                 progress=_round_logger(f"{track_label(track)} {method}"))
                write_csv(out / f"{track_label(track)}__{method}__{seed}" / "rounds.csv", res["rounds"])
                sel = next(r for r in res["rounds"] if r["selected"])
                last = res["rounds"][-1]
                rows.append({"track": track_label(track), "method": method, "seed": seed,
                             "labels": last["labels"], "selected round": sel["round"],
                             "distance (m)": sel["eval_distance_m"], "laps": sel["eval_laps"],
                             "lap time (s)": sel["eval_lap_time_s"] or "-",
                             "avg speed (km/h)": sel["eval_avg_speed_kmh"],
                             "mean abs(trackPos)": sel["eval_mean_abs_trackpos"],
                             "distance per round (m)": " / ".join(f"{r['eval_distance_m']:.0f}" for r in res["rounds"]),
                             "wall (s)": time.perf_counter() - t1})
                save_json(out / "il.json", {"rows": rows})
    wall = time.perf_counter() - t0
    cols = ["track", "method", "seed", "labels", "selected round", "distance (m)", "laps", "lap time (s)",
            "avg speed (km/h)", "mean abs(trackPos)", "distance per round (m)", "wall (s)"]
    wins = []
    for seed in range(seeds):
        for track in tracks:
            d = {r["method"]: r for r in rows if r["track"] == track_label(track) and r["seed"] == seed}
            if len(d) < 2:
                continue
            key = lambda r: (r["laps"], r["distance (m)"])  # noqa: E731
            wins.append((track_label(track), seed, key(d["dagger"]) > key(d["bc"])))
    md = ["# DAgger against behavioural cloning, the same labels", "",
          f"Tracks: {', '.join(track_label(t) for t in tracks)}; seeds: {seeds}; wall time {wall / 60:.1f} min. "
          "Each round adds the same number of expert labels; BC's rounds are driven by the expert "
          "(beta = 1), DAgger's by the learner with probability 1 - beta. Distance before the first failure "
          "of a test drive from the start line (at most one lap), for the round each method selected.", "",
          table(rows, cols), "",
          f"DAgger went further than BC on {sum(w for *_, w in wins)} of {len(wins)} (track, seed) pairs: "
          + ", ".join(f"{t} (seed {s}): {'DAgger' if w else 'BC'}" for t, s, w in wins) + "."]
    path = out / "il.md"
    path.write_text("\n".join(md) + "\n")
    return path


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dirl.experiments", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", choices=["paper", "il"])
    p.add_argument("--quick", action="store_true", help="tiny budgets (a few minutes; CI runs this)")
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--tracks", default="", help="comma-separated tracks (default: g-track-1 or dirl-speedway, dirl-technical, dirl-spirals)")
    p.add_argument("--steps", type=int, default=0, help=f"paper: RL env steps per run (default {PAPER_STEPS:,}; --quick: a few hundred)")
    p.add_argument("--methods", default="dagger,bc", help="il: dagger, bc or both")
    p.add_argument("--dagger-rounds", type=int, default=None, help="il: rounds after the demonstrations (default 5)")
    p.add_argument("--expert-speed", type=float, default=None, help="il: the demonstrator's fraction of the expert's speed (default 0.7)")
    p.add_argument("--algos", default=",".join(PAPER_ALGOS), help="paper: the RL algorithms to run besides IL")
    p.add_argument("--il-from", default="", help="paper: reuse the IL stages of an `il` experiment folder "
                   "(<dir>/<track>__dagger__<seed>/il.pt) where they exist")
    p.add_argument("--dirl-config", default="", help="paper: dirl.train settings (.toml/.yaml) for the DIRL runs; "
                   "action_repeat and the il_ settings go to every run")
    p.add_argument("--out", default="", help="output folder (default runs/experiments/paper__<timestamp>)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    a = p.parse_args(argv)
    from dirl.learn.nets import flush_denormals

    flush_denormals()
    default = default_tracks()
    if a.experiment == "il":
        default = [default[0]] + [t for t in dirl.list_tracks() if t not in default[:1]]
    tracks = [t.strip() for t in a.tracks.split(",") if t.strip()] or default
    out = Path(a.out or f"runs/experiments/{a.experiment}__{time.strftime('%Y%m%d-%H%M%S')}")
    if a.experiment == "il":
        opts = {k: v for k, v in (("dagger_rounds", a.dagger_rounds), ("expert_speed", a.expert_speed)) if v is not None}
        path = run_il_study(tracks, a.seeds, a.quick, out, tuple(m.strip() for m in a.methods.split(",")), **opts)
    else:
        algos = tuple(x.strip() for x in a.algos.split(",") if x.strip())
        if unknown := [x for x in algos if x not in PAPER_ALGOS]:
            p.error(f"--algos: unknown {', '.join(unknown)}; expected some of {', '.join(PAPER_ALGOS)}")
        steps = a.steps or (None if a.quick else PAPER_STEPS)
        path = run_paper(tracks, a.seeds, a.quick, out, steps, a.progress, a.il_from, algos, a.dirl_config)
    print(f"[dirl] experiment report: {path}")


if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
