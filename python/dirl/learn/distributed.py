"""The runs of a study, one after another in this process or as Ray tasks: `execute(jobs, ray)`.

A study (`dirl.experiments paper`, `il`, ...) is a list of `Job`s, each a run's settings (a
nested `TrainConfig` mapping), its run folder, fixed before the first try (`reserve_run_dir`),
the jobs whose results it needs (`after`: a `paper` RL run needs its IL stage's il.pt) and the
function that carries it out (`train`, `pipeline.run`, by default).

Without `RayOptions` the jobs run in their order in this process, and an error stops the
study, as a plain loop of `pipeline.run` calls would. With them each job is a Ray task
(`ray.remote`) that declares its resources (`cpus_per_run` CPUs, which are also its PyTorch
threads, and a GPU share where the cluster has GPUs); a job starts when the jobs it needs
have finished, so a study fills every CPU Ray has. Then:

- Faults. A task whose worker process dies (killed, out of memory, node lost) is retried by
  Ray (`max_retries`, `RayOptions.retries`), in the same run folder, which it continues as
  `python -m dirl.train --resume RUN` does: the IL stage from il/il.pt when it was written,
  the RL stage from rl/latest.pt (at most `run.checkpoint_every_s` of training is lost). An
  exception in a run (a bad option, a NaN, a missing file) is not retried
  (`retry_exceptions=False`): the task returns it with its traceback, the jobs that need it
  are skipped, and every other job goes on. Each try appends a line (pid, host, time) to the
  run folder's `tries.jsonl`; a task writes its output to the run folder's `log.txt`.
- Live progress. Each task reports to a Ray actor (`_Board`): when it starts (try, host)
  and after each test drive (DAgger's round tests; the RL stage's periodic test drives: env
  steps, selection return and failures, laps). The driver polls the actor, prints every
  change, and keeps `progress.md` and `progress.json` in the study folder current; the
  outcomes go in `runs.json`, and `runs_section` gives the report's lines on the runs that
  were retried or failed.

Run folders must be on a filesystem every Ray worker sees at the same path: the local disk
with a one-machine Ray (the default: `ray.init` on this machine, its node address 127.0.0.1),
a shared mount (NFS, ...) on a cluster (docs/distributed.md).
"""
from __future__ import annotations

import contextlib
import importlib
import json
import os
import socket
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

DEFAULT_GPU_SHARE = 0.25
"""A run's GPU share where the cluster has GPUs and `RayOptions.gpus_per_run` is not given:
four runs share a GPU (the simulator renders and steps on the CPU; a run's networks are small)."""


@dataclass
class Job:
    """One run of a study."""

    name: str
    """Unique within the study; progress and reports name the run by it."""
    config: dict
    """Its settings: a nested `TrainConfig` mapping (`config.from_dict`)."""
    run_dir: str
    """Its run folder, fixed before the first try (a retry continues it)."""
    after: tuple[str, ...] = ()
    """Names of earlier jobs that must have succeeded before this one starts."""
    fn: str = "dirl.learn.distributed:train"
    """`module:function` called as `function(job, threads=..., listener=...)` -> a picklable result."""
    args: dict = field(default_factory=dict)
    """Extra settings for `fn`."""


@dataclass
class Outcome:
    """What became of a job: status `done` (with `result`), `failed` (with `error`, a traceback
    or Ray's reason) or `skipped` (a job it needs did not succeed)."""

    name: str
    run_dir: str
    status: str
    result: object = None
    error: str = ""
    tries: int = 0
    wall_s: float = 0.0

    @property
    def retried(self) -> bool:
        return self.tries > 1


@dataclass(frozen=True)
class RayOptions:
    """Where and how a study's runs go on Ray."""

    address: str = ""
    """"": start a Ray on this machine (node address 127.0.0.1, no dashboard); `auto`: the cluster this
    machine belongs to (`ray start`); `ray://host:10001`: a cluster by Ray Client."""
    cpus_per_run: float = 1.0
    """CPUs a run declares (Ray's `num_cpus`); its PyTorch threads are this many (at least 1)."""
    gpus_per_run: float | None = None
    """GPU share a run declares (`num_gpus`; None: `DEFAULT_GPU_SHARE` where the cluster has
    GPUs, else 0). Ray sets CUDA_VISIBLE_DEVICES, and `run.device auto` picks the GPU."""
    retries: int = 3
    """Tries after the first of a run whose worker died (Ray's `max_retries`)."""
    local_cpus: int | None = None
    """CPUs of the Ray this starts when `address` is "" (default: every core)."""
    poll_s: float = 2.0
    """Seconds between the driver's looks at the progress board."""

    def __post_init__(self):
        if not self.cpus_per_run > 0:
            raise ValueError(f"--ray-cpus: a run needs more than 0 CPUs, got {self.cpus_per_run}")
        if self.gpus_per_run is not None and not 0 <= self.gpus_per_run <= 1:
            raise ValueError(f"--ray-gpus: a GPU share in [0, 1], got {self.gpus_per_run}")
        if self.retries < 0:
            raise ValueError(f"--ray-retries: must be >= 0, got {self.retries}")
        if self.local_cpus is not None and self.local_cpus < self.cpus_per_run:
            raise ValueError(f"--ray-local-cpus {self.local_cpus}: fewer than the {self.cpus_per_run:g} CPUs of a run")


def reserve_run_dir(config: dict) -> str:
    """Checks `config` (a nested `TrainConfig` mapping: ValueError naming a bad option) and
    creates its run folder now, as `pipeline.run` would name it (`run.out`/<track>__<algo>__
    <seed>__<time>), so that every try of the run uses the same folder."""
    from dirl.learn.config import TrainConfig, from_dict
    from dirl.learn.pipeline import run_dir_for

    while True:
        d = run_dir_for(from_dict(TrainConfig, config))
        try:
            d.mkdir(parents=True)
            return str(d)
        except FileExistsError:  # taken by another study since run_dir_for looked
            continue


def train(job: Job, threads: int | None = None, listener=None) -> dict:
    """A job's run by `pipeline.run`, in its run folder: from scratch when the folder is empty,
    else continued from its last checkpoint (`dirl.train --resume`). Returns its summary."""
    from dirl.learn import pipeline
    from dirl.learn.config import TrainConfig, from_dict

    return pipeline.run(from_dict(TrainConfig, job.config), resume=job.run_dir, threads=threads, listener=listener)


def _function(path: str) -> Callable:
    module, _, name = path.partition(":")
    return getattr(importlib.import_module(module), name)


def _check_jobs(jobs: list[Job]) -> None:
    seen: set[str] = set()
    for j in jobs:
        if j.name in seen:
            raise ValueError(f"two jobs named {j.name!r}")
        if missing := [a for a in j.after if a not in seen]:
            raise ValueError(f"job {j.name!r} needs {', '.join(missing)}, which is not an earlier job")
        seen.add(j.name)


def _drop_empty(run_dir: str) -> None:
    """Removes a reserved run folder that no try wrote to."""
    with contextlib.suppress(OSError):
        Path(run_dir).rmdir()


def execute(jobs: list[Job], ray: RayOptions | None = None, *, threads: int | None = None,
            status_dir: str | Path | None = None, on_done: Callable[[Job, Outcome], None] | None = None,
            log: Callable[[str], None] = print) -> list[Outcome]:
    """Runs `jobs` and returns their outcomes, in the jobs' order. `ray` None: one after
    another in this process, `threads` PyTorch threads each (default every core); the first
    error propagates (the run folders reserved for jobs that did not start are removed).
    With `ray`: as Ray tasks (the module's docstring); `status_dir` receives progress.md,
    progress.json and runs.json. `on_done(job, outcome)` is called as each job finishes."""
    _check_jobs(jobs)
    try:
        if ray is not None:
            return _execute_on_ray(jobs, ray, threads, Path(status_dir) if status_dir else None, on_done, log)
        out: list[Outcome] = []
        for job in jobs:
            t0 = time.perf_counter()
            res = _function(job.fn)(job, threads=threads, listener=None)
            out.append(Outcome(job.name, job.run_dir, "done", res, tries=1, wall_s=time.perf_counter() - t0))
            if on_done is not None:
                on_done(job, out[-1])
        return out
    finally:
        for job in jobs:  # the reserved folders of runs that never started
            _drop_empty(job.run_dir)


# --- on Ray ------------------------------------------------------------------------------

def connect(opts: RayOptions) -> bool:
    """Connects to Ray as `opts.address` says, unless this process already is; returns whether
    this call started the connection (the caller then shuts it down). Ray's usage statistics
    are off unless RAY_USAGE_STATS_ENABLED says otherwise."""
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    import ray

    if ray.is_initialized():
        return False
    if opts.address:
        ray.init(address=opts.address, log_to_driver=False)
    else:
        ray.init(num_cpus=opts.local_cpus or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                 _node_ip_address="127.0.0.1", object_store_memory=256 << 20)
    return True


def gpu_share(opts: RayOptions) -> float:
    """A run's GPU share: `opts.gpus_per_run`, else `DEFAULT_GPU_SHARE` where the cluster has GPUs."""
    import ray

    if opts.gpus_per_run is not None:
        return opts.gpus_per_run
    return DEFAULT_GPU_SHARE if ray.cluster_resources().get("GPU", 0) > 0 else 0.0


class _Board:
    """The study's live progress, one entry a job; written by the tasks, read by the driver."""

    def __init__(self):
        self.runs: dict[str, dict] = {}
        self.version = 0

    def update(self, name: str, fields: dict) -> None:
        self.runs.setdefault(name, {}).update(fields)
        self.version += 1

    def snapshot(self) -> tuple[int, dict]:
        return self.version, self.runs


def _test_figures(stage: str, s: dict) -> dict | None:
    """A progress event's test-drive figures for the board, or None for other events."""
    if stage == "test":
        return {"test": f"{s['env_steps']} env steps", "selection_return": float(s["selection_return"]),
                "selection_failures": int(s["selection_failures"]), "laps": int(s["laps"])}
    if stage == "round_done":
        return {"test": f"IL round {s['round']}", "selection_return": float(s["eval_selection_return"]),
                "selection_failures": int(s["eval_selection_failures"]), "laps": int(s["eval_laps"])}
    return None


def _tries(run_dir: str) -> int:
    p = Path(run_dir) / "tries.jsonl"
    return sum(1 for line in p.read_text().splitlines() if line.strip()) if p.is_file() else 0


def _task(job: Job, threads: int, board, *needed: Outcome) -> Outcome:
    """A job in a Ray worker: its try is recorded, its output goes to the run folder's
    log.txt, its progress to the board; an exception is returned as a failed outcome (not
    retried); a dead worker is Ray's to retry."""
    from dirl.learn.nets import flush_denormals

    flush_denormals()  # before PyTorch's thread pool starts: the flag is per thread, inherited
    t0 = time.perf_counter()
    if bad := [n.name for n in needed if n.status != "done"]:
        _drop_empty(job.run_dir)
        return Outcome(job.name, job.run_dir, "skipped", error=f"needs {', '.join(bad)}, which did not succeed")
    run = Path(job.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    with open(run / "tries.jsonl", "a") as f:
        f.write(json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "time": time.time()}) + "\n")
    tries = _tries(job.run_dir)
    board.update.remote(job.name, {"state": "running", "try": tries, "host": socket.gethostname(), "pid": os.getpid()})

    def listener(stage: str, s: dict) -> None:
        if (figs := _test_figures(stage, s)) is not None:
            board.update.remote(job.name, figs)

    with open(run / "log.txt", "a", buffering=1) as logf, contextlib.redirect_stdout(logf), \
            contextlib.redirect_stderr(logf):
        print(f"[dirl] {job.name}: try {tries} on {socket.gethostname()}, pid {os.getpid()}", flush=True)
        try:
            res = _function(job.fn)(job, threads=threads, listener=listener)
        except BaseException:  # noqa: B036 -- a run's error (SystemExit included) is its outcome
            err = traceback.format_exc()
            print(err, flush=True)
            return Outcome(job.name, job.run_dir, "failed", error=err, tries=tries, wall_s=time.perf_counter() - t0)
    return Outcome(job.name, job.run_dir, "done", res, tries=tries, wall_s=time.perf_counter() - t0)


def _progress_table(jobs: list[Job], runs: dict) -> str:
    from dirl.learn.report import table

    rows = []
    for j in jobs:
        r = runs.get(j.name, {})
        rows.append({"run": j.name, "state": r.get("state", "waiting"), "try": r.get("try", ""), "host": r.get("host", ""),
                     "latest test drive": r.get("test", ""), "selection return": r.get("selection_return", ""),
                     "failures": r.get("selection_failures", ""), "laps": r.get("laps", ""),
                     "run folder": Path(j.run_dir).name})
    return table(rows, list(rows[0]) if rows else [])


def _execute_on_ray(jobs: list[Job], opts: RayOptions, threads: int | None, status_dir: Path | None,
                    on_done, log) -> list[Outcome]:
    started = connect(opts)
    import ray

    try:
        gpus = gpu_share(opts)
        threads = threads or max(1, int(opts.cpus_per_run))
        board = ray.remote(num_cpus=0)(_Board).remote()
        # A fresh worker process a run (max_calls=1): no state carried over between runs.
        task = ray.remote(num_cpus=opts.cpus_per_run, num_gpus=gpus, max_retries=opts.retries, retry_exceptions=False,
                          max_calls=1)(_task)
        res = ray.cluster_resources()
        gpu_note = f", {res.get('GPU', 0):g} GPUs" if gpus else ""
        share = f", {gpus:g} GPU" if gpus else ""
        log(f"[ray] {len(jobs)} runs on {res.get('CPU', 0):g} CPUs{gpu_note}: {opts.cpus_per_run:g} CPUs{share} and "
            f"{threads} PyTorch thread(s) a run, up to {opts.retries} retries of a run whose worker dies")
        refs = {}
        for job in jobs:
            refs[job.name] = task.options(name=job.name).remote(job, threads, board, *(refs[a] for a in job.after))
        index = {j.name: i for i, j in enumerate(jobs)}
        pending = {refs[j.name]: j for j in jobs}
        outcomes: dict[str, Outcome] = {}
        seen: dict[str, dict] = {}
        version = -1
        try:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=len(pending), timeout=opts.poll_s)
                for ref in sorted(ready, key=lambda r: index[pending[r].name]):
                    job = pending.pop(ref)
                    try:
                        oc = ray.get(ref)
                    except ray.exceptions.RayError as e:  # the worker died more often than retries allow, ...
                        bad = [a for a in job.after if outcomes.get(a) and outcomes[a].status != "done"]
                        oc = (Outcome(job.name, job.run_dir, "skipped", error=f"needs {', '.join(bad)}, which did not succeed")
                              if bad else Outcome(job.name, job.run_dir, "failed", error=str(e), tries=_tries(job.run_dir)))
                    outcomes[job.name] = oc
                    board.update.remote(job.name, {"state": oc.status, "try": oc.tries or ""})
                    if on_done is not None:
                        on_done(job, oc)
                v, runs = ray.get(board.snapshot.remote())
                if v != version:
                    version = v
                    for name, r in runs.items():
                        if r != seen.get(name):
                            log(_change_line(name, r, seen.get(name, {})))
                            seen[name] = dict(r)
                    if status_dir is not None:
                        _write_progress(status_dir, jobs, runs)
        except BaseException:
            for ref in pending:
                ray.cancel(ref)
            raise
        _, runs = ray.get(board.snapshot.remote())
        if status_dir is not None:
            _write_progress(status_dir, jobs, runs)
        out = [outcomes[j.name] for j in jobs]
        if status_dir is not None:
            (status_dir / "runs.json").write_text(json.dumps(
                [{k: v for k, v in asdict(o).items() if k != "result"} for o in out], indent=2))
        counts = {s: sum(o.status == s for o in out) for s in ("done", "failed", "skipped")}
        log(f"[ray] {counts['done']} runs done, {counts['failed']} failed, {counts['skipped']} skipped; "
            f"{sum(o.retried for o in out)} retried")
        return out
    finally:
        if started:
            ray.shutdown()


def _change_line(name: str, r: dict, before: dict) -> str:
    when = time.strftime("%H:%M:%S")
    if r.get("test") and r.get("test") != before.get("test"):
        return (f"[ray] {when} {name}: test drive at {r['test']}: selection return {r['selection_return']:,.0f}, "
                f"{r['selection_failures']} failures, laps {r['laps']}")
    where = f" (try {r['try']}, {r['host']})" if r.get("state") == "running" and r.get("host") else ""
    return f"[ray] {when} {name}: {r.get('state', 'waiting')}{where}"


def _write_progress(status_dir: Path, jobs: list[Job], runs: dict) -> None:
    status_dir.mkdir(parents=True, exist_ok=True)
    counts = {}
    for j in jobs:
        s = runs.get(j.name, {}).get("state", "waiting")
        counts[s] = counts.get(s, 0) + 1
    head = ", ".join(f"{n} {s}" for s, n in counts.items())
    (status_dir / "progress.md").write_text(f"# Progress, {time.strftime('%Y-%m-%d %H:%M:%S')}\n\n{head}\n\n"
                                            + _progress_table(jobs, runs) + "\n")
    (status_dir / "progress.json").write_text(json.dumps({"time": time.time(), "runs": {
        j.name: {"run_dir": j.run_dir, "state": "waiting", **runs.get(j.name, {})} for j in jobs}}, indent=2))


def runs_section(outcomes: list[Outcome]) -> list[str]:
    """Markdown lines on the runs that were retried or failed (none: no lines): a table, then
    each failure's traceback or reason."""
    from dirl.learn.report import table

    odd = [o for o in outcomes if o.retried or o.status != "done"]
    if not odd:
        return []
    rows = [{"run": o.name, "status": o.status, "tries": o.tries, "run folder": Path(o.run_dir).name,
             "note": "retried: its worker died, and it continued from its last checkpoint" if o.retried and o.status == "done"
             else o.error.strip().splitlines()[-1] if o.error else ""} for o in odd]
    md = ["## Runs retried or failed", "",
          "A run whose worker died was retried in its run folder from its last checkpoint; a run that raised an "
          "error was not retried, and the runs that needed it were skipped.", "",
          table(rows, ["run", "status", "tries", "run folder", "note"]), ""]
    for o in odd:
        if o.status == "failed":
            md += [f"### {o.name}", "", "```", o.error.strip(), "```", ""]
    return md


def append_runs_section(report: Path, outcomes: list[Outcome]) -> None:
    """Appends `runs_section` to a study's report (nothing when every run went through at once)."""
    if lines := runs_section(outcomes):
        with open(report, "a") as f:
            f.write("\n" + "\n".join(lines) + "\n")


def add_ray_arguments(p) -> None:
    """`--ray [ADDRESS]` and its options, on an argparse parser (`ray_options` reads them)."""
    g = p.add_argument_group("Ray (docs/distributed.md)")
    g.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="run the study's runs as Ray tasks: alone, on a Ray started on this machine; `auto` or "
                        "ray://host:10001, on that cluster (the --out folder must be on storage every node sees)")
    g.add_argument("--ray-cpus", type=float, default=1.0, help="CPUs a run declares, and its PyTorch threads (default 1)")
    g.add_argument("--ray-gpus", type=float, default=None,
                   help=f"GPU share a run declares (default {DEFAULT_GPU_SHARE} where the cluster has GPUs, else 0)")
    g.add_argument("--ray-retries", type=int, default=3, help="tries after the first of a run whose worker died (default 3)")
    g.add_argument("--ray-local-cpus", type=int, default=None, help="CPUs of the Ray started without ADDRESS (default all)")


def ray_options(a) -> RayOptions | None:
    """The `RayOptions` of parsed `add_ray_arguments` options; None without `--ray`."""
    if a.ray is None:
        return None
    try:
        return RayOptions(a.ray, a.ray_cpus, a.ray_gpus, a.ray_retries, a.ray_local_cpus)
    except ValueError as e:
        raise SystemExit(f"python -m dirl.experiments: {e}") from None


__all__ = ["Job", "Outcome", "RayOptions", "execute", "reserve_run_dir", "train", "connect", "runs_section",
           "append_runs_section", "add_ray_arguments", "ray_options"]
