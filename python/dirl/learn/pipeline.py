"""`python -m dirl.train`: the DIRL pipeline (or one of its baselines) as one command.

    data -> IL with DAgger -> split -> RL (DDPG, DIRL, AMDDPG) -> evaluation -> report

With no arguments: on the built-in default track, collect expert demonstrations, train the IL
network with DAgger, split it, fine-tune with DDPG (DIRL), evaluate, and write a report, in
`runs/<track>__<algo>__<seed>__<timestamp>/`:

    config.toml          every option of the run (`--resume` rebuilds the run from it)
    il/                  dataset.npz (images, expert actions, metadata), il.pt, dagger.csv
    rl/                  episodes.csv, updates.csv, latest.pt + replay.bin (and the generation
                         before them: previous.pt + replay.previous.bin), best.pt (the run's
                         policy: the test drive chosen on the selection starts), tests.csv,
                         tests/<test>.pt (the weights of every test drive, numbered as
                         tests.csv's `test`: `experiments validate` drives any of them, so a
                         way of choosing best.pt can be studied after the run)
    tb/                  TensorBoard scalars
    eval/                each policy's evaluation on each track (<track>__<policy>.npz), kept
                         so that a run resumed during its evaluation drives only what is missing
    eval.json, summary.json, report.md, *.png

Options: `--config FILE` (TOML or YAML, the sections and keys of `--help`), `--quick` (tiny
budgets, for smoke tests), `--resume RUN` (continue a run from its last checkpoint, after a
crash or Ctrl-C, which writes one and exits cleanly; its cars start new episodes and its
exploration noise restarts, its weights, optimisers, replay, counters and random stream are
restored), then any option of the tree, e.g. `--rl.batch-size 512 --run.track g-track-1`.
"""
from __future__ import annotations

import dataclasses
import os
import signal
import sys
import threading
import time
from pathlib import Path

from dirl.learn.config import RL_ALGOS, TrainConfig, cli, save_file
from dirl.learn.progress import Bar

RL_FORMAT = "dirl-rl-checkpoint-2"


def run_dir_for(cfg: TrainConfig) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    track = Path(cfg.run.track).stem if cfg.run.track.endswith(".xml") else cfg.run.track
    d = Path(cfg.run.out) / f"{track}__{cfg.run.algo}__{cfg.run.seed}__{stamp}"
    k = 1
    while d.exists():
        d = Path(f"{d}-{k}")
        k += 1
    return d


def il_stage(cfg: TrainConfig, run: Path, bar: Bar):
    """The IL net (reused, resumed or trained with DAgger) and its round rows."""
    from dirl.learn.dagger import run_dagger
    from dirl.learn.report import write_csv
    from dirl.learn.split import load_il_checkpoint

    for path, what in ((cfg.run.il_checkpoint, "reusing"), (run / "il" / "il.pt", "resuming with")):
        if path and Path(path).is_file():
            net, ck = load_il_checkpoint(path)
            bar.log(f"[il] {what} {path}")
            return net, ck.get("rounds", [])
    if cfg.run.il_checkpoint:
        raise SystemExit(f"--run.il-checkpoint {cfg.run.il_checkpoint}: no such file")
    res = run_dagger(cfg, run / "il", progress=bar, rounds=0 if cfg.run.algo == "il" else None)
    write_csv(run / "il" / "dagger.csv", res["rounds"])
    return res["net"], res["rounds"]


def drive_test(cfg: TrainConfig, policy) -> dict:
    """A test drive during training (`evaluate.training_test`): the start line and the selection starts."""
    from dirl.learn.evaluate import training_test

    return training_test(policy, cfg.selection_tracks, reward=cfg.run.reward, action_repeat=cfg.rl.action_repeat,
                         starts=cfg.eval.selection_starts, seconds=cfg.eval.seconds, line_seconds=cfg.eval.lap_seconds,
                         image_size=cfg.run.image_size)


def rl_stage(cfg: TrainConfig, run: Path, il_net, bar: Bar):
    import dirl
    from dirl.learn.evaluate import checkpoint_score
    from dirl.learn.report import write_csv
    from dirl.learn.rl.loop import Hooks, make_state, train_rl
    from dirl.learn.storage import load_generation, save_checkpoint, save_generation

    rl = run / "rl"
    rl.mkdir(parents=True, exist_ok=True)
    resume = None
    if (found := load_generation(rl, bar.log)) is not None:
        ck, replay_path = found
        if ck.get("format") != RL_FORMAT:
            raise SystemExit(f"{rl}: checkpoint format {ck.get('format')!r}, this dirl reads {RL_FORMAT!r}")
        resume = {**ck, "ring": dirl.ReplayRing.load(str(replay_path))}
        bar.log(f"[rl] resuming at {ck['env_steps']} env steps, {len(ck['episodes'])} episodes")
    st = make_state(cfg, il_net, resume)
    tb = None
    try:
        from torch.utils.tensorboard import SummaryWriter

        tb = SummaryWriter(str(run / "tb"))
    except Exception as e:  # tensorboard missing: CSV logs only
        bar.log(f"[rl] no TensorBoard logs ({e})")
    best = [max((checkpoint_score(t) for t in st.tests), default=None)]

    def state_dict() -> dict:
        col = st.collector
        return {"format": RL_FORMAT, "algo": cfg.run.algo, "learner": st.learner.state(), "env_steps": col.steps,
                "updates": st.updates, "episodes": list(col.episodes), "tests": list(st.tests),
                "noise_rng": col.noise.rng.bit_generator.state}

    def checkpoint() -> None:
        save_generation(rl, state_dict(), st.ring.save)

    def evaluate(learner) -> dict:
        """A greedy test drive; the best so far on the selection starts (`checkpoint_score`) is
        kept in best.pt (learner's thread: the weights are those tested)."""
        ev = {k: v for k, v in drive_test(cfg, learner.policy()).items() if k != "trajectory"}
        ck = {**state_dict(), "test": ev}
        save_checkpoint(rl / "tests" / f"{len(st.tests)}.pt", {k: ck[k] for k in ("format", "algo", "learner", "env_steps", "test")})
        if best[0] is None or checkpoint_score(ev) > best[0]:
            best[0] = checkpoint_score(ev)
            save_checkpoint(rl / "best.pt", ck)
        bar("test", {"env_steps": st.collector.steps, "episodes": len(st.collector.episodes), **ev})
        return ev

    def on_log(row: dict) -> None:
        if tb is not None:
            for k, v in row.items():
                if k != "update":
                    tb.add_scalar(f"update/{k}", v, row["env_steps"])

    interrupted = {"flag": False}
    # Ctrl-C checkpoints and stops; only the main thread can take SIGINT (a Ray Tune trial runs in another).
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.getsignal(signal.SIGINT) if main_thread else None
    if main_thread:
        signal.signal(signal.SIGINT, lambda signum, frame: interrupted.update(flag=True))
    try:
        res = train_rl(cfg, st, Hooks(evaluate=evaluate, on_log=on_log, on_progress=lambda s: bar("ddpg", s),
                                      checkpoint=checkpoint, should_stop=lambda: interrupted["flag"]))
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, old)
    checkpoint()
    bar.close()
    write_csv(rl / "episodes.csv", st.collector.episodes)
    write_csv(rl / "updates.csv", st.logs)
    write_csv(rl / "tests.csv", st.tests)
    if tb is not None:
        for e in st.collector.episodes:
            tb.add_scalar("episode/return", e["return"], e["episode"])
            tb.add_scalar("episode/mean_speed_kmh", e["mean_speed_kmh"], e["episode"])
        tb.close()
    res |= {"learner": st.learner, "episodes": st.collector.episodes, "updates": st.logs, "evals": st.tests}
    return res, interrupted["flag"]


def load_learner(cfg: TrainConfig, il_net, checkpoint: Path | dict, device=None):
    """A learner of `cfg` with the weights of an RL checkpoint (latest.pt, best.pt), given as its
    file or as what `storage.load_checkpoint` read from it."""
    import torch

    from dirl.learn.rl.learner import Learner
    from dirl.learn.storage import load_checkpoint

    ck = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint)
    if ck.get("format") != RL_FORMAT:
        raise ValueError(f"{'an RL checkpoint' if ck is checkpoint else checkpoint}: checkpoint format {ck.get('format')!r}, this dirl reads {RL_FORMAT!r}")
    learner = Learner(cfg, il_net, device or torch.device("cpu"))
    learner.load_state(ck["learner"])
    return learner


def policy_from_files(cfg: TrainConfig, il_file: Path | None, checkpoint: Path | None = None):
    """A policy rebuilt from its files on the CPU: the IL net of `il_file`, or with `checkpoint`
    (an RL checkpoint) the learner's actor on that IL net (`il_file` None: a run without one, ddpg)."""
    from dirl.learn.evaluate import net_policy
    from dirl.learn.split import load_il_checkpoint

    il_net = load_il_checkpoint(il_file)[0] if il_file else None
    return net_policy(il_net) if checkpoint is None else load_learner(cfg, il_net, checkpoint).policy()


def il_file_for(cfg: TrainConfig, run: Path) -> Path:
    """The IL checkpoint a run's policies are built on: `run.il_checkpoint`, else the run's own il/il.pt."""
    return Path(cfg.run.il_checkpoint or Path(run) / "il" / "il.pt")


def load_run(run: Path, checkpoint: Path | dict | None = None):
    """A run folder's (learner with the weights of `checkpoint` (`load_learner`), default rl/latest.pt; IL net, None
    for a run without an IL stage; config), on the CPU."""
    from dirl.learn.config import saved_config
    from dirl.learn.split import load_il_checkpoint

    cfg = saved_config(run)
    cfg = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, device="cpu"))
    il_file = il_file_for(cfg, run)
    il_net = load_il_checkpoint(il_file)[0] if il_file.is_file() else None
    return load_learner(cfg, il_net, checkpoint or run / "rl" / "latest.pt"), il_net, cfg


def is_il(name: str) -> bool:
    """Whether a policy of the evaluation is the IL net (at its own rate or at the run's)."""
    return name == "il" or name.startswith("il@")


def _evaluate_to_file(cfg: TrainConfig, name: str, k: int, src: Path, il_file: Path | None, track: str,
                      path: Path, key: str, kw: dict) -> None:
    """One evaluation in a worker process (`eval.workers`): the policy rebuilt from its
    checkpoint file on the CPU, one PyTorch thread, the evaluation saved to `path` with `key`."""
    import torch

    from dirl.learn.evaluate import evaluate_policy, save_evaluation

    torch.set_num_threads(1)
    act = policy_from_files(cfg, il_file, None if is_il(name) else src)
    save_evaluation(path, evaluate_policy(act, track, name, action_repeat=k, **kw), key)


def _drive_in_workers(cfg: TrainConfig, jobs: list[tuple], il_file: Path | None, bar: Bar) -> None:
    """`jobs` (name, k, src, track, path, key, kw) in `eval.workers` spawned processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(cfg.eval.workers, mp_context=multiprocessing.get_context("spawn")) as pool:
        futures = {pool.submit(_evaluate_to_file, cfg, name, k, src, il_file, t, path, key, kw): (name, t)
                   for name, k, src, t, path, key, kw in jobs}
        for f in as_completed(futures):
            f.result()
            bar.log(f"[eval] {futures[f][0]} on {futures[f][1]}: driven by a worker")


def evaluate_stage(cfg: TrainConfig, policies: dict, bar: Bar, cache: Path | None = None,
                   sources: dict[str, Path] | None = None, il_file: Path | None = None) -> dict:
    """The evaluation protocol on the training tracks and `eval.tracks`: each policy of
    `policies` (name -> (act, action repeat)) and, with `eval.reference`, the reference driver
    (searched on the selection starts) from the test starts and on the lap drives; then each
    policy's paired difference to the baseline (the better of the IL policy's rates on the
    test starts) and the headroom it captures. A policy whose weights are a checkpoint file
    (`sources`: name -> path) has each track's evaluation kept in `cache`
    (`<track>__<policy>.npz`, with the checkpoint's digest and the settings) and reused from
    there instead of driven again (a run resumed during its evaluation). With `eval.workers` >
    1 those are driven first, in worker processes (`il_file`: the IL checkpoint a learner's
    policy is built on). Returns track -> {"evals", "rows", "baseline", "reference"}."""
    from dirl.learn.evaluate import (
        compare,
        evaluate_policy,
        evaluation_key,
        load_evaluation,
        save_evaluation,
    )
    from dirl.learn.storage import recorded_digest
    from dirl.learn.yardstick import reference_policy, search_reference

    kw = dict(reward=cfg.run.reward, starts=cfg.eval.starts, seconds=cfg.eval.seconds, image_size=cfg.run.image_size,
              lap_seconds=cfg.eval.lap_seconds)
    digests = {name: recorded_digest(Path(src)) for name, src in (sources or {}).items() if cache and name in policies}

    def kept(t, name: str, k: int) -> tuple[Path | None, str | None]:
        """Where the evaluation of `name` on `t` is kept, and its key (None: it is not kept)."""
        if not digests.get(name):
            return None, None
        return cache / f"{Path(str(t)).name}__{name}.npz", evaluation_key(t, name, k, digests[name], **kw)

    found = {}  # (track, policy) -> its kept evaluation, read once
    if cfg.eval.workers > 1:
        jobs = []
        for t in cfg.test_tracks:
            for name, (_, k) in policies.items():
                path, key = kept(t, name, k)
                if path and (ev := load_evaluation(path, key)) is not None:
                    found[t, name] = ev
                elif path:
                    jobs.append((name, k, Path(sources[name]), t, path, key, kw))
        if jobs:
            cache.mkdir(parents=True, exist_ok=True)
            _drive_in_workers(cfg, jobs, il_file, bar)
    out = {}
    for t in cfg.test_tracks:
        evals, ref = {}, None
        for name, (act, k) in policies.items():
            path, key = kept(t, name, k)
            if path and (ev := found.pop((t, name), None) or load_evaluation(path, key)) is not None:
                bar.log(f"[eval] {name} on {t}: kept in {path}")
            else:
                bar.log(f"[eval] {name} on {t}")
                ev = evaluate_policy(act, t, name, action_repeat=k, **kw)
                if path:
                    cache.mkdir(parents=True, exist_ok=True)
                    save_evaluation(path, ev, key)
            evals[name] = ev
        if cfg.eval.reference:
            bar.log(f"[eval] reference driver search on {t}")
            ref, _ = search_reference(t, cfg.run.reward, max(cfg.eval.selection_starts, 2), cfg.eval.seconds)
            evals["reference"] = evaluate_policy(reference_policy(ref), t, "reference", image=False,
                                                 expert_speed=ref["expert_speed"], **kw)
        ils = [n for n in evals if is_il(n)]
        baseline = max(ils, key=lambda n: evals[n].returns.mean()) if ils else next(iter(evals))
        out[t] = {"evals": evals, "rows": compare(evals, baseline, "reference" if ref else None),
                  "baseline": baseline, "reference": ref}
    return out


def first_lap_test(tests: list[dict]) -> dict | None:
    """The first greedy test drive that completed a lap."""
    return next((t for t in tests if int(t["laps"]) >= 1), None)


def run(cfg: TrainConfig, resume: str = "", *, threads: int | None = None, listener=None) -> dict:
    """One training run of `cfg` in a new run folder (`run_dir_for`), or continuing the run folder
    `resume` from its last checkpoint (an empty folder starts there from scratch). `threads`:
    PyTorch's CPU threads (default: every core; a Ray task passes its CPUs). `listener(stage,
    stats)` hears the run's progress events (`progress.Bar`): the IL rounds' test drives
    ("round_done") and the RL stage's ("test", called where the tested weights are the
    learner's). Returns the run's summary.json content with `run_dir`."""
    import torch

    from dirl.learn.evaluate import net_policy
    from dirl.learn.nets import pick_device
    from dirl.learn.report import camera_clip, row_ci_text, write_report

    torch.set_num_threads(threads or max(1, os.cpu_count() or 1))
    bar = Bar(cfg.run.progress, listener)
    run_dir = Path(resume) if resume else run_dir_for(cfg)
    run_dir.mkdir(parents=True, exist_ok=True)
    save_file(cfg, run_dir / "config.toml")
    bar.log(f"[dirl] run folder {run_dir}")
    wall = {}
    t0 = time.perf_counter()
    il_net, il_rounds = (None, []) if cfg.run.algo == "ddpg" else il_stage(cfg, run_dir, bar)
    wall["il"] = time.perf_counter() - t0
    device = pick_device(cfg.run.device)
    policies, rl_res = {}, None
    k = cfg.rl.action_repeat
    il_file = il_file_for(cfg, run_dir)
    sources = {}  # policy -> the checkpoint file of its weights
    if il_net is not None and (cfg.eval.il or cfg.run.algo in ("il", "dagger")):
        policies["il"] = (net_policy(il_net.to(device), device), 1)  # the rate of its labels
        if k > 1 and cfg.eval.il_at_k:
            policies[f"il@k{k}"] = (policies["il"][0], k)
        sources |= {name: il_file for name in policies}
    if cfg.run.algo in RL_ALGOS:
        t1 = time.perf_counter()
        rl_res, interrupted = rl_stage(cfg, run_dir, il_net, bar)
        wall["rl"] = time.perf_counter() - t1
        if interrupted:
            bar.log(f"[dirl] interrupted: checkpoint written; continue with --resume {run_dir}")
            raise SystemExit(130)
        # The run's policy is the test drive chosen on the selection starts (rl/best.pt, at most
        # eval.every env steps before the end); the actor at the end of training is `<algo>-final`.
        final, best = (rl_res["learner"].policy(), k), run_dir / "rl" / "best.pt"
        policies[cfg.run.algo] = (load_learner(cfg, il_net, best, device).policy(), k) if best.is_file() else final
        if best.is_file():
            sources[cfg.run.algo] = best
        if cfg.eval.final and best.is_file():
            policies[f"{cfg.run.algo}-final"] = final
    t2 = time.perf_counter()
    evals = evaluate_stage(cfg, policies, bar, run_dir / "eval", sources, il_file if il_net is not None else None)
    main = cfg.run.algo if cfg.run.algo in policies else next(iter(policies))
    clip = camera_clip(policies[main][0], cfg.run.track, run_dir / f"camera_{main}.gif", policies[main][1],
                       cfg.run.image_size)
    wall["evaluation"] = time.perf_counter() - t2
    wall["total"] = time.perf_counter() - t0
    summary = write_report(cfg, run_dir, il_rounds, rl_res, evals, wall, first_lap_test, clip)
    bar.log(f"[dirl] report: {run_dir / 'report.md'}")
    for r in summary["evaluation"]:
        vs = f", {row_ci_text(r)} against {r['vs']}" if "vs" in r else ""
        bar.log(f"  {r['policy']:>14} on {r['track']}: {cfg.eval.seconds:g} s return {r['test_return']:.0f} from "
                f"{r['test_starts']} test starts{vs}, {r['test_failures']} failures; laps from the start line: "
                f"{'yes' if r['start_line_lap'] else 'no'}, from {r['lap_points_lapped']}/{r['lap_points']} points")
    bar.log(f"  total time {wall['total']:.0f} s")
    summary["run_dir"] = str(run_dir)
    return summary


def main(argv: list[str] | None = None) -> None:
    from dirl.learn.nets import flush_denormals

    flush_denormals()
    cfg, resume = cli(argv, __doc__)
    try:
        run(cfg, resume)
    except KeyboardInterrupt:  # outside the RL stage, which checkpoints on Ctrl-C itself
        print("[dirl] interrupted", file=sys.stderr)
        raise SystemExit(130) from None


__all__ = ["main", "run", "load_run", "load_learner", "evaluate_stage"]
