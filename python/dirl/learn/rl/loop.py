"""The RL stage's loop: collect and learn, in two threads or alternating in one."""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

import dirl
from dirl.learn.config import TrainConfig
from dirl.learn.nets import ILNet, pick_device
from dirl.learn.rl.collector import Collector
from dirl.learn.rl.learner import Learner


def ring_capacity(cfg: TrainConfig) -> int:
    """Slots for `rl.buffer_size` transitions: one each, plus one per episode start; n-step
    transitions do not share observations, so they take two."""
    per = 2 if cfg.rl.n_step > 1 else 1
    return per * cfg.rl.buffer_size + cfg.rl.num_envs


@dataclass
class Hooks:
    """What the pipeline does around the loop (all optional)."""

    evaluate: Callable[[Learner], dict] | None = None
    """A greedy test drive, every `eval.every` env steps and before learning (learner's thread)."""
    on_log: Callable[[dict], None] | None = None
    """Every 50 updates: the mean statistics since the last call."""
    on_progress: Callable[[dict], None] | None = None
    """About twice a second."""
    checkpoint: Callable[[], None] | None = None
    """Called between updates every `run.checkpoint_every_s` seconds (nothing else runs then)."""
    should_stop: Callable[[], bool] = lambda: False


@dataclass
class RLState:
    learner: Learner
    ring: object
    collector: Collector
    updates: int = 0
    tests: list = field(default_factory=list)
    logs: list = field(default_factory=list)


def make_state(cfg: TrainConfig, il_net: ILNet | None, resume: dict | None = None) -> RLState:
    torch.manual_seed(cfg.run.seed)
    rng = np.random.default_rng(cfg.run.seed)
    device = pick_device(cfg.run.device)
    learner = Learner(cfg, il_net, device)
    if resume:
        ring = resume["ring"]
        learner.load_state(resume["learner"])
    else:
        ring = dirl.ReplayRing(ring_capacity(cfg), learner.obs_shape,
                               np.uint8 if learner.stores_images else np.float32, seed=cfg.run.seed)
    col = Collector(cfg, learner, ring, rng)
    st = RLState(learner, ring, col)
    if resume:
        col.steps = int(resume["env_steps"])
        col.episodes = list(resume["episodes"])
        st.tests = list(resume.get("tests", []))
        st.updates = int(resume["updates"])
        if "noise_rng" in resume:
            rng.bit_generator.state = resume["noise_rng"]
    return st


def train_rl(cfg: TrainConfig, st: RLState, hooks: Hooks | None = None) -> dict:
    """Runs until `rl.steps` env steps (or `rl.episodes` episodes). Returns throughput figures."""
    hooks = hooks or Hooks()
    rl, col, learner, ring = cfg.rl, st.collector, st.learner, st.ring
    cond = threading.Condition()
    step_lock = threading.Lock()  # held by the collector's step, and by a checkpoint (ring and counters agree)
    stop = threading.Event()
    error: list[BaseException] = []
    eval_s = 0.0
    slack = 2 * rl.num_envs  # the collector may run this many env steps ahead of the replay ratio

    def ready() -> bool:
        return col.steps >= rl.warmup_steps and len(ring) >= rl.batch_size

    def due_updates() -> float:
        return (col.steps - rl.warmup_steps) * rl.updates_per_step if ready() else 0.0

    def done() -> bool:
        return ((rl.steps and col.steps >= rl.steps) or (rl.episodes and len(col.episodes) >= rl.episodes)
                or hooks.should_stop() or stop.is_set())

    next_eval = len(st.tests) * cfg.eval.every if cfg.eval.every else None

    def maybe_evaluate(final: bool = False) -> None:
        nonlocal next_eval, eval_s
        if hooks.evaluate is None or next_eval is None or (col.steps < next_eval and not final):
            return
        if final and st.tests and st.tests[-1]["env_steps"] == col.steps:
            return
        t = time.perf_counter()
        ev = hooks.evaluate(learner)
        eval_s += time.perf_counter() - t
        st.tests.append({"test": len(st.tests), "env_steps": col.steps, "episodes": len(col.episodes),
                         "updates": st.updates, **ev})
        next_eval = (col.steps // cfg.eval.every + 1) * cfg.eval.every

    def collect_loop() -> None:
        try:
            while not done():
                with cond:
                    while not done() and st.updates + slack * rl.updates_per_step < due_updates():
                        cond.wait(0.05)
                with step_lock:
                    col.step()
                with cond:
                    cond.notify_all()
        except BaseException as e:  # surfaced in the learner's thread
            error.append(e)
            stop.set()
            with cond:
                cond.notify_all()

    critic_only_until = rl.warmup_steps + rl.critic_warmup
    sums: dict[str, torch.Tensor] = {}
    n_sums = 0
    t0 = time.perf_counter()
    steps0 = col.steps
    last_report = last_ck = time.perf_counter()
    maybe_evaluate()  # the policy before any learning
    thread = None
    if cfg.run.threaded:
        thread = threading.Thread(target=collect_loop, name="dirl-collector", daemon=True)
        thread.start()
    while not done():
        maybe_evaluate()
        if not cfg.run.threaded and st.updates >= due_updates() - 1e-9:
            col.step()
        if st.updates < due_updates():
            stats = learner.update(ring, train_actor=col.steps >= critic_only_until)
            st.updates += 1
            for k, v in stats.items():
                sums[k] = sums[k] + v if k in sums else v
            n_sums += 1
            if cfg.run.threaded:
                with cond:
                    cond.notify_all()
            if st.updates % 50 == 0:
                row = {"update": st.updates, "env_steps": col.steps, **{k: float(v) / n_sums for k, v in sums.items()}}
                sums, n_sums = {}, 0
                st.logs.append(row)
                if hooks.on_log:
                    hooks.on_log(row)
        elif cfg.run.threaded:
            with cond:
                cond.wait(0.01)
        now = time.perf_counter()
        if hooks.checkpoint and now - last_ck > cfg.run.checkpoint_every_s:
            with step_lock:  # the collector finishes its step first and waits while the checkpoint is written
                hooks.checkpoint()
            last_ck = time.perf_counter()
        if hooks.on_progress and now - last_report > 0.5:
            last_report = now
            recent = [e["return"] for e in col.episodes[-10:]]
            hooks.on_progress({"env_steps": col.steps, "of": rl.steps, "episodes": len(col.episodes),
                               "recent_return": float(np.mean(recent)) if recent else float("nan"),
                               "sps": (col.steps - steps0) / max(1e-9, now - t0 - eval_s), "updates": st.updates})
    stop.set()
    with cond:
        cond.notify_all()
    if thread is not None:
        thread.join()
    if error:
        raise error[0]
    if not hooks.should_stop():
        maybe_evaluate(final=True)
    wall = time.perf_counter() - t0
    return {"env_steps": col.steps, "wall_s": wall, "eval_s": eval_s, "num_updates": st.updates,
            "env_steps_per_s": (col.steps - steps0) / max(wall - eval_s, 1e-9)}
