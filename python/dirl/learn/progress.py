"""The progress bar and log lines of `python -m dirl.train`."""
from __future__ import annotations

import os
import sys


class Bar:
    """A progress bar (tqdm) with stage, steps, ETA, recent return and steps/s. `listener(stage,
    stats)`, when given, hears every event first (a Ray task's progress report, a Tune trial's
    metrics)."""

    def __init__(self, enabled: bool, listener=None):
        self.enabled = enabled and sys.stderr.isatty() or os.environ.get("DIRL_PROGRESS") == "1"
        self.bar = None
        self.stage = None
        self.listener = listener

    def __call__(self, stage: str, s: dict) -> None:
        if self.listener is not None:
            self.listener(stage, s)
        if stage == "test":
            self.log(f"[rl] test drive after {s['env_steps']} env steps ({s['episodes']} episodes): selection return "
                     f"{s['selection_return']:.0f}, {s['selection_failures']} failures; start line "
                     f"{s['distance_m']:.0f} m ({s['failure']}), laps {s['laps']}")
            return
        if stage in ("round", "round_done"):
            if stage == "round_done":
                self.log(f"[il] round {s['round']}: {s['labels']} labels, loss {s['loss']:.4f}, selection return "
                         f"{s['eval_selection_return']:.0f}, {s['eval_selection_failures']} failures; start line "
                         f"{s['eval_distance_m']:.0f} m ({s['eval_failure']}), laps {s['eval_laps']}")
            return
        if not self.enabled:
            return
        from tqdm import tqdm

        total = s.get("of")
        if self.stage != stage or self.bar is None:
            self.close()
            self.bar = tqdm(total=total, desc=stage, leave=False, dynamic_ncols=True)
            self.stage = stage
        if total is not None:
            self.bar.total = total
        self.bar.n = s.get("env_steps", s.get("labels", s.get("epoch", s.get("steps", 0))))
        post = {}
        if "recent_return" in s and s["recent_return"] == s["recent_return"]:
            post["return"] = f"{s['recent_return']:.0f}"
        for key, label, fmt in (("sps", "steps/s", "{:.0f}"), ("loss", "loss", "{:.4f}"), ("episodes", "episodes", "{}")):
            if key in s:
                post[label] = fmt.format(s[key])
        self.bar.set_postfix(post, refresh=False)
        self.bar.refresh()

    def log(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg)
        else:
            print(msg, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
