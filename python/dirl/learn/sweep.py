"""`python -m dirl.sweep FILE.toml`: a grid or random search over any training option, on Ray Tune.

Each trial is one `dirl.train` run (`pipeline.run`) with the file's settings and its own
values of the swept options, a Tune trial that declares `cpus_per_trial` CPUs (its PyTorch
threads) and a GPU share where the cluster has GPUs. At every test drive of its RL stage
(`eval.every` env steps, and one before learning) the trial reports to Tune (`tune.report`):
`env_steps`, `episodes`, `selection_return`, `selection_failures`, `laps`, `distance_m` and
`score`, the selection ranking of `evaluate.selection_score` (fewer failures from the
selection starts, then the higher mean return) as one number: selection_return - 1e9 x
selection_failures. Tune's schedulers stop trials on these (ASHA: `[scheduler] name = "asha"`,
on `metric`, by `env_steps`); the test starts are never reported, so nothing is chosen on them.
Runs whose algorithm has no RL stage (il, dagger) report their DAgger rounds' test drives
instead (`round`, `labels` and the same figures).

The file (configs/sweep-example.toml is one):

    name = "anchor"            # Tune's experiment name (default: the file's name and the time)
    storage = "runs/sweeps"    # Tune's storage_path: a folder every node sees (local, a shared mount)
    quick = false              # dirl.train's --quick budgets under [config]
    samples = 1                # Tune's num_samples: random draws (with a grid: the grid this many times)
    metric = "score"           # score, selection_return, selection_failures, laps, distance_m
    mode = "max"
    cpus_per_trial = 1
    gpus_per_trial = 0.25      # default: 0.25 where the cluster has GPUs, else 0
    retries = 3                # tries after the first of a trial whose worker died
    max_concurrent = 0         # trials at once at most (0: as many as the CPUs allow)
    [config]                   # dirl.train settings of every trial: [config.run], [config.rl], ...
    [grid]                     # every combination: "rl.il_anchor" = [2.5, 10.0], "run.seed" = [0, 1]
    [random]                   # drawn: "rl.actor_lr" = { loguniform = [1e-5, 1e-3] }, { choice = [...] }
    [scheduler]                # name = "asha" (or fifo, hyperband, median_stopping_rule) and its options

Everything is checked before anything runs: an unknown option names itself (with the nearest
names), and every grid value and a few draws of each distribution go through the config's own
checks. Results: Tune's experiment folder `<storage>/<name>/` (a folder a trial with
result.json, progress.csv, params.json; Tune's state), the trials' run folders in
`<storage>/<name>/runs/<trial id>/` (a trial whose worker died continues there, as
`dirl.train --resume`), and `summary.csv` and `summary.md` there, one row a trial.
"""
from __future__ import annotations

import argparse
import contextlib
import difflib
import json
import os
import time
import tomllib
import traceback
from dataclasses import dataclass
from pathlib import Path

from dirl.learn.config import QUICK, TrainConfig, from_dict, merge, nest, option_names

SAMPLERS = ("uniform", "quniform", "loguniform", "qloguniform", "randn", "qrandn", "randint", "qrandint",
            "lograndint", "qlograndint", "choice")
"""The distributions of `[random]`: Tune's sampling functions of the same names."""
SCHEDULERS = {"fifo": "fifo", "asha": "async_hyperband", "async_hyperband": "async_hyperband",
              "hyperband": "hyperband", "median_stopping_rule": "median_stopping_rule"}
"""`[scheduler] name`: Tune's schedulers that need no checkpoints of their own."""
METRICS = ("score", "selection_return", "selection_failures", "laps", "distance_m")
FAILURE_WEIGHT = 1e9
"""`score` = selection_return - FAILURE_WEIGHT x selection_failures."""
KEYS = {"name", "storage", "quick", "samples", "metric", "mode", "cpus_per_trial", "gpus_per_trial", "retries",
        "max_concurrent", "config", "grid", "random", "scheduler"}
OWNED = ("run.out", "run.progress")
"""Set by the sweep for each trial (its run folder, no progress bar)."""


@dataclass
class Sweep:
    """A checked sweep file."""

    name: str
    storage: str
    base: dict
    grid: dict
    random: dict
    samples: int
    metric: str
    mode: str
    cpus_per_trial: float
    gpus_per_trial: float | None
    retries: int
    max_concurrent: int
    scheduler: dict

    def param_space(self) -> dict:
        """Tune's param_space: option name -> `tune.grid_search(values)` or a distribution."""
        from ray import tune

        space = {k: tune.grid_search(list(v)) for k, v in self.grid.items()}
        return space | {k: _domain(k, spec) for k, spec in self.random.items()}

    def make_scheduler(self):
        from ray import tune

        opts = dict(self.scheduler)
        name = SCHEDULERS[opts.pop("name", "fifo")]
        if name == "async_hyperband":
            # By env steps; a trial's last test drive (at rl.steps, up to a step of every car more)
            # stays below max_t, so that a trial ASHA keeps finishes its run and its evaluation.
            rl = from_dict(TrainConfig, self.base).rl
            steps, cars = max(self.grid.get("rl.steps", [rl.steps])), max(self.grid.get("rl.num_envs", [rl.num_envs]))
            opts.setdefault("time_attr", "env_steps")
            opts.setdefault("max_t", steps + cars)
        return tune.create_scheduler(name, **opts)


def _flat_options(table: dict, prefix: str = "") -> dict:
    """Dotted option name -> value of a [grid] or [random] table, whether its keys are quoted
    ("rl.batch_size") or TOML's dotted keys (rl.batch_size, which TOML nests)."""
    out = {}
    for k, v in table.items():
        name = prefix + str(k)
        if isinstance(v, dict) and not (len(v) == 1 and next(iter(v)) in SAMPLERS) and f"{name}." in _PREFIXES:
            out |= _flat_options(v, name + ".")
        else:
            out[name] = v
    return out


_NAMES = option_names()
_PREFIXES = {n[: i + 1] for n in _NAMES for i, c in enumerate(n) if c == "."}


def _check_name(name: str, where: str) -> None:
    if name not in _NAMES:
        near = difflib.get_close_matches(name, _NAMES, n=3)
        raise ValueError(f"{where}: unknown option {name!r}" + (f" (did you mean {', '.join(near)}?)" if near else ""))
    if name in OWNED:
        raise ValueError(f"{where}: {name} is set by the sweep for each trial")


def _check_value(base: dict, name: str, value, where: str) -> None:
    try:
        from_dict(TrainConfig, merge(base, nest({name: value})))
    except ValueError as e:
        raise ValueError(f"{where} {name} = {value!r}: {e}") from None


def _domain(name: str, spec):
    from ray import tune

    if not (isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in SAMPLERS):
        raise ValueError(f"[random] {name}: a table of one distribution, e.g. {{ loguniform = [1e-5, 1e-3] }} "
                         f"(one of {', '.join(SAMPLERS)}), got {spec!r}")
    kind, args = next(iter(spec.items()))
    if not isinstance(args, list) or not args:
        raise ValueError(f"[random] {name}: {kind} takes a list of its arguments, got {args!r}")
    try:
        return tune.choice(args) if kind == "choice" else getattr(tune, kind)(*args)
    except (TypeError, ValueError, AssertionError) as e:
        raise ValueError(f"[random] {name}: {kind}{tuple(args)}: {e}") from None


def load_sweep(path: str | Path, quick: bool | None = None, storage: str | None = None, name: str | None = None) -> Sweep:
    """The sweep of a TOML file, checked (ValueError naming the problem); `quick`, `storage`
    and `name` override the file's."""
    path = Path(path)
    try:
        d = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as e:
        raise ValueError(f"{path}: {e}") from None
    if unknown := sorted(set(d) - KEYS):
        raise ValueError(f"{path}: unknown key(s) {', '.join(unknown)}; a sweep file has {', '.join(sorted(KEYS))}")
    quick = bool(d.get("quick", False)) if quick is None else quick
    base_dict = merge(QUICK if quick else {}, d.get("config", {}))
    try:
        from_dict(TrainConfig, base_dict, where="config.")
    except ValueError as e:
        raise ValueError(f"{path}: [config] {e}") from None
    for n in OWNED:
        sec, key = n.split(".")
        if key in d.get("config", {}).get(sec, {}):
            raise ValueError(f"{path}: [config] {n} is set by the sweep for each trial")
    grid = _flat_options(d.get("grid", {}))
    rand = _flat_options(d.get("random", {}))
    if not grid and not rand:
        raise ValueError(f"{path}: nothing to sweep: give [grid] or [random] options")
    if both := sorted(set(grid) & set(rand)):
        raise ValueError(f"{path}: {', '.join(both)} in both [grid] and [random]")
    for n, values in grid.items():
        _check_name(n, f"{path}: [grid]")
        if not isinstance(values, list) or not values:
            raise ValueError(f"{path}: [grid] {n}: a list of values, got {values!r}")
        for v in values:
            _check_value(base_dict, n, v, f"{path}: [grid]")
    for n, spec in rand.items():
        _check_name(n, f"{path}: [random]")
        dom = _domain(n, spec)
        for _ in range(5):
            _check_value(base_dict, n, dom.sample(), f"{path}: [random] a draw of")
    metric, mode = d.get("metric", "score"), d.get("mode", "max")
    if metric not in METRICS:
        raise ValueError(f"{path}: metric {metric!r}: one of {', '.join(METRICS)}")
    if mode not in ("max", "min"):
        raise ValueError(f"{path}: mode {mode!r}: max or min")
    sched = dict(d.get("scheduler", {}))
    sname = sched.get("name", "fifo")
    if sname not in SCHEDULERS:
        raise ValueError(f"{path}: [scheduler] name {sname!r}: one of {', '.join(SCHEDULERS)}")
    samples, retries, conc = d.get("samples", 1), d.get("retries", 3), d.get("max_concurrent", 0)
    for key, v in (("samples", samples), ("retries", retries), ("max_concurrent", conc)):
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if key == "samples" else 0):
            raise ValueError(f"{path}: {key} = {v!r}: an integer >= {1 if key == 'samples' else 0}")
    cpus, gpus = d.get("cpus_per_trial", 1), d.get("gpus_per_trial")
    if not isinstance(cpus, (int, float)) or cpus <= 0:
        raise ValueError(f"{path}: cpus_per_trial = {cpus!r}: a number > 0")
    if gpus is not None and not (isinstance(gpus, (int, float)) and 0 <= gpus <= 1):
        raise ValueError(f"{path}: gpus_per_trial = {gpus!r}: a share in [0, 1]")
    storage = storage or d.get("storage", "runs/sweeps")
    if "://" in str(storage):
        raise ValueError(f"{path}: storage {storage!r}: a folder every node sees (a local disk for one machine, a "
                         "shared mount for a cluster); the trials write their run folders and checkpoints in place")
    sweep = Sweep(name=name or d.get("name") or f"{path.stem}__{time.strftime('%Y%m%d-%H%M%S')}",
                  storage=str(storage), base=base_dict, grid=grid, random=rand,
                  samples=samples, metric=metric, mode=mode, cpus_per_trial=float(cpus),
                  gpus_per_trial=None if gpus is None else float(gpus), retries=retries, max_concurrent=conc,
                  scheduler=sched)
    _check_scheduler(sweep, path)
    return sweep


def _check_scheduler(sweep: Sweep, path: Path) -> None:
    """The [scheduler] options against the scheduler's own parameters (Tune's create_scheduler
    drops unknown ones silently)."""
    import inspect

    from ray.tune.schedulers import SCHEDULER_IMPORT

    opts = {k: v for k, v in sweep.scheduler.items() if k != "name"}
    cls = SCHEDULER_IMPORT[SCHEDULERS[sweep.scheduler.get("name", "fifo")]]
    cls = cls() if inspect.isfunction(cls) else cls
    params = set(inspect.signature(cls).parameters) - {"metric", "mode"}
    if unknown := sorted(set(opts) - params):
        raise ValueError(f"{path}: [scheduler] unknown option(s) {', '.join(unknown)} of {sweep.scheduler.get('name', 'fifo')} "
                         f"(it takes {', '.join(sorted(params)) or 'none'})")
    try:
        sweep.make_scheduler()
    except (TypeError, ValueError, AssertionError) as e:
        raise ValueError(f"{path}: [scheduler] {e}") from None


def _trial_dirname(trial) -> str:
    """A trial's folder in Tune's experiment folder: its trial id (as its run folder's name)."""
    return trial.trial_id


def _storage_root(sweep: Sweep) -> str:
    return str(Path(sweep.storage).resolve())


def _metrics(stage: str, s: dict) -> dict | None:
    if stage == "test":
        m = {"env_steps": int(s["env_steps"]), "episodes": int(s["episodes"])}
        ret, fails = float(s["selection_return"]), int(s["selection_failures"])
        laps, dist = int(s["laps"]), float(s["distance_m"])
    elif stage == "round_done":
        m = {"round": int(s["round"]), "labels": int(s["labels"])}
        ret, fails = float(s["eval_selection_return"]), int(s["eval_selection_failures"])
        laps, dist = int(s["eval_laps"]), float(s["eval_distance_m"])
    else:
        return None
    return m | {"selection_return": ret, "selection_failures": fails, "laps": laps, "distance_m": dist,
                "score": ret - FAILURE_WEIGHT * fails}


def _trial(params: dict, base: dict, runs: str, threads: int) -> None:
    """One trial (Tune's function trainable): the run of `base` with `params` (dotted option ->
    value) in its run folder, reporting each test drive. A real error is written to the run
    folder's error.txt and ends the trial (Tune does not retry it); a dead worker is Tune's to
    retry, and the retry continues the run folder."""
    from ray import tune

    from dirl.learn import pipeline
    from dirl.learn.nets import flush_denormals

    flush_denormals()
    ctx = tune.get_context()
    run = Path(runs) / ctx.get_trial_id()
    run.mkdir(parents=True, exist_ok=True)
    with open(run / "tries.jsonl", "a") as f:
        f.write(json.dumps({"pid": os.getpid(), "time": time.time(), "params": params}) + "\n")
    cfg = merge(base, nest(params), {"run": {"progress": False}})
    il_only = cfg.get("run", {}).get("algo") in ("il", "dagger")
    stopped = []

    def listener(stage: str, s: dict) -> None:
        if (m := _metrics(stage, s)) is not None and (stage == "test" or il_only):
            try:
                tune.report(m)
            except SystemExit:  # the scheduler stopped the trial: Tune ends it so
                stopped.append(True)
                raise

    with open(run / "log.txt", "a", buffering=1) as logf, contextlib.redirect_stdout(logf), \
            contextlib.redirect_stderr(logf):
        try:
            pipeline.run(from_dict(TrainConfig, cfg), resume=str(run), threads=threads, listener=listener)
        except BaseException:  # noqa: B036 -- a run's own error ends its trial, unretried
            if stopped:
                raise
            err = traceback.format_exc()
            print(err, flush=True)
            (run / "error.txt").write_text(err)


def run_sweep(sweep: Sweep, address: str = "", local_cpus: int | None = None) -> Path:
    """Runs `sweep` on Ray Tune (connected as `distributed.connect`), then writes summary.csv
    and summary.md beside Tune's results; returns summary.md's path (or URI)."""
    from dirl.learn.distributed import RayOptions, connect, gpu_share

    opts = RayOptions(address, sweep.cpus_per_trial, sweep.gpus_per_trial, sweep.retries, local_cpus)
    started = connect(opts)
    from ray import tune

    try:
        root = _storage_root(sweep)
        runs = f"{root}/{sweep.name}/runs"
        gpus = gpu_share(opts)
        trainable = tune.with_resources(
            tune.with_parameters(_trial, base=sweep.base, runs=runs, threads=max(1, int(sweep.cpus_per_trial))),
            {"cpu": sweep.cpus_per_trial, "gpu": gpus})
        tuner = tune.Tuner(trainable, param_space=sweep.param_space(),
                           tune_config=tune.TuneConfig(metric=sweep.metric, mode=sweep.mode,
                                                       scheduler=sweep.make_scheduler(), num_samples=sweep.samples,
                                                       max_concurrent_trials=sweep.max_concurrent or None,
                                                       trial_dirname_creator=_trial_dirname),
                           run_config=tune.RunConfig(name=sweep.name, storage_path=root,
                                                     failure_config=tune.FailureConfig(max_failures=sweep.retries)))
        results = tuner.fit()
        return write_summary(sweep, results, runs)
    finally:
        if started:
            import ray

            ray.shutdown()


def _trial_rows(sweep: Sweep, results, runs: str) -> list[dict]:
    better = max if sweep.mode == "max" else min
    rows = []
    for r in results:
        m = r.metrics or {}
        trial_id = Path(r.path).name
        run = Path(runs) / trial_id
        config = r.config
        if config is None and (run / "tries.jsonl").is_file():  # no report: the params it ran with
            config = json.loads((run / "tries.jsonl").read_text().splitlines()[0])["params"]
        params = {k: (config or {}).get(k) for k in (*sweep.grid, *sweep.random)}
        best = None
        df = r.metrics_dataframe
        if df is not None and len(df) and sweep.metric in df:
            i = df[sweep.metric].idxmax() if better is max else df[sweep.metric].idxmin()
            best = df.loc[i]
        if (run / "error.txt").is_file():
            status, note = "failed", (run / "error.txt").read_text().strip().splitlines()[-1]
        elif r.error is not None:
            status, note = "failed", str(r.error).strip().splitlines()[-1]
        elif (run / "summary.json").is_file():
            status, note = "done", ""
        else:
            status, note = "stopped", "stopped early by the scheduler"
        tries = len((run / "tries.jsonl").read_text().splitlines()) if (run / "tries.jsonl").is_file() else 0
        rows.append({"trial": trial_id, "status": status, **params, "tries": tries,
                     "test drives": int(m.get("training_iteration", 0)), "env steps": m.get("env_steps", ""),
                     f"best {sweep.metric}": float(best[sweep.metric]) if best is not None else "",
                     "best selection return": float(best["selection_return"]) if best is not None else "",
                     "best selection failures": int(best["selection_failures"]) if best is not None else "",
                     "best at env steps": int(best["env_steps"]) if best is not None and "env_steps" in best else "",
                     "last selection return": m.get("selection_return", ""),
                     "last selection failures": m.get("selection_failures", ""), "last laps": m.get("laps", ""),
                     "run folder": str(run), "note": note})
    key = f"best {sweep.metric}"
    sign = -1 if sweep.mode == "max" else 1
    rows.sort(key=lambda r: (r[key] == "", sign * r[key] if r[key] != "" else 0))
    return rows


def write_summary(sweep: Sweep, results, runs: str) -> Path:
    """summary.csv and summary.md of a finished sweep (Tune's ResultGrid): one row a trial,
    best first by the metric over its test drives."""
    from dirl.learn.report import table, write_csv

    rows = _trial_rows(sweep, results, runs)
    root = Path(runs).parent
    write_csv(root / "summary.csv", rows)
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "stopped", "failed")}
    sched = sweep.scheduler.get("name", "fifo")
    md = [f"# Sweep {sweep.name}", "",
          f"{len(rows)} trials ({counts['done']} done, {counts['stopped']} stopped early by {sched}, {counts['failed']} "
          f"failed), ranked by the best `{sweep.metric}` ({sweep.mode}) of their test drives from the selection starts; "
          f"`score` = selection return - {FAILURE_WEIGHT:.0e} x selection failures (fewer failures first, as "
          "`evaluate.selection_score`). Grid: " + (", ".join(f"{k} in {v}" for k, v in sweep.grid.items()) or "none")
          + "; random: " + (", ".join(f"{k} ~ {v}" for k, v in sweep.random.items()) or "none")
          + f"; {sweep.samples} sample(s). Tune's results: `{root}`; each trial's run folder (its report, from the "
          "test starts, is in the folder, never used for a choice): `runs/<trial>`.", "",
          table(rows, [c for c in rows[0] if c != "run folder"]) if rows else "(no trials)"]
    (root / "summary.md").write_text("\n".join(md) + "\n")
    return root / "summary.md"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m dirl.sweep", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", help="the sweep's TOML file")
    p.add_argument("--quick", action="store_true", default=None, help="dirl.train's --quick budgets (as quick = true)")
    p.add_argument("--storage", default=None, help="Tune's storage path (default: the file's storage, else runs/sweeps)")
    p.add_argument("--name", default=None, help="the experiment's name (default: the file's name, else <stem>__<time>)")
    p.add_argument("--ray", default="", metavar="ADDRESS",
                   help="a Ray cluster (`auto`, ray://host:10001); default: start one on this machine")
    p.add_argument("--ray-local-cpus", type=int, default=None, help="CPUs of the Ray started without --ray (default all)")
    a = p.parse_args(argv)
    try:
        sweep = load_sweep(a.file, a.quick, a.storage, a.name)
    except ValueError as e:
        raise SystemExit(f"python -m dirl.sweep: {e}") from None
    from dirl.learn.nets import flush_denormals

    flush_denormals()
    path = run_sweep(sweep, a.ray, a.ray_local_cpus)
    print(f"[dirl] sweep summary: {path}")


__all__ = ["Sweep", "load_sweep", "run_sweep", "write_summary", "main"]
