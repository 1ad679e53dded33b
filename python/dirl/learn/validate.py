"""`python -m dirl.experiments validate RUN... [--against RUN...]`: finished `dirl.train` run
folders driven from the validation starts, where an option is decided.

The protocol keeps three sets of starts apart (docs/learning.md, "Evaluation"): checkpoints
and DAgger rounds are chosen on the selection starts (`evaluate.SELECTION_SEED`), figures are
reported from the test starts (`evaluate.TEST_SEED`), and a change of option or default (a
hypothesis, written down with its rule before its runs) is decided on the validation starts
(`evaluate.VALIDATION_SEED`), so that neither the choice of a checkpoint nor the report is
also the test of the option.

Each run's policy (`rl/best.pt`) and its IL policy, at its own 20 ms and at the run's action
repeat, drive from `eval.starts` validation starts for `eval.seconds` each (the run's own
settings). Each drive is kept in `<run>/eval/validation__<track>__<policy>.npz` with the
digest of its weights, and reused. Per track, over the runs:

- without `--against`: the policy against its IL baseline (the better of IL's two rates on
  these starts), each start's difference averaged over the runs with a bootstrap 95% CI
  (`evaluate.pooled_difference`), failures summed;
- with `--against RUN...`: the policies of RUN... (first) against those of the second set, run
  by run in the order given, start by start (first - second), the same way.

A RUN may also name another checkpoint of a run folder, `RUN/rl/latest.pt` (the final actor)
or `RUN/rl/tests/<test>.pt` (the weights of test drive <test> of its tests.csv), which then
drives in place of its best.pt: `validate RUN/rl/latest.pt --against RUN` decides between two
ways of choosing a run's policy. Each run's row also gives where its checkpoint was taken and
its selection figures.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from dirl.learn.evaluate import (
    VALIDATION_SEED,
    actions_in,
    evaluation_key,
    from_starts,
    net_policy,
    pooled_difference,
)
from dirl.learn.experiments import track_label
from dirl.learn.report import ci_text, save_json, table


def _drive(run: Path, track: str, name: str, act, k: int, weights: Path, cfg) -> dict:
    """One policy's drives from the validation starts of `track`, kept in the run's eval/ folder."""
    from dirl.learn.storage import load_keyed, recorded_digest, save_dataset

    kw = dict(reward=cfg.run.reward, starts=cfg.eval.starts, seconds=cfg.eval.seconds, image_size=list(cfg.run.image_size),
              seed=VALIDATION_SEED)
    key = evaluation_key(track, name, k, recorded_digest(weights) or "", **kw)
    path = run / "eval" / f"validation__{Path(track).name}__{name}.npz"
    if (found := load_keyed(path, key)) is not None:
        return {"returns": found[0]["returns"], "failed": found[0]["failed"]}
    h = actions_in(cfg.eval.seconds, k)
    d = from_starts(act, track, cfg.eval.starts, VALIDATION_SEED, h, cfg.run.reward, k, tuple(cfg.run.image_size))
    out = {"returns": np.asarray(d.returns[h], np.float64), "failed": np.array([f != "none" for f in d.failure])}
    path.parent.mkdir(parents=True, exist_ok=True)
    save_dataset(path, out, {"key": key})
    return out


def checkpoint_of(path: str | Path) -> tuple[Path, Path]:
    """(run folder, RL checkpoint) of a `validate` argument: a run folder (its rl/best.pt, the
    run's policy) or an RL checkpoint file of a run folder (rl/latest.pt: the final actor;
    rl/tests/<test>.pt: the weights of test drive <test> of tests.csv)."""
    path = Path(path)
    if path.suffix == ".pt":
        if not path.is_file():
            raise ValueError(f"{path}: no such checkpoint")
        run = path.parent.parent.parent if path.parent.name == "tests" else path.parent.parent
        if path.parent.name not in ("rl", "tests") or not (run / "config.toml").is_file():
            raise ValueError(f"{path}: not a checkpoint in a dirl.train run folder's rl/ or rl/tests/")
        return run, path
    if not (path / "rl" / "best.pt").is_file():
        raise ValueError(f"{path}: no rl/best.pt; not a finished dirl.train run of an RL algorithm")
    return path, path / "rl" / "best.pt"


def drive_run(run: str | Path, il: bool = True) -> list[dict]:
    """One entry per evaluated track of a finished run folder: its policy's (best.pt; or the
    checkpoint named, `checkpoint_of`) drives from the validation starts and, with `il`, its IL
    baseline's (the better of its two rates there), with the checkpoint's place and selection
    figures."""
    from dirl.learn.pipeline import il_file_for, load_run
    from dirl.learn.storage import load_checkpoint

    run, file = checkpoint_of(run)
    ck = load_checkpoint(file)
    learner, il_net, cfg = load_run(run, ck)
    policy, k, il_file = learner.policy(), cfg.rl.action_repeat, il_file_for(cfg, run)
    # best.pt keeps its test drive; another checkpoint taken at a test drive (latest.pt after the last) finds it in its tests.
    test = ck.get("test") or next((t for t in ck["tests"] if t["env_steps"] == ck["env_steps"]), None)
    chosen = {"env_steps": int(ck["env_steps"]), "selection_return": float(test["selection_return"]) if test else float("nan"),
              "selection_failures": int(test["selection_failures"]) if test else -1}
    name = cfg.run.algo if file.name == "best.pt" else f"{cfg.run.algo}@{file.stem}"
    out = []
    for track in cfg.test_tracks:
        entry = {"run": run.name if file.name == "best.pt" else str(file.relative_to(run.parent)), "track": track_label(track),
                 "algo": cfg.run.algo, "reward": cfg.run.reward,
                 "policy": _drive(run, track, name, policy, k, file, cfg), "best": chosen, "il": None}
        if il and il_net is not None:
            rates = dict.fromkeys((1, k) if cfg.eval.il_at_k else (1,))
            ils = {r: _drive(run, track, "il" if r == 1 else f"il@k{r}", net_policy(il_net), r, il_file, cfg) for r in rates}
            r = max(ils, key=lambda r: ils[r]["returns"].mean())
            entry |= {"il": ils[r], "il_rate": r}
        out.append(entry)
    return out


def validate(first: list[dict], second: list[dict] | None = None) -> dict[str, dict]:
    """Per track: `first`'s policies against their IL baselines, or (with `second`, paired
    entry by entry) against `second`'s policies, start by start."""
    if second is not None and len(first) != len(second):
        raise ValueError(f"--against: {len(second)} run-track pairs against {len(first)}; give as many runs, in pairs")
    out = {}
    for track in dict.fromkeys(e["track"] for e in first):
        idx = [i for i, e in enumerate(first) if e["track"] == track]
        a = [first[i] for i in idx]
        if second is None:
            b, vs = [e["il"] for e in a], "IL"
            if any(x is None for x in b):
                raise ValueError(f"{track}: a run without an IL stage has no IL baseline; give --against")
        else:
            b, vs = [second[i]["policy"] for i in idx], "second"
            for x, y in zip(a, (second[i] for i in idx), strict=True):
                if x["track"] != y["track"]:
                    raise ValueError(f"--against: {x['run']} ({x['track']}) is paired with {y['run']} ({y['track']})")
                if x["reward"] != y["reward"]:
                    raise ValueError(f"{track}: {x['run']} and {y['run']} have different rewards; their returns do not compare")
        if len({len(x["policy"]["returns"]) for x in a} | {len(y["returns"]) for y in b}) > 1:
            raise ValueError(f"{track}: the runs were driven from different numbers of validation starts")
        diffs = [x["policy"]["returns"] - y["returns"] for x, y in zip(a, b, strict=True)]
        out[track] = {"vs": vs, "runs": [x["run"] for x in a], "against": None if second is None else [second[i]["run"] for i in idx],
                      "paired": pooled_difference(diffs),
                      "failures": (sum(int(x["policy"]["failed"].sum()) for x in a), sum(int(y["failed"].sum()) for y in b)),
                      "per_run": [{"run": x["run"], "return": float(x["policy"]["returns"].mean()),
                                   "failures": int(x["policy"]["failed"].sum()), "vs_return": float(y["returns"].mean()),
                                   "vs_failures": int(y["failed"].sum()), "difference": float(d.mean()), **x["best"]}
                                  for x, y, d in zip(a, b, diffs, strict=True)]}
    return out


def markdown(res: dict[str, dict]) -> str:
    rows, per = [], []
    for track, v in res.items():
        what = "policy - IL" if v["vs"] == "IL" else "first - second"
        rows.append({"track": track, "runs": len(v["runs"]), f"{what}, pooled (95% CI)": ci_text(v["paired"]),
                     "failures (of the other)": f"{v['failures'][0]} ({v['failures'][1]})"})
        for i, r in enumerate(v["per_run"]):
            per.append({"track": track, "run": r["run"], "against": "IL" if v["against"] is None else v["against"][i],
                        "return (failures)": f"{r['return']:,.0f} ({r['failures']})",
                        "the other's (failures)": f"{r['vs_return']:,.0f} ({r['vs_failures']})",
                        "difference": f"{r['difference']:+,.0f}", "taken at": f"{r['env_steps']:,}",
                        "its selection return (failures)": f"{r['selection_return']:,.0f} ({r['selection_failures']})"})
    return "\n".join(["## From the validation starts, pooled over the runs", "", table(rows, list(rows[0])), "",
                      "## Per run", "", table(per, list(per[0])), ""])


def run_validate(run_dirs: list[str], against_dirs: list[str], out: Path | None) -> str:
    """`experiments validate`: prints the tables; with `out`, writes validation.md and validation.json there."""
    first = [e for r in run_dirs for e in drive_run(r, il=not against_dirs)]
    second = [e for r in against_dirs for e in drive_run(r, il=False)] if against_dirs else None
    res = validate(first, second)
    md = markdown(res)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "validation.md").write_text(f"# From the validation starts (seed {VALIDATION_SEED})\n\nRuns: "
                                           + ", ".join(map(str, run_dirs))
                                           + (f"; against: {', '.join(map(str, against_dirs))}" if against_dirs else "")
                                           + "\n\n" + md)
        save_json(out / "validation.json", {"runs": run_dirs, "against": against_dirs, "validation": res})
    return md
