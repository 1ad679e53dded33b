"""`python -m dirl.experiments pool RUN...`: the protocol's figures pooled over several
`dirl.train` run folders, per track.

Each run folder holds its own IL baseline (the IL policy at the better of its two rates), its RL
policy (`rl/best.pt`), its final actor and the reference driver, all from the same test starts
(`eval.json`). Pooled over the runs of a track, as docs/results.md reports them:

- DIRL - IL: each test start's difference averaged over the runs, its mean and a bootstrap 95%
  CI over the starts (`evaluate.pooled_difference`), and the per-run means;
- headroom captured, mean ± sd over runs; failures of the policy and of IL, summed;
- how many policies lap from the start line and from >= 3 of the 4 lap points;
- km/h and abs(trackPos) in curves (d1 <= 10 m), the mean over runs, IL's beside;
- the same difference for the final actors.

`--against RUN...` pairs a second set of run folders with the first, run by run in the order
given (the same track; usually the same IL stage): the per-start differences of the RL policies
(first - second), and of the final actors, pooled the same way: the return (only where both
runs have the same reward: the returns of eq6 and eq7 are in different units), the speed and
abs(trackPos) in curves, and the failures of each set.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dirl.learn.evaluate import headroom_captured, pooled_average, pooled_difference
from dirl.learn.experiments import load_eval, track_label
from dirl.learn.report import ci_text, save_json, table


def load_runs(run_dirs: list[str | Path]) -> list[dict]:
    """One entry per (run folder, evaluated track): the run's IL baseline, RL policy, final actor
    and reference driver (their `eval.json` entries, arrays as arrays); the track by its name
    (a track file's stem)."""
    out = []
    for rd in map(Path, run_dirs):
        if not (rd / "summary.json").is_file() or not (rd / "eval.json").is_file():
            raise ValueError(f"{rd}: not a finished dirl.train run folder (no summary.json and eval.json)")
        s = json.loads((rd / "summary.json").read_text())
        run = s["config"]["run"]
        algo = run["algo"]
        if algo == "dagger":
            raise ValueError(f"{rd}: an IL-only run (run.algo dagger) has no RL policy to pool")
        for track, base in s["baseline"].items():
            ev = load_eval(rd, track)
            got = {name: ev.get(name) for name in (base, algo, f"{algo}-final", "reference")}
            if got[base] is None or got[algo] is None:
                raise ValueError(f"{rd}: eval.json has no {base} or {algo} on {track}")
            # A track file named by another path (../shared/tracks/x.xml, /work/shared/tracks/x.xml) is the same track.
            out.append({"run": rd.name, "run_dir": str(rd), "track": track_label(track), "reward": run["reward"], "algo": algo,
                        "baseline": base, "il": got[base], "policy": got[algo], "final": got[f"{algo}-final"],
                        "reference": got["reference"]})
    return out


def _lapping(e: dict) -> bool:
    return bool(e["start_line_lap"]) and int(e["lap_points_lapped"]) >= 3


def pool(runs: list[dict]) -> dict[str, dict]:
    """Per track, the pooled figures of `runs` (from `load_runs`)."""
    out = {}
    for track in dict.fromkeys(r["track"] for r in runs):
        rs = [r for r in runs if r["track"] == track]
        if len({r["reward"] for r in rs}) > 1:
            raise ValueError(f"{track}: runs with different rewards ({', '.join(sorted({r['reward'] for r in rs}))}) "
                             "do not pool (their returns are in different units); give them to --against")
        if len({r["algo"] for r in rs}) > 1:
            raise ValueError(f"{track}: runs of different algorithms ({', '.join(sorted({r['algo'] for r in rs}))}) "
                             "do not pool; give them to --against")
        if len({len(r["il"]["test_returns"]) for r in rs}) > 1:
            raise ValueError(f"{track}: the runs were evaluated from different numbers of test starts")
        heads = [headroom_captured(float(r["policy"]["test_return"]), float(r["il"]["test_return"]),
                                   float(r["reference"]["test_return"])) for r in rs if r["reference"] is not None]
        fin = [r for r in rs if r["final"] is not None]
        out[track] = {
            "runs": [r["run"] for r in rs], "algo": rs[0]["algo"], "reward": rs[0]["reward"],
            "il_return": float(np.mean([r["il"]["test_return"] for r in rs])),
            "il_failures": sum(int(r["il"]["test_failures"]) for r in rs),
            "reference_return": float(np.mean([r["reference"]["test_return"] for r in rs if r["reference"] is not None]))
            if any(r["reference"] is not None for r in rs) else float("nan"),
            "policy_return": float(np.mean([r["policy"]["test_return"] for r in rs])),
            "paired": pooled_difference([r["policy"]["test_returns"] - r["il"]["test_returns"] for r in rs]),
            "headroom": heads,
            "failures": sum(int(r["policy"]["test_failures"]) for r in rs),
            "lapping": sum(_lapping(r["policy"]) for r in rs),
            "il_lapping": sum(_lapping(r["il"]) for r in rs),
            "speed_curves_kmh": float(np.nanmean([r["policy"]["speed_curves_kmh"] for r in rs])),
            "il_speed_curves_kmh": float(np.nanmean([r["il"]["speed_curves_kmh"] for r in rs])),
            "abs_trackpos_curves": float(np.nanmean([r["policy"]["abs_trackpos_curves"] for r in rs])),
            "il_abs_trackpos_curves": float(np.nanmean([r["il"]["abs_trackpos_curves"] for r in rs])),
            "final_paired": pooled_difference([r["final"]["test_returns"] - r["il"]["test_returns"] for r in fin])
            if fin else None,
            "final_failures": sum(int(r["final"]["test_failures"]) for r in fin),
        }
        out[track]["per_run"] = [
            {"run": r["run"], "baseline": r["baseline"], "il_return": float(r["il"]["test_return"]),
             "il_failures": int(r["il"]["test_failures"]), "against_il": d,
             "failures": int(r["policy"]["test_failures"]), "line_lap": bool(r["policy"]["start_line_lap"]),
             "points": int(r["policy"]["lap_points_lapped"])} for r, d in zip(rs, out[track]["paired"]["per_seed"], strict=True)]
    return out


#: What `against` compares, per test start: (eval.json field, digits in the text).
AGAINST_FIELDS = (("test_returns", 0), ("test_speed_curves_kmh", 1), ("test_abs_trackpos_curves", 3))


def against(first: list[dict], second: list[dict]) -> dict[str, dict]:
    """Per track, the RL policies of `first` against those of `second`, paired run by run and
    start by start (first - second); the final actors the same way where both runs have one."""
    if len(first) != len(second):
        raise ValueError(f"--against: {len(second)} run-track pairs against {len(first)}; give as many runs, in pairs")
    for a, b in zip(first, second, strict=True):
        if a["track"] != b["track"]:
            raise ValueError(f"--against: {a['run']} ({a['track']}) is paired with {b['run']} ({b['track']})")
    out = {}
    for track in dict.fromkeys(r["track"] for r in first):
        pairs = [(a, b) for a, b in zip(first, second, strict=True) if a["track"] == track]
        same = all(a["reward"] == b["reward"] for a, b in pairs)
        out[track] = {"pairs": [(a["run"], b["run"]) for a, b in pairs],
                      "rewards": (pairs[0][0]["reward"], pairs[0][1]["reward"])}
        for which in ("policy", "final"):
            if any(a[which] is None or b[which] is None for a, b in pairs):
                out[track][which] = None
                continue
            figs = {"failures": (sum(int(a[which]["test_failures"]) for a, _ in pairs),
                                 sum(int(b[which]["test_failures"]) for _, b in pairs))}
            for field, _ in AGAINST_FIELDS:
                if (field == "test_returns" and not same) or any(field not in a[which] or field not in b[which]
                                                                 for a, b in pairs):
                    continue
                figs[field] = pooled_average([a[which][field] for a, _ in pairs], [b[which][field] for _, b in pairs])
            out[track][which] = figs
    return out


def _mean_sd(xs: list[float]) -> str:
    xs = [x for x in xs if np.isfinite(x)]
    if not xs:
        return "-"
    return f"{np.mean(xs):.2f} ± {np.std(xs, ddof=1):.2f}" if len(xs) > 1 else f"{xs[0]:.2f}"


def markdown(pooled: dict[str, dict], vs: dict[str, dict] | None = None) -> str:
    """The pooled table (docs/results.md's columns), the per-run figures and, with `vs`, the
    paired comparison."""
    rows = []
    for track, p in pooled.items():
        rows.append({
            "track": track, "policy": p["algo"], "reward": p["reward"], "runs": len(p["runs"]),
            "IL baseline (failures)": f"{p['il_return']:,.0f} ({p['il_failures']})",
            "reference": f"{p['reference_return']:,.0f}",
            "policy - IL, pooled (95% CI)": ci_text(p["paired"]),
            "headroom, mean ± sd": _mean_sd(p["headroom"]),
            "failures (IL)": f"{p['failures']} ({p['il_failures']})",
            "lapping from the line and >= 3 of 4 points (IL)": f"{p['lapping']} of {len(p['runs'])} ({p['il_lapping']})",
            "km/h in curves (IL)": f"{p['speed_curves_kmh']:.1f} ({p['il_speed_curves_kmh']:.1f})",
            "the final actor instead (failures)": "-" if p["final_paired"] is None
            else f"{ci_text(p['final_paired'])} ({p['final_failures']})"})
    out = ["## Pooled over the runs", "", table(rows, list(rows[0])), "", "## Per run", ""]
    per = [{"track": t, **r, "against_il": f"{r['against_il']:+,.0f}", "il_return": f"{r['il_return']:,.0f}",
            "line_lap": "yes" if r["line_lap"] else "no", "points": f"{r['points']}/4"}
           for t, p in pooled.items() for r in p["per_run"]]
    out += [table(per, list(per[0])), ""]
    if vs:
        out += ["## Against the second set (first - second, paired by run and start)", ""]
        vrows = []
        for track, v in vs.items():
            for which, label in (("policy", "the runs' policies"), ("final", "the final actors")):
                f = v[which]
                if f is None:
                    continue
                row = {"track": track, "what": label, "rewards": " - ".join(v["rewards"]), "pairs": len(v["pairs"]),
                       "failures": f"{f['failures'][0]} - {f['failures'][1]}"}
                for field, digits in AGAINST_FIELDS:
                    row[field.removeprefix("test_").replace("_", " ")] = "-" if f.get(field) is None else ci_text(f[field], digits)
                vrows.append(row)
        out += [table(vrows, list(vrows[0])), ""]
    return "\n".join(out)


def run_pool(run_dirs: list[str], against_dirs: list[str], out: Path | None) -> str:
    """`experiments pool`: prints the tables; with `out`, writes pool.md and pool.json there."""
    runs = load_runs(run_dirs)
    pooled = pool(runs)
    vs = against(runs, load_runs(against_dirs)) if against_dirs else None
    md = markdown(pooled, vs)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "pool.md").write_text("# Pooled runs\n\n" + "Runs: " + ", ".join(map(str, run_dirs)) + "\n\n" + md)
        save_json(out / "pool.json", {"runs": run_dirs, "against": against_dirs, "pooled": pooled, "vs": vs})
    return md
