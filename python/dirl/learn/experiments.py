"""`python -m dirl.experiments paper`: the paper's comparison as one command, under the
evaluation protocol; `python -m dirl.experiments il`: DAgger against behavioural cloning with
the same labels, under the same protocol.

`paper`, on three tracks (TORCS's g-track-1 when it can be found — ../shared/tracks,
$DIRL_SHARED_TRACKS or an installed torcs-data — else dirl-speedway; then dirl-technical and
dirl-spirals, or `--tracks`) with reward eq7 and `--seeds` IL seeds (3): for each track and seed
one IL stage (DAgger), then one run of each RL algorithm from it: DDPG from pixels,
DDPG-features and AMDDPG (the frozen IL encoder, a random actor), DIRL (the IL actor), and
`dirl-no-anchor`, DIRL without its pull towards the IL actor (an ablation: the anchor is DIRL's
own addition, not the paper's). On the first track also DIRL with eq6. Every RL run has the
same settings (`--config FILE`, a `dirl.train` file, over the defaults; the same exploration
noise for all) and budget (`--steps`, 160,000 env steps): they differ only in what the paper
compares, the encoder and the actor's initialisation, and in the anchor for DIRL.

Every policy is evaluated by `dirl.learn.evaluate`'s protocol (docs/learning.md): the same 32
test starts per track for every run, paired differences with bootstrap CIs, the headroom to
the reference driver, failures and laps. Writes `experiment.md` (claims, tables, figures) and
`experiment.json`.

`il` trains, on each track (g-track-1 and the built-in tracks by default), DAgger (beta 1, then
0.5, 0.25, ...) and behavioural cloning through the same loop with beta = 1 in every round: the
same labels per round, the same training after each round, the same selection starts for the
choice of the round; only who drives while the expert labels differs. Both are then evaluated
from the test starts. Writes `il.md`.

`generalize` trains one policy on twelve tracks and tests it on every other torcs-data track
(`dirl.learn.generalize`). Writes `generalize.md`.

`pool RUN...` pools finished `dirl.train` run folders per track: DIRL against each run's IL
baseline, headroom, failures, laps and curve speed over the runs (`dirl.learn.pool`), and with
`--against RUN...` a second set of runs paired with the first run by run. Prints the tables;
with `--out`, writes `pool.md` and `pool.json` there.

`validate RUN... [--against RUN...]` drives the same run folders' policies from the validation
starts (`evaluate.VALIDATION_SEED`), where a change of option is decided, and pools them the
same way (`dirl.learn.validate`); a RUN given as `RUN/rl/latest.pt` or `RUN/rl/tests/<test>.pt`
drives that checkpoint instead of the run's best.pt. Writes `validation.md` and `validation.json` with `--out`.
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import dirl
from dirl.learn.config import QUICK, TrainConfig, flatten, from_dict, load_file, merge, nest
from dirl.learn.distributed import (
    Job,
    RayOptions,
    add_ray_arguments,
    append_runs_section,
    execute,
    ray_options,
    reserve_run_dir,
)
from dirl.learn.report import ci_text, plot_learning_curves, read_csv, save_json, table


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


PAPER_ALGOS = ("ddpg", "ddpg-features", "amddpg", "dirl", "dirl-no-anchor")
#: The settings a run of `paper` gets besides `--config`: what the experiment compares.
ALGO_SETTINGS = {"ddpg": {"run": {"algo": "ddpg"}}, "ddpg-features": {"run": {"algo": "ddpg-features"}},
                 "amddpg": {"run": {"algo": "amddpg"}}, "dirl": {"run": {"algo": "dirl"}},
                 "dirl-no-anchor": {"run": {"algo": "dirl"}, "rl": {"il_anchor": 0.0}}}
DIRL_ONLY = ("rl.il_anchor", "rl.il_anchor_dims")
"""Settings of `--config` that only DIRL's runs read (the other algorithms have no IL actor)."""
EXPERIMENT_OWNED = ("run.algo", "run.track", "run.seed", "run.reward", "rl.steps", "run.out", "run.il_checkpoint",
                    "run.progress", "eval.il", "eval.reference")
"""What the experiment sets for each run itself; `--config` may not."""
PAPER_STEPS = TrainConfig().rl.steps
"""RL env steps of a run in `paper` unless `--steps`: `dirl.train`'s budget (160,000). With the
defaults DIRL dips below its IL policy in its first 10,000-20,000 env steps (docs/history.md)."""


def read_experiment_config(path: str) -> dict:
    """`--config`: the settings of every run, as a nested mapping, checked now (unknown names,
    bad values, options the experiment sets) rather than after the first IL stage."""
    from dirl.learn.config import read_file

    try:
        load_file(path)
    except ValueError as e:
        raise SystemExit(f"--config {e}") from None
    flat = flatten(read_file(path))
    if owned := sorted(k for k in flat if k in EXPERIMENT_OWNED):
        raise SystemExit(f"--config {path}: {', '.join(owned)} are set by the experiment for each run")
    return nest(flat)


def load_eval(run_dir: Path, track: str) -> dict:
    """A run folder's evaluation on `track`: policy -> its eval.json entry (arrays as arrays)."""
    import json

    d = json.loads((Path(run_dir) / "eval.json").read_text())
    return {k.split("|", 1)[1]: {f: np.asarray(v) if isinstance(v, list) else v for f, v in e.items()}
            for k, e in d.items() if k.split("|", 1)[0] == track}


def load_study(out: Path) -> dict:
    """Every run of a study folder (`out/runs/*`): (seed, track, name) -> its summary.json, with
    `run_dir`; name: il (the DAgger stage), ddpg, ddpg-features, amddpg, dirl, dirl-no-anchor,
    with -eq6 etc. for another reward."""
    import json

    runs = {}
    for path in sorted((Path(out) / "runs").glob("*/summary.json"), key=lambda p: p.parent.name.rsplit("__", 1)[-1]):
        s = json.loads(path.read_text()) | {"run_dir": str(path.parent)}
        run, rl = s["config"]["run"], s["config"]["rl"]
        name = "il" if run["algo"] == "dagger" else run["algo"]
        name += "-no-anchor" if run["algo"] == "dirl" and rl["il_anchor"] == 0 else ""
        name += "" if run["reward"] == "eq7" else f"-{run['reward']}"
        runs[(int(run["seed"]), run["track"], name)] = s
    return runs


def run_paper(tracks: list[str], seeds: int, quick: bool, out: Path, steps: int | None, progress: bool,
              il_from: str = "", algos: tuple[str, ...] = PAPER_ALGOS, config: str = "", first_seed: int = 0,
              ray: RayOptions | None = None, threads: int | None = None) -> Path:
    """The `paper` study into `out`: its runs (`paper_jobs`), one after another or on Ray
    (`ray`, `distributed.execute`), then experiment.md from every run of `out`."""
    shared = read_experiment_config(config) if config else {}
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    every = from_dict(TrainConfig, shared).rl  # the RL settings every run shares
    jobs = paper_jobs(tracks, seeds, quick, out, steps, progress, il_from, algos, shared, first_seed)
    outcomes = execute(jobs, ray, threads=threads, status_dir=out)
    wall = time.perf_counter() - t0
    notes = [f"Every RL run: {steps or 'the --quick'} env steps, exploration noise {every.noise:g}, and the settings of "
             + (f"`{config}` ({', '.join(f'{k} = {v}' for k, v in flatten(shared).items())})" if config else "dirl.train's defaults")
             + f"; {', '.join(DIRL_ONLY)} act on DIRL only. `dirl-no-anchor` is DIRL with rl.il_anchor = 0."
             + (" DDPG from pixels has no frozen encoder, so its critic sees the image, not the true state "
                "(it ignores rl.critic_sensors)." if every.critic_sensors else "")]
    path = write_experiment_report(out, tracks, load_study(out), wall, notes)
    append_runs_section(path, outcomes)
    return path


def paper_jobs(tracks: list[str], seeds: int, quick: bool, out: Path, steps: int | None, progress: bool,
               il_from: str, algos: tuple[str, ...], shared: dict, first_seed: int) -> list[Job]:
    """The runs of `paper`, in the order a serial study runs them, each checked and given its
    run folder under out/runs: per seed and track the IL stage, then the RL runs from it
    (DDPG from pixels needs no IL stage)."""
    jobs = []
    for seed in range(first_seed, first_seed + seeds):
        for ti, track in enumerate(tracks):
            base = merge(QUICK if quick else {}, shared, {"run": {"track": track, "seed": seed, "out": str(out / "runs"),
                                                                    "progress": progress, "reward": "eq7"}})
            if steps:
                base = merge(base, {"rl": {"steps": steps}})
            reuse = Path(il_from) / f"{track_label(track)}__dagger__{seed}" / "il.pt" if il_from else None
            il_cfg = merge(base, {"run": {"algo": "dagger"}})
            if reuse is not None and reuse.is_file():
                il_cfg = merge(il_cfg, {"run": {"il_checkpoint": str(reuse)}})
            il_name = f"{track_label(track)} seed {seed} il"
            il_dir = reserve_run_dir(il_cfg)
            jobs.append(Job(il_name, il_cfg, il_dir))
            il_ck = il_cfg["run"].get("il_checkpoint") or str(Path(il_dir) / "il" / "il.pt")
            runs = [(a, "eq7") for a in PAPER_ALGOS if a in algos]
            if ti == 0 and "dirl" in algos:
                runs.append(("dirl", "eq6"))
            for name, reward in runs:
                cfg = merge(base, ALGO_SETTINGS[name],
                             {"run": {"reward": reward, "il_checkpoint": il_ck if name != "ddpg" else ""},
                              "eval": {"il": False, "reference": False}})
                jobs.append(Job(f"{track_label(track)} seed {seed} {name}{'' if reward == 'eq7' else '-' + reward}", cfg,
                                reserve_run_dir(cfg), after=() if name == "ddpg" else (il_name,)))
    return jobs


def compare_runs(runs: dict, tracks: list[str]) -> dict:
    """The protocol's figures of a `paper` study, per track: the IL baseline of each seed and
    every policy's per-seed figures against it."""
    from dirl.learn.evaluate import headroom_captured, pooled_difference

    out = {}
    for track in tracks:
        per = {}
        for seed in sorted({sd for sd, t, _ in runs if t == track}):
            s = runs.get((seed, track, "il"))
            if s is None:
                continue
            il_ev = load_eval(s["run_dir"], track)
            base = s["baseline"][track]
            ref = il_ev.get("reference")
            per[seed] = {"baseline": base, "il": il_ev[base], "reference": ref, "il_rates": {
                n: e for n, e in il_ev.items() if n == "il" or n.startswith("il@")}}
            for (sd, t, name), rs in runs.items():
                if sd == seed and t == track and name != "il":
                    ev = load_eval(rs["run_dir"], track)
                    algo = rs["config"]["run"]["algo"]
                    # A run folder written before best.pt became the run's policy: `algo` is its final actor.
                    old = f"{algo}-best" in ev
                    per[seed][name] = {"policy": ev[f"{algo}-best"] if old else ev[algo],
                                       "final": ev[algo] if old else ev.get(f"{algo}-final"),
                                       "first_lap_episodes": first_lap_episodes(rs),
                                       "same_reward": rs["config"]["run"]["reward"] == "eq7"}
        rows = {}
        names = sorted({n for d in per.values() for n in d if n not in ("baseline", "il", "reference", "il_rates")},
                       key=lambda n: (PAPER_ALGOS + ("dirl-eq6",)).index(n) if n in PAPER_ALGOS + ("dirl-eq6",) else 99)
        for name in names:
            seeds_ = [sd for sd in per if name in per[sd]]
            # Returns of another reward (dirl-eq6) are in its units: no comparison with IL's eq7 returns.
            same = [sd for sd in seeds_ if per[sd][name]["same_reward"]]
            diffs = [per[sd][name]["policy"]["test_returns"] - per[sd]["il"]["test_returns"] for sd in same]
            heads = [headroom_captured(float(per[sd][name]["policy"]["test_return"]), float(per[sd]["il"]["test_return"]),
                                       float(per[sd]["reference"]["test_return"])) for sd in same if per[sd]["reference"]]
            rows[name] = {"seeds": seeds_, "paired": pooled_difference(diffs) if diffs else None,
                          "headroom": heads, "return": [float(per[sd][name]["policy"]["test_return"]) for sd in seeds_],
                          "failures": [int(per[sd][name]["policy"]["test_failures"]) for sd in seeds_],
                          "il_failures": [int(per[sd]["il"]["test_failures"]) for sd in seeds_],
                          "line_lap": [bool(per[sd][name]["policy"]["start_line_lap"]) for sd in seeds_],
                          "points": [int(per[sd][name]["policy"]["lap_points_lapped"]) for sd in seeds_],
                          "first_lap_episodes": [per[sd][name]["first_lap_episodes"] for sd in seeds_]}
        out[track] = {"per_seed": per, "rows": rows}
    return out


def _mean_sd(xs, digits: int = 2) -> str:
    xs = [x for x in xs if x is not None and np.isfinite(x)]
    if not xs:
        return "-"
    return f"{np.mean(xs):,.{digits}f} ± {np.std(xs, ddof=1):,.{digits}f}" if len(xs) > 1 else f"{xs[0]:,.{digits}f}"


def paper_claims(cmp: dict, tracks: list[str]) -> list[dict]:
    """The acceptance claims of the protocol, from `compare_runs`."""
    claims = []
    beats, heads, fails_ok, parts = [], [], [], []
    for t in tracks:
        r = cmp[t]["rows"].get("dirl")
        if r is None or r["paired"] is None:
            parts.append(f"{track_label(t)}: not run")
            beats.append(False)
            continue
        pd_ = r["paired"]
        beats.append(pd_["ci95"][0] > 0)
        heads += [float(np.mean(r["headroom"]))] if r["headroom"] else []
        fails_ok.append(sum(r["failures"]) <= sum(r["il_failures"]))
        parts.append(f"{track_label(t)}: {ci_text(pd_)} over {len(r['seeds'])} seed{'s' if len(r['seeds']) > 1 else ''} (per seed "
                     + ", ".join(f"{x:+,.0f}" for x in pd_["per_seed"]) + f"); headroom {_mean_sd(r['headroom'])}; "
                     f"failures {sum(r['failures'])} against IL's {sum(r['il_failures'])}")
    claims.append({"claim": "DIRL beats IL from the test starts on every track (paired CI above 0), captures >= 0.5 of "
                            "the headroom on average, and fails from no more starts",
                   "measured": "; ".join(parts) + (f"; mean headroom {np.mean(heads):.2f}" if heads else ""),
                   "holds": "yes" if beats and all(beats) and heads and np.mean(heads) >= 0.5 and all(fails_ok) else "no"})
    done, parts = [], []
    for t in tracks:
        r = cmp[t]["rows"].get("dirl")
        if r is None:
            continue
        ok = [line and pts >= 3 for line, pts in zip(r["line_lap"], r["points"], strict=True)]
        done += ok
        parts.append(f"{track_label(t)}: " + ", ".join(f"seed {sd}: line {'yes' if ln else 'no'}, {pts}/4 points"
                                                       for sd, ln, pts in zip(r["seeds"], r["line_lap"], r["points"], strict=True)))
    claims.append({"claim": "DIRL's policy (one checkpoint, chosen on the selection starts) laps every track from the start line and from >= 3 of 4 lap points",
                   "measured": "; ".join(parts) or "n/a", "holds": "yes" if done and all(done) else "no"})
    parts, holds, missing = [], [], set()
    fmt = lambda xs: "never" if all(x is None for x in xs) else ", ".join("-" if x is None else str(x) for x in xs)  # noqa: E731
    mean = lambda xs: None if any(x is None for x in xs) else float(np.mean(xs))  # noqa: E731
    for t in tracks:
        rows = cmp[t]["rows"]
        if "dirl" not in rows:
            continue
        dm = mean(rows["dirl"]["first_lap_episodes"])
        vs = []
        for b in ("ddpg", "amddpg"):
            if b not in rows:
                missing.add(b)
                continue
            bl = rows[b]["first_lap_episodes"]
            vs.append(f"{b} {fmt(bl)}")
            holds.append(dm is not None and (all(x is None for x in bl) or (mean(bl) is not None and dm < 0.5 * mean(bl))))
        parts.append(f"{track_label(t)}: DIRL {fmt(rows['dirl']['first_lap_episodes'])} vs " + (", ".join(vs) or "nothing"))
    # A baseline that was not run leaves the claim unmeasured against it, not refuted.
    ran = sorted({"ddpg", "amddpg"} - missing)
    if holds and not all(holds):
        verdict = "no"
    elif not holds:
        verdict = "not measured"
    else:
        verdict = "yes" if not missing else f"yes against {', '.join(ran)}; {', '.join(sorted(missing))} not run"
    claims.append({"claim": "DIRL needs fewer than half the training episodes of DDPG and AMDDPG to a first lap "
                            "(from the start line, greedy test drives; episodes per seed)",
                   "measured": "; ".join(parts) + (f" ({', '.join(sorted(missing))} not run)" if missing else "")
                   if parts else "n/a", "holds": verdict})
    claims.append(smoothness_claim(cmp, tracks[0]))
    return claims


def smoothness_claim(cmp: dict, track: str) -> dict:
    """eq7 against eq6 (DIRL): speed and |trackPos| in curves, each test start's difference
    averaged over the seeds, bootstrapped over the starts (`evaluate.pooled_average`)."""
    from dirl.learn.evaluate import pooled_average

    per = cmp[track]["per_seed"]
    seeds = [sd for sd, d in per.items() if "dirl" in d and "dirl-eq6" in d]
    if not seeds:
        return {"claim": "reward (7) drives more carefully in curves than (6)", "measured": "n/a", "holds": "no"}
    out = {}
    for key in ("test_speed_curves_kmh", "test_abs_trackpos_curves"):
        out[key] = pooled_average([per[sd]["dirl"]["policy"][key] for sd in seeds],
                                  [per[sd]["dirl-eq6"]["policy"][key] for sd in seeds])
    v, tp = out["test_speed_curves_kmh"], out["test_abs_trackpos_curves"]
    holds = v is not None and tp is not None and v["ci95"][1] < 0 and tp["ci95"][1] < 0
    fmt = lambda d, u: "n/a" if d is None else ci_text(d, u)  # noqa: E731
    return {"claim": "reward (7) drives more carefully in curves (d1 <= 10 m) than (6): slower, nearer the axis",
            "measured": f"DIRL eq7 - eq6 from the test starts, {track_label(track)}: km/h in curves {fmt(v, 1)}, "
                        f"abs(trackPos) in curves {fmt(tp, 3)}",
            "holds": "yes" if holds else "no"}


def write_experiment_report(out: Path, tracks: list[str], runs: dict, wall: float, notes=()) -> Path:
    """`experiment.md` and `experiment.json` of the runs of a study (`load_study`): every run in
    the folder, also those of earlier invocations (other seeds)."""
    from dirl.learn.evaluate import headroom_captured, paired_difference
    from dirl.learn.report import plot_test_starts_map

    cmp = compare_runs(runs, tracks)
    seeds = len({sd for sd, *_ in runs})
    rows = []
    for t in tracks:
        per = cmp[t]["per_seed"]
        for sd, d in per.items():
            for n, e in d["il_rates"].items():
                rows.append({"track": track_label(t), "seed": sd, "policy": n + (" (baseline)" if n == d["baseline"] else ""),
                             "test return": float(e["test_return"]), "against IL": "", "headroom": "",
                             "failures": f"{e['test_failures']}/{e['test_starts']}",
                             "laps (line, points)": f"{'yes' if e['start_line_lap'] else 'no'}, {e['lap_points_lapped']}/4",
                             "first lap after episodes": "", "paper 300-step return": float(e["paper_return_300"])})
            if d["reference"] is not None:
                e = d["reference"]
                rows.append({"track": track_label(t), "seed": sd, "policy": "reference driver",
                             "test return": float(e["test_return"]), "failures": f"{e['test_failures']}/{e['test_starts']}",
                             "laps (line, points)": f"{'yes' if e['start_line_lap'] else 'no'}, {e['lap_points_lapped']}/4",
                             "paper 300-step return": float(e["paper_return_300"])})
            for n, r in d.items():
                if n in ("baseline", "il", "reference", "il_rates"):
                    continue
                for label, e in ((n, r["policy"]), (f"{n} (final actor)", r["final"])):
                    if e is None:
                        continue
                    same = r["same_reward"]
                    pd_ = paired_difference(e["test_returns"], d["il"]["test_returns"]) if same else None
                    rows.append({"track": track_label(t), "seed": sd, "policy": label, "test return": float(e["test_return"]),
                                 "against IL": ci_text(pd_) if same else "(another reward)", "headroom": headroom_captured(
                                     float(e["test_return"]), float(d["il"]["test_return"]),
                                     float(d["reference"]["test_return"])) if d["reference"] and same else float("nan"),
                                 "failures": f"{e['test_failures']}/{e['test_starts']}",
                                 "laps (line, points)": f"{'yes' if e['start_line_lap'] else 'no'}, {e['lap_points_lapped']}/4",
                                 "first lap after episodes": "-" if r["first_lap_episodes"] is None else r["first_lap_episodes"],
                                 "paper 300-step return": float(e["paper_return_300"])})
    pooled = []
    for t in tracks:
        for n, r in cmp[t]["rows"].items():
            pooled.append({"track": track_label(t), "policy": n, "seeds": len(r["seeds"]),
                           "test return (mean ± sd over seeds)": _mean_sd(r["return"], 0),
                           "against IL, pooled (95% CI)": ci_text(r["paired"]) if r["paired"] else "-",
                           "headroom (mean ± sd)": _mean_sd(r["headroom"]),
                           "failures (all seeds)": f"{sum(r['failures'])} (IL {sum(r['il_failures'])})",
                           "line laps": f"{sum(r['line_lap'])}/{len(r['line_lap'])}",
                           "lap points lapped (of 4, per seed)": ", ".join(map(str, r["points"]))})
    claims = paper_claims(cmp, tracks)
    plots = []
    t1 = tracks[0]
    seed0 = min((sd for sd, t, n in runs if t == t1 and n == "dirl"), default=None)
    s0, il0 = runs.get((seed0, t1, "dirl")), runs.get((seed0, t1, "il"))
    if s0 is not None and il0 is not None:
        maps = {}
        for label, s, pol in ((f"IL ({il0['baseline'][t1]})", il0, il0["baseline"][t1]), ("DIRL", s0, "dirl")):
            with np.load(Path(s["run_dir"]) / "test_trajectories.npz") as z:
                keys = sorted((k for k in z.files if k.startswith(pol + "__")), key=lambda k: int(k.rsplit("__", 1)[1]))
                maps[label] = ([z[k] for k in keys], load_eval(s["run_dir"], t1)[pol]["test_failed"])
        plots.append(plot_test_starts_map(dirl.load_track(t1), maps, out / f"test_starts_{track_label(t1)}.png"))
        clip = Path(s0["run_dir"]) / "camera_dirl.gif"
        if clip.is_file():
            import shutil

            shutil.copy(clip, out / "camera_dirl.gif")
            plots.append(out / "camera_dirl.gif")
    curves = {}
    for (sd, t, n), s in runs.items():
        ep = Path(s["run_dir"]) / "rl" / "episodes.csv"
        if sd == seed0 and ep.is_file() and "eq6" not in n:
            curves.setdefault(t, {})[n] = read_csv(ep)
    for t, c in curves.items():
        plots.append(plot_learning_curves(c, out / f"learning_curves_{track_label(t)}.png", f"reward eq7, {track_label(t)}"))
    md = ["# The paper's experiments, measured in dirl", "",
          f"Tracks: {', '.join(track_label(t) for t in tracks)}; {seeds} IL seed(s), one RL run per IL stage and "
          f"algorithm; wall time of this invocation {wall / 60:.1f} min.", "",
          *[line for n in notes for line in (n, "")],
          "Every figure is from the test starts (32 points per track, `evaluate.TEST_SEED`, the same for every policy, "
          "24 s each) and the lap drives (start line, 4 lap points). Checkpoints and DAgger rounds were chosen on the "
          "selection starts (`evaluate.SELECTION_SEED`); nothing was tuned on the test starts. `against IL`: the mean "
          "per-start difference to the IL baseline of the same seed (the better of its two control rates), with a "
          "bootstrap 95% CI; pooled over seeds: each start's difference averaged over the seeds, bootstrapped over "
          "starts. `headroom`: (R - R_IL) / (R_reference - R_IL). The paper's 300-step return from the start line is "
          "shown as context: it measures one stretch of one track.", "",
          "## Claims", "", table(claims, ["claim", "measured", "holds"]), "",
          "## Over the seeds", "", table(pooled, list(pooled[0]) if pooled else []), "",
          "## Every policy", "", table(rows, ["track", "seed", "policy", "test return", "against IL", "headroom", "failures",
                                              "laps (line, points)", "first lap after episodes", "paper 300-step return"]),
          "", "## Figures", ""]
    md += [f"![{p.stem}]({p.name})" for p in plots]
    path = out / "experiment.md"
    path.write_text("\n".join(md) + "\n")
    save_json(out / "experiment.json", {"rows": rows, "pooled": pooled, "claims": claims, "wall_s": wall})
    return path


def il_study_run(job: Job, threads: int | None = None, listener=None) -> dict:
    """One run of `il` (a `distributed.Job` function): DAgger or BC (`job.args["method"]`) by
    `job.config` into `job.run_dir` with its rounds.csv, then its policy from the test starts
    (kept per start in evaluation.npz). A retried run reuses the stage's il.pt and its
    evaluation when they were written (a stage has no checkpoint before). Returns {"row": the
    il.md row, "evaluation": the `evaluate.Evaluation`}."""
    from dirl.learn.dagger import run_dagger
    from dirl.learn.evaluate import (
        evaluate_policy,
        evaluation_key,
        load_evaluation,
        net_policy,
        save_evaluation,
    )
    from dirl.learn.report import write_csv
    from dirl.learn.split import load_il_checkpoint
    from dirl.learn.storage import recorded_digest

    if threads:
        import torch

        torch.set_num_threads(threads)
    cfg, method, run = from_dict(TrainConfig, job.config), job.args["method"], Path(job.run_dir)
    t1 = time.perf_counter()
    if (run / "il.pt").is_file():
        net, ck = load_il_checkpoint(run / "il.pt")
        res = {"net": net, "rounds": ck.get("rounds", [])}
    else:
        log = _round_logger(f"{track_label(cfg.run.track)} {method}")
        res = run_dagger(cfg, run, progress=log if listener is None else lambda st, s: (listener(st, s), log(st, s)))
    write_csv(run / "rounds.csv", res["rounds"])
    kw = dict(reward=cfg.run.reward, starts=cfg.eval.starts, seconds=cfg.eval.seconds, image_size=cfg.run.image_size,
              lap_seconds=cfg.eval.lap_seconds)
    # Kept beside il.pt, per start, for a retried run and for pairing with other runs' policies.
    key = evaluation_key(cfg.run.track, method, 1, recorded_digest(run / "il.pt"), **kw)
    ev = load_evaluation(run / "evaluation.npz", key)
    if ev is None:
        ev = evaluate_policy(net_policy(res["net"]), cfg.run.track, method, **kw)
        save_evaluation(run / "evaluation.npz", ev, key)
    sm = ev.summary()
    sel = next(r for r in res["rounds"] if r["selected"])
    return {"evaluation": ev, "row": {
        "track": track_label(cfg.run.track), "method": method, "seed": cfg.run.seed, "labels": res["rounds"][-1]["labels"],
        "selected round": sel["round"], "test return": sm["test_return"],
        "test starts completed": f"{sm['test_starts'] - sm['test_failures']}/{sm['test_starts']}",
        "distance before failure (m)": sm["distance_before_failure_m"],
        "laps (line, points)": f"{'yes' if sm['start_line_lap'] else 'no'}, {sm['lap_points_lapped']}/4",
        "wall (s)": time.perf_counter() - t1}}


def run_il_study(tracks: list[str], seeds: int, quick: bool, out: Path,
                 methods: tuple[str, ...] = ("dagger", "bc"), ray: RayOptions | None = None, threads: int | None = None,
                 **il_options) -> Path:
    """The `il` study into `out`: one `il_study_run` per seed, track and method, one after
    another or on Ray (`ray`), then il.md."""
    from dirl.learn.evaluate import paired_difference

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    jobs = []
    for seed in range(seeds):
        for track in tracks:
            for method, beta0, decay in (("dagger", 0.5, 0.5), ("bc", 1.0, 1.0)):
                if method not in methods:
                    continue
                cfg = merge(QUICK if quick else {}, {"run": {"track": track, "seed": seed},
                                                      "il": {"beta0": beta0, "beta_decay": decay, **il_options}})
                from_dict(TrainConfig, cfg)  # checked before anything runs
                jobs.append(Job(f"{track_label(track)} {method} seed {seed}", cfg,
                                str(out / f"{track_label(track)}__{method}__{seed}"), fn="dirl.learn.experiments:il_study_run",
                                args={"method": method}))
    index = {j.name: i for i, j in enumerate(jobs)}
    done: dict[int, dict] = {}

    def finished(job: Job, oc) -> None:
        if oc.status == "done":
            done[index[job.name]] = oc.result
            save_json(out / "il.json", {"rows": [done[i]["row"] for i in sorted(done)]})

    outcomes = execute(jobs, ray, threads=threads, status_dir=out, on_done=finished)
    rows = [done[i]["row"] for i in sorted(done)]
    evs = {(j.config["run"]["seed"], j.config["run"]["track"], j.args["method"]): done[i]["evaluation"]
           for i, j in enumerate(jobs) if i in done}
    wall = time.perf_counter() - t0
    wins = []
    for seed in range(seeds):
        for track in tracks:
            a, b = evs.get((seed, track, "dagger")), evs.get((seed, track, "bc"))
            if a is None or b is None:
                continue
            pd_ = paired_difference(a.returns, b.returns)
            wins.append({"track": track_label(track), "seed": seed,
                         "completed (DAgger, BC)": f"{int((~a.test.failed).sum())}, {int((~b.test.failed).sum())}",
                         "DAgger - BC return": ci_text(pd_),
                         "DAgger completes more": "yes" if (~a.test.failed).sum() > (~b.test.failed).sum() else "no"})
    cols = ["track", "method", "seed", "labels", "selected round", "test return", "test starts completed",
            "distance before failure (m)", "laps (line, points)", "wall (s)"]
    md = ["# DAgger against behavioural cloning, the same labels", "",
          f"Tracks: {', '.join(track_label(t) for t in tracks)}; seeds: {seeds}; wall time {wall / 60:.1f} min. "
          "Each round adds the same number of expert labels; BC's rounds are driven by the expert "
          "(beta = 1), DAgger's by the learner with probability 1 - beta. The round kept was chosen on the selection "
          "starts; the figures are from the test starts (24 s each; a start is completed when its drive does not fail) "
          "and the lap drives. Nothing was tuned on the test starts.", "",
          table(rows, cols), "", "## Paired, DAgger against BC", "",
          table(wins, ["track", "seed", "completed (DAgger, BC)", "DAgger - BC return", "DAgger completes more"]), "",
          f"DAgger completed more test starts than BC on {sum(w['DAgger completes more'] == 'yes' for w in wins)} of "
          f"{len(wins)} (track, seed) pairs."]
    path = out / "il.md"
    path.write_text("\n".join(md) + "\n")
    append_runs_section(path, outcomes)
    return path


def _round_logger(what: str):
    def log(stage: str, st: dict) -> None:
        if stage == "round_done":
            print(f"[il] {what} round {st['round']}: {st['labels']} labels, selection return "
                  f"{st['eval_selection_return']:.0f}, {st['eval_selection_failures']} failures; start line "
                  f"{st['eval_distance_m']:.0f} m ({st['eval_failure']}), laps {st['eval_laps']}", flush=True)
    return log


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dirl.experiments", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("experiment", choices=["paper", "il", "generalize", "report", "pool", "validate"],
                   help="generalize: one policy for many tracks (dirl.learn.generalize); "
                   "report: rebuild experiment.md from the runs of the study folder --out; "
                   "pool: pool the dirl.train run folders RUN... per track (dirl.learn.pool); "
                   "validate: drive them from the validation starts, where an option is decided (dirl.learn.validate)")
    p.add_argument("runs", nargs="*", metavar="RUN", help="pool, validate: dirl.train run folders "
                   "(validate: also RUN/rl/latest.pt or RUN/rl/tests/<test>.pt, that checkpoint in place of its best.pt)")
    p.add_argument("--against", nargs="+", default=[], metavar="RUN",
                   help="pool, validate: run folders paired with RUN... in order (first - second, start by start)")
    p.add_argument("--quick", action="store_true", help="tiny budgets (a few minutes; CI runs this)")
    p.add_argument("--seeds", type=int, default=3, help="IL seeds per track (paper), seeds (il, generalize)")
    p.add_argument("--first-seed", type=int, default=0, help="paper: the seeds are first-seed .. first-seed + seeds - 1; "
                   "the report covers every run of --out, so a second invocation adds seeds to a study; generalize: the same")
    p.add_argument("--tracks", default="", help="comma-separated tracks (default: g-track-1 or dirl-speedway, dirl-technical, dirl-spirals)")
    p.add_argument("--steps", type=int, default=0, help=f"paper: RL env steps per run (default {PAPER_STEPS:,}; --quick: a few hundred)")
    p.add_argument("--methods", default="dagger,bc", help="il: dagger, bc or both")
    p.add_argument("--dagger-rounds", type=int, default=None, help="il: rounds after the demonstrations (default 5)")
    p.add_argument("--expert-speed", type=float, default=None, help="il: the demonstrator's fraction of the expert's speed (default 0.7)")
    p.add_argument("--algos", default=",".join(PAPER_ALGOS), help="paper: the RL algorithms to run besides IL")
    p.add_argument("--il-from", default="", help="paper: reuse the IL stages of an `il` experiment folder "
                   "(<dir>/<track>__dagger__<seed>/il.pt) where they exist")
    p.add_argument("--config", default="", help="paper: dirl.train settings (.toml/.yaml) for every run "
                   "(rl.il_anchor* act on DIRL only)")
    p.add_argument("--out", default="", help="output folder (default runs/experiments/paper__<timestamp>)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=True)
    p.add_argument("--threads", type=int, default=None, help="PyTorch threads of each run (default: every core; "
                   "with --ray, the run's --ray-cpus)")
    add_ray_arguments(p)
    a = p.parse_args(argv)
    if a.experiment in ("pool", "validate"):
        if not a.runs:
            p.error(f"{a.experiment}: name the dirl.train run folders")
        if a.experiment == "pool":
            from dirl.learn.pool import run_pool as run_it
        else:
            from dirl.learn.validate import run_validate as run_it
        try:
            print(run_it(a.runs, a.against, Path(a.out) if a.out else None))
        except (ValueError, OSError, KeyError) as e:
            p.error(f"{a.experiment}: {e}")
        return
    if a.runs or a.against:
        p.error(f"{a.experiment}: run folders and --against are for pool and validate")
    ray = ray_options(a)
    if ray is not None and a.experiment == "report":
        p.error("report: --ray runs the studies paper, il and generalize (report only reads a study's runs)")
    from dirl.learn.nets import flush_denormals

    flush_denormals()
    default = default_tracks()
    if a.experiment == "il":
        default = [default[0]] + [t for t in dirl.list_tracks() if t not in default[:1]]
    tracks = [t.strip() for t in a.tracks.split(",") if t.strip()] or default
    out = Path(a.out or f"runs/experiments/{a.experiment}__{time.strftime('%Y%m%d-%H%M%S')}")
    if a.experiment == "report":
        if not a.out:
            p.error("report: --out names the study folder")
        runs = load_study(Path(a.out))
        if not runs:
            p.error(f"report: no runs under {a.out}/runs")
        # The study's own order (the eq6 run is on the first track), other tracks after it by name.
        order = [track_label(t) for t in default]
        tracks = [t.strip() for t in a.tracks.split(",") if t.strip()] or sorted(
            {t for _, t, _ in runs}, key=lambda t: (order.index(track_label(t)) if track_label(t) in order else len(order), t))
        path = write_experiment_report(Path(a.out), tracks, runs, 0.0, ["Rebuilt from the study folder's runs."])
    elif a.experiment == "generalize":
        from dirl.learn.generalize import run_generalize

        path = run_generalize(out, a.quick, range(a.first_seed, a.first_seed + a.seeds), a.progress, ray, a.threads)
    elif a.experiment == "il":
        opts = {k: v for k, v in (("dagger_rounds", a.dagger_rounds), ("expert_speed", a.expert_speed)) if v is not None}
        path = run_il_study(tracks, a.seeds, a.quick, out, tuple(m.strip() for m in a.methods.split(",")), ray, a.threads,
                            **opts)
    else:
        algos = tuple(x.strip() for x in a.algos.split(",") if x.strip())
        if unknown := [x for x in algos if x not in PAPER_ALGOS]:
            p.error(f"--algos: unknown {', '.join(unknown)}; expected some of {', '.join(PAPER_ALGOS)}")
        steps = a.steps or (None if a.quick else PAPER_STEPS)
        path = run_paper(tracks, a.seeds, a.quick, out, steps, a.progress, a.il_from, algos, a.config, a.first_seed,
                         ray, a.threads)
    print(f"[dirl] experiment report: {path}")


if __name__ == "__main__":
    import signal as _signal

    # Ctrl-C must interrupt even when SIGINT started ignored (a background job of a shell).
    _signal.signal(_signal.SIGINT, _signal.default_int_handler)
    main()
