"""`python -m dirl.experiments generalize`: one policy for many tracks, tested on TORCS tracks
it never saw.

Three disjoint sets of tracks (Debian's torcs-data must be installed: `DIRL_TORCS_DATA=1 bash
scripts/setup.sh`):
- training (`TRAIN_TRACKS`): the three built-in tracks and nine of torcs-data's;
- validation (`VALID_TRACKS`): aalborg, ruudskogen, e-track-6, michigan. Every choice of the
  runs is made on their selection starts: the DAgger round and DIRL's policy, its best.pt
  (`eval.selection_tracks`);
- test: every other torcs-data track. It is driven once, at the end, by the final
  configuration, and nothing is chosen or tuned on it.

For each seed (`--seeds`, 3; `--first-seed`) two runs of `dirl.train`, each in
`<out>/runs/<name>-s<seed>`:
- `multi-track`: IL with DAgger from images over the training tracks in one multi-track batch
  (`run.tracks`; the expert labels every car's state on its own track), then DIRL on the same
  tracks in one multi-track batch;
- `single-track`: the baseline, IL with DAgger on g-track-1 alone (the same IL settings, the
  same choice on the validation tracks), evaluated on g-track-1 and the validation and test
  tracks.

Both are evaluated by the evaluation protocol (`dirl.learn.evaluate`: test starts, failures,
distance before failure, a lap from the start line and from 4 lap points), 16 test starts a
track, IL at its 20 ms and DIRL at the run's action repeat. `generalize.md` says, track by
track and seed by seed, whether each policy laps it from the start line, how many tracks of
each set it laps, DIRL's paired difference to its IL pooled over the seeds, and shows on a map
of each test track how far each policy got from the start line. A study folder given again with
`--out` reuses its finished runs and resumes an interrupted one (`dirl.train --resume`). With
`--ray` the two runs are Ray tasks (`dirl.learn.distributed`).
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np

import dirl
from dirl.learn.config import QUICK, TrainConfig, from_dict, merge
from dirl.learn.report import ci_text, plt, save_json, table

TRAIN_TRACKS = ("dirl-speedway", "dirl-technical", "dirl-spirals", "g-track-1", "g-track-2", "g-track-3", "street-1",
                "a-speedway", "alpine-2", "e-track-3", "forza", "wheel-1")
VALID_TRACKS = ("aalborg", "ruudskogen", "e-track-6", "michigan")
SINGLE_TRACK = "g-track-1"
SETTINGS = {"il": {"num_envs": 12, "labels": 48_000, "max_updates": 2_000, "visual_randomization": 1.0},
            "eval": {"reference": False, "final": False, "il_at_k": False, "starts": 16, "workers": 2}}
"""What the experiment sets over `dirl.train`'s defaults: one IL car per training track, 16x
the labels and 3.3x the updates of a round (12 tracks instead of one; from the validation
tracks' evaluation starts, 48,000 labels a round failed from 17 of 64, 12,000 from 20 (48,000
gained +13,090 [+8,270, +18,074] paired), four cars a track from 28 and 4,000 updates a round
from 20: docs/history.md); the IL cars' looks randomised (28 of 64 selection drives failed
with it, 34 without); no reference-driver search (its headroom is a single-track question);
DIRL's policy (best.pt) only, not its final actor too, IL at its 20 ms only, not at the
run's action repeat too (in the study of 2026-12-21 IL at k = 2 was IL at 20 ms on every set:
+20 [-259, +287] over the test starts, the same failures and laps), and 16 test starts a track instead of
32 (the time: 112 policy evaluations, 41 tracks for each of the multi-track run's IL and DIRL
and 30 for the baseline, against a 3-hour budget on 2 CPU cores;
docs/benchmarks.md); the evaluations two at a time, in worker processes (`eval.workers`: the
multi-track run's evaluation is the study's longest part, and the single-track run has
finished before it starts: at 109 and 120 min in the study of 2026-12-21)."""
QUICK_SETS = (2, 1, 1)
"""`--quick`: the first 2 training tracks, 1 validation and 1 test track, on `--quick` budgets."""
POLICIES = (("single-track", "il", "IL, g-track-1 only"), ("multi-track", "il", "IL, multi-track"),
            ("multi-track", "dirl", "DIRL, multi-track"))
"""The policies reported: (run, policy of its evaluation, label); IL at its 20 ms, DIRL at the
run's action repeat."""


def test_tracks() -> list[str]:
    """Every installed torcs-data track that is neither a training nor a validation track."""
    torcs = [t for t in dirl.list_tracks() if t not in dirl.BUILTIN_TRACKS]
    missing = [t for t in (*TRAIN_TRACKS, *VALID_TRACKS) if t not in dirl.BUILTIN_TRACKS and t not in torcs]
    if missing:
        raise SystemExit(f"generalize: torcs-data's tracks {', '.join(missing)} are not installed "
                         "(DIRL_TORCS_DATA=1 bash scripts/setup.sh installs Debian's torcs-data)")
    return sorted(t for t in torcs if t not in TRAIN_TRACKS and t not in VALID_TRACKS)


def track_sets(quick: bool) -> dict[str, list[str]]:
    sets = {"training": list(TRAIN_TRACKS), "validation": list(VALID_TRACKS), "test": test_tracks()}
    if quick:
        sets = {k: v[:n] for (k, v), n in zip(sets.items(), QUICK_SETS, strict=True)}
    return sets


def run_name(kind: str, seed: int) -> str:
    """A run's folder name under `<out>/runs`: `multi-track-s0`, `single-track-s0`, ..."""
    return f"{kind}-s{seed}"


def run_configs(sets: dict[str, list[str]], quick: bool, seed: int, out: Path, progress: bool) -> dict[str, TrainConfig]:
    """One seed's two runs, by kind: the multi-track DIRL run and the single-track IL baseline."""
    train = sets["training"]
    evaluated = [*sets["validation"], *sets["test"]]
    common = {"run": {"seed": seed, "out": str(out / "runs"), "progress": progress},
              "eval": {"selection_tracks": sets["validation"]}}
    budgets = QUICK if quick else {}
    il_cars = len(train) if quick else SETTINGS["il"]["num_envs"]
    multi = from_dict(TrainConfig, merge(SETTINGS, budgets, common, {
        "run": {"algo": "dirl", "track": train[0], "tracks": train[1:]}, "il": {"num_envs": il_cars},
        "rl": {"num_envs": max(len(train), (QUICK["rl"]["num_envs"] if quick else 32))},
        "eval": {"tracks": evaluated}}))
    single = from_dict(TrainConfig, merge(SETTINGS, budgets, common, {
        "run": {"algo": "dagger", "track": SINGLE_TRACK}, "il": {"num_envs": il_cars},
        "rl": {"action_repeat": 1},  # no RL stage: driven at its labels' 20 ms only, as it is reported
        "eval": {"tracks": [t for t in evaluated if t != SINGLE_TRACK]}}))  # its own track, validation, test
    return {"multi-track": multi, "single-track": single}


def study_jobs(cfgs: dict[str, TrainConfig], out: Path) -> list:
    """The runs still to do (`cfgs`: run name -> config), as `distributed.Job`s in
    `<out>/runs/<name>`: a run with a summary.json has finished and is reused; an interrupted
    one continues from its checkpoints (`dirl.train --resume`); the runs are independent, so on
    Ray they run side by side."""
    from dirl.learn.config import to_dict
    from dirl.learn.distributed import Job

    jobs = []
    for name, cfg in cfgs.items():
        run_dir = out / "runs" / name
        if (run_dir / "summary.json").is_file():
            print(f"[generalize] reusing {run_dir}", flush=True)
        else:
            run_dir.mkdir(parents=True, exist_ok=True)
            jobs.append(Job(name, to_dict(cfg), str(run_dir)))
    return jobs


def lap_rows(sets: dict[str, list[str]], runs: dict[tuple[str, int], dict]) -> list[dict]:
    """Per track, reported policy and seed: its set, the seed and its evaluation row, with the
    per-start test returns (`runs`: (kind, seed) -> {"summary", "returns"})."""
    seeds = sorted({s for _, s in runs})
    rows = []
    for kind, tracks in sets.items():
        for t in tracks:
            for run, policy, label in POLICIES:
                for seed in seeds:
                    r = next((r for r in runs[run, seed]["summary"]["evaluation"]
                              if r["track"] == t and r["policy"] == policy), None)
                    if r is not None:
                        rows.append({"set": kind, "track": t, "label": label, "seed": seed, **r,
                                     "test_returns": runs[run, seed]["returns"][f"{t}|{policy}"]})
    return rows


def pooled_rows(rows: list[dict]) -> list[dict]:
    """Per track and reported policy, over the seeds: the mean test return; DIRL's paired
    difference to the multi-track IL of its own seed, each start's difference averaged over the
    seeds and bootstrapped over the starts (`evaluate.pooled_difference`); failures and laps
    summed; distances and speed averaged."""
    from dirl.learn.evaluate import pooled_difference

    il, dirl_ = POLICIES[1][2], POLICIES[2][2]
    out = []
    for key in dict.fromkeys((r["set"], r["track"], r["label"]) for r in rows):
        mine = [r for r in rows if (r["set"], r["track"], r["label"]) == key]
        before = [r["distance_before_failure_m"] for r in mine if np.isfinite(r["distance_before_failure_m"])]
        row = {"set": key[0], "track": key[1], "label": key[2], "seeds": len(mine),
               "test_return": float(np.mean([r["test_return"] for r in mine])),
               "failures": f"{sum(r['test_failures'] for r in mine)}/{sum(r['test_starts'] for r in mine)}",
               "distance_before_failure_m": float(np.mean(before)) if before else float("nan"),
               "line laps": f"{sum(bool(r['start_line_lap']) for r in mine)}/{len(mine)}",
               "point laps": f"{sum(r['lap_points_lapped'] for r in mine)}/{sum(r['lap_points'] for r in mine)}",
               "line distance (m)": float(np.mean([max(0.0, r["start_line_distance_m"]) for r in mine])),
               "avg_speed_kmh": float(np.mean([r["avg_speed_kmh"] for r in mine])), "vs IL": ""}
        if key[2] == dirl_:
            base = {r["seed"]: r for r in rows if (r["set"], r["track"], r["label"]) == (key[0], key[1], il)}
            pairs = [np.subtract(r["test_returns"], base[r["seed"]]["test_returns"]) for r in mine if r["seed"] in base]
            if pairs:
                row["paired"] = pooled_difference(pairs)
                row["vs IL"] = ci_text(row["paired"])
        out.append(row)
    return out


def set_differences(rows: list[dict], sets: dict[str, list[str]]) -> list[dict]:
    """Paired differences of returns over every test start of a set, pooled over the seeds
    (each start's difference averaged over them): DIRL against the multi-track IL of its seed,
    and that IL against the single-track baseline of its seed, on the tracks both drove."""
    from dirl.learn.evaluate import pooled_difference

    single, il, dirl_ = (lab for _, _, lab in POLICIES)
    seeds = sorted({r["seed"] for r in rows})
    out = []
    got = {(r["track"], r["seed"], r["label"]): r["test_returns"] for r in rows}
    for a, b in ((dirl_, il), (il, single)):
        row = {"comparison": f"{a} − {b}"}
        for kind in sets:
            tracks = [t for t in sets[kind] if all((t, s, lab) in got for s in seeds for lab in (a, b))]
            if tracks:
                d = pooled_difference([np.concatenate([np.subtract(got[t, s, a], got[t, s, b]) for t in tracks])
                                       for s in seeds])
                row[kind] = f"{ci_text(d)} ({d['n']} starts)"
            else:
                row[kind] = ""
        out.append(row)
    return out


def shares(rows: list[dict], sets: dict[str, list[str]]) -> list[dict]:
    """Per reported policy and set: how many tracks it laps from the start line, seed by seed
    (and their mean with several seeds)."""
    seeds = sorted({r["seed"] for r in rows})
    out = []
    for _, _, label in POLICIES:
        row = {"policy": label}
        for kind in sets:
            counts = []
            for seed in seeds:
                mine = [r for r in rows if r["label"] == label and r["set"] == kind and r["seed"] == seed]
                if mine:
                    counts.append((sum(bool(r["start_line_lap"]) for r in mine), len(mine)))
            if len(counts) == 1:
                (lapped, n), = counts
                row[kind] = f"{lapped}/{n} ({100 * lapped / n:.0f} %)"
            elif counts:
                row[kind] = (f"{', '.join(str(c) for c, _ in counts)} of {counts[0][1]} "
                             f"(mean {np.mean([c for c, _ in counts]):.1f})")
            else:
                row[kind] = ""
        out.append(row)
    return out


def plot_how_far(tracks: list[str], rows: list[dict], path: Path) -> Path:
    """One small map per track: how far each policy drove from the start line, every seed (a
    line to the furthest drive, a cross where each drive that did not lap left the road; a dot:
    the start line)."""
    labels = [lab for _, _, lab in POLICIES]
    colours = dict(zip(labels, ("tab:orange", "tab:blue", "tab:green"), strict=True))
    cols = min(5, len(tracks))
    nrows = -(-len(tracks) // cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(max(3.4 * cols, 7.5), 3.4 * nrows + 0.6), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for ax, t in zip(axes.ravel(), tracks, strict=False):
        track = dirl.load_track(t)
        c = track.centerline(2.0)[:, :2]
        ax.plot(*np.vstack([c, c[:1]]).T, color="0.85", lw=3)
        ax.plot(*c[0], "o", color="k", ms=4)
        for j, lab in enumerate(labels):
            mine = [r for r in rows if r["track"] == t and r["label"] == lab]
            for i, r in enumerate(sorted(mine, key=lambda r: -r["start_line_distance_m"])):
                n = int(np.clip(r["start_line_distance_m"] / 2.0, 1, len(c)))
                ax.plot(*c[:n].T, color=colours[lab], lw=2.4 - 0.7 * j, label=lab if i == 0 else None)
                if not r["start_line_lap"]:
                    ax.plot(*c[n - 1], "x", color=colours[lab], ms=7, mew=2)
        ax.set_aspect("equal")
        ax.set_title(f"{t} ({track.length / 1000:.1f} km)", fontsize=9)
    handles, names = axes.ravel()[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=len(labels), fontsize=9)
    fig.tight_layout(rect=(0, 0.6 / (3.4 * nrows + 0.6), 1, 1))
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def write_report(out: Path, sets: dict[str, list[str]], runs: dict[tuple[str, int], dict], wall: float,
                 quick: bool) -> Path:
    rows = lap_rows(sets, runs)
    seeds = sorted({s for _, s in runs})
    multi = runs["multi-track", seeds[0]]["summary"]["config"]
    plots = [plot_how_far(sets["test"], rows, out / "test_tracks_map.png")]
    pooled, lapped, by_set = pooled_rows(rows), shares(rows, sets), set_differences(rows, sets)
    per_track = []
    for kind, tracks in sets.items():
        for t in tracks:
            row = {"set": kind, "track": t}
            for _, _, lab in POLICIES:
                mine = [r for r in rows if r["track"] == t and r["label"] == lab]
                row[lab] = " / ".join("laps" if r["start_line_lap"] else f"{max(0.0, r['start_line_distance_m']):.0f} m"
                                      for r in mine)  # not "-0 m" (rolled back)
            per_track.append(row)
    timing = {name: s["summary"].get("timing_s", {}).get("total", float("nan")) for name, s in
              ((run_name(*k), v) for k, v in runs.items())}
    per_seed = " / ".join(f"seed {s}" for s in seeds)
    md = ["# One policy for many tracks", "",
          f"Training tracks ({len(sets['training'])}): {', '.join(sets['training'])}.  ",
          f"Validation tracks ({len(sets['validation'])}): {', '.join(sets['validation'])}: the DAgger rounds were chosen "
          "on their selection starts, and so was DIRL's policy (its best.pt).  ",
          f"Test tracks ({len(sets['test'])}): {', '.join(sets['test'])}: driven once, by the final configuration; "
          "nothing was chosen or tuned on them.", "",
          f"Multi-track run: IL with DAgger (round 0 and {multi['il']['dagger_rounds']} DAgger rounds of "
          f"{multi['il']['labels']:,} labels each, "
          f"{multi['il']['num_envs']} cars), then DIRL ({multi['rl']['steps']:,} env steps, {multi['rl']['num_envs']} cars). "
          f"Single-track baseline: IL with DAgger on {SINGLE_TRACK} alone, the same IL settings. "
          f"Seeds {', '.join(map(str, seeds))}: each seed trains both runs afresh (its IL stages, DAgger rounds "
          "and DIRL)." + (" `--quick` budgets and track subsets: a smoke test, not a result." if quick else ""), "",
          f"Wall time of this command {wall / 60:.1f} min; of each run's last process " + ", ".join(
              f"{k} {v / 60:.1f} min" for k, v in timing.items()) + " (a run that an earlier command finished "
          "or began counts only the process that finished it).", "",
          "## Laps from the start line", "",
          table(lapped, ["policy", "training", "validation", "test"]), "",
          f"Track by track ({per_seed}):", "",
          table(per_track, ["set", "track", *[lab for _, _, lab in POLICIES]]), "",
          "`laps`: the drive from the start line completed a lap; otherwise how far it got before it failed (or the "
          "drive's time ran out: one simulated second per 8 m of track and 60 s more"
          + (f", at most {multi['eval']['lap_seconds']:g} s)." if "lap_seconds" in multi["eval"] else ")."), "",
          "## Paired differences by set", "",
          table(by_set, ["comparison", *sets]), "",
          "Returns of the same test starts (each start's difference averaged over the seeds, bootstrap 95% CI over "
          "the starts of the set's tracks; the single-track baseline was not driven on the training tracks but its "
          "own).", "",
          "## Every track, by the evaluation protocol", "",
          table(pooled, ["set", "track", "label", "seeds", "test_return", "vs IL", "failures", "distance_before_failure_m",
                         "line laps", "point laps", "line distance (m)", "avg_speed_kmh"]), "",
          f"From {multi['eval']['starts']} test starts a track ({multi['eval']['seconds']:g} s each, `evaluate.TEST_SEED`), "
          "the same starts for every policy and seed; over the seeds: returns, distances and speeds averaged, failures "
          "and laps summed. `vs IL`: DIRL's paired difference of returns to the multi-track IL policy of its own seed "
          "(each start's difference averaged over the seeds, bootstrap 95% CI over the starts). "
          "The single-track baseline is compared with nothing here.", "",
          "## How far each policy got on the test tracks", ""] + [f"![{p.stem}]({p.name})" for p in plots]
    path = out / "generalize.md"
    path.write_text("\n".join(md) + "\n")
    save_json(out / "generalize.json", {"sets": sets, "seeds": seeds, "rows": rows, "pooled": pooled,
                                        "shares": lapped, "by_set": by_set, "wall_s": wall})
    return path


def run_generalize(out: Path, quick: bool = False, seeds=(0,), progress: bool = True, ray=None,
                   threads: int | None = None) -> Path:
    """The experiment into `out`, one multi-track run and one single-track run for each of
    `seeds`; `ray` (`distributed.RayOptions`): its runs as Ray tasks."""
    import json

    from dirl.learn.distributed import append_runs_section, execute

    sets = track_sets(quick)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    cfgs = {run_name(kind, seed): cfg for seed in seeds for kind, cfg in run_configs(sets, quick, seed, out, progress).items()}
    outcomes = execute(study_jobs(cfgs, out), ray, threads=threads, status_dir=out)
    if missing := [n for n in cfgs if not (out / "runs" / n / "summary.json").is_file()]:
        raise SystemExit(f"generalize: the runs {', '.join(missing)} did not finish (see {out / 'progress.md'}); "
                         f"giving --out {out} again continues them")
    runs = {}
    for seed in seeds:
        for kind in ("multi-track", "single-track"):
            run_dir = out / "runs" / run_name(kind, seed)
            evals = json.loads((run_dir / "eval.json").read_text())
            runs[kind, seed] = {"summary": json.loads((run_dir / "summary.json").read_text()),
                                "returns": {k: v["test_returns"] for k, v in evals.items()}}
    report = write_report(out, sets, runs, time.perf_counter() - t0, quick)
    append_runs_section(report, outcomes)
    return report


__all__ = ["run_generalize", "TRAIN_TRACKS", "VALID_TRACKS", "SINGLE_TRACK", "test_tracks"]
