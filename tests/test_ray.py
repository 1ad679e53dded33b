"""The studies on Ray (`dirl.learn.distributed`, `dirl.learn.sweep`; docs/distributed.md), each
on a local Ray with 2 CPUs that listens on the loopback only: `experiments paper --quick --ray`
against the serial study, a worker killed mid-run, a run with an invalid option, and a 2x2
grid sweep. Ray is the optional extra `ray`: outside CI these tests skip without it; under
CI=true they fail (scripts/test.sh installs it)."""
from __future__ import annotations

import importlib.util
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import in_ci

ENV = {**os.environ, "DIRL_RENDER_BACKEND": os.environ.get("DIRL_RENDER_BACKEND", "vulkan"), "RAY_USAGE_STATS_ENABLED": "0"}
PAPER = ["dirl.experiments", "paper", "--quick", "--seeds", "1", "--tracks", "dirl-speedway", "--no-progress"]
LOCAL_RAY = ["--ray", "--ray-local-cpus", "2"]


@pytest.fixture(autouse=True)
def needs_ray():
    if importlib.util.find_spec("ray") is None:
        if in_ci():
            pytest.fail("ray is not installed (CI must not skip): scripts/test.sh installs the `ray` extra")
        pytest.skip("ray is not installed: pip install '.[learn,ray]'")


def run_cli(args, timeout=600):
    return subprocess.run([sys.executable, "-m", *args], env=ENV, capture_output=True, text=True, timeout=timeout)


def structure(md: str) -> list[str]:
    """A report's headings and table header rows, in order."""
    lines = md.splitlines()
    return [ln for i, ln in enumerate(lines) if ln.startswith("#")
            or (ln.startswith("|") and i + 1 < len(lines) and lines[i + 1].startswith("|---"))]


def test_importing_dirl_and_its_study_modules_does_not_import_ray():
    code = ("import sys, dirl, dirl.learn.experiments, dirl.learn.distributed, dirl.learn.sweep, dirl.experiments; "
            "print(sorted(m for m in sys.modules if m == 'ray' or m.startswith('ray.')))")
    out = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def test_paper_quick_on_ray_writes_the_serial_report_with_the_same_figures(tmp_path):
    det = tmp_path / "det.toml"
    det.write_text("[run]\nthreaded = false\n")  # collection and learning alternate: one seed, one result
    common = [*PAPER, "--algos", "dirl", "--config", str(det), "--threads", "1"]
    serial = run_cli([*common, "--out", str(tmp_path / "serial")])
    assert serial.returncode == 0, serial.stderr[-3000:]
    on_ray = run_cli([*common, "--out", str(tmp_path / "ray"), *LOCAL_RAY])
    assert on_ray.returncode == 0, on_ray.stderr[-3000:]
    s, r = tmp_path / "serial", tmp_path / "ray"
    assert structure((s / "experiment.md").read_text()) == structure((r / "experiment.md").read_text())
    js, jr = (json.loads((d / "experiment.json").read_text()) for d in (s, r))
    assert js["rows"] and js["rows"] == jr["rows"] and js["pooled"] == jr["pooled"] and js["claims"] == jr["claims"]
    figures = lambda d: sorted(p.name for p in d.iterdir() if p.suffix in (".png", ".gif"))  # noqa: E731
    assert figures(s) == figures(r) and figures(s)
    kinds = lambda d: sorted(re.sub(r"__\d{8}-\d{6}(-\d+)?$", "", p.name) for p in (d / "runs").iterdir())  # noqa: E731
    assert kinds(s) == kinds(r) == ["dirl-speedway__dagger__0", "dirl-speedway__dirl__0", "dirl-speedway__dirl__0"]
    runs = json.loads((r / "runs.json").read_text())
    assert [(o["status"], o["tries"]) for o in runs] == [("done", 1)] * 3
    # Live progress: each run's start and test drives, and the table in the study folder.
    # (the last test drive comes within one step after the budget's 600 env steps: a step adds every
    # car that is not resetting, at most --quick's num_envs)
    from dirl.learn.config import QUICK

    drives = [int(n) for n in re.findall(r"dirl-speedway seed 0 dirl: test drive at (\d+) env steps", on_ray.stdout)]
    assert drives and 600 <= max(drives) < 600 + QUICK["rl"]["num_envs"], on_ray.stdout[-3000:]
    assert "dirl-speedway seed 0 il: test drive at IL round 1" in on_ray.stdout
    progress = (r / "progress.md").read_text()
    assert "3 done" in progress and f"{max(drives)} env steps" in progress


def test_a_killed_worker_is_retried_and_its_run_continues_from_its_checkpoint(tmp_path):
    cfg = tmp_path / "kill.toml"
    cfg.write_text("[run]\ncheckpoint_every_s = 0.5\n[eval]\nevery = 1000\n")
    out = tmp_path / "study"
    p = subprocess.Popen([sys.executable, "-m", *PAPER, "--algos", "ddpg-features", "--steps", "1500", "--config", str(cfg),
                          "--out", str(out), *LOCAL_RAY], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed, deadline = None, time.time() + 400
    try:
        while time.time() < deadline and p.poll() is None:
            runs = list((out / "runs").glob("*__ddpg-features__*"))
            if runs and (runs[0] / "rl" / "latest.pt").is_file():
                tries = (runs[0] / "tries.jsonl").read_text().splitlines()
                killed = json.loads(tries[-1])["pid"]
                os.kill(killed, signal.SIGKILL)
                break
            time.sleep(0.1)
        stdout, stderr = p.communicate(timeout=600)
    finally:
        if p.poll() is None:
            p.kill()
    assert killed is not None, "the RL run never wrote a checkpoint"
    assert p.returncode == 0, stderr[-3000:]
    run = runs[0]
    tries = [json.loads(line) for line in (run / "tries.jsonl").read_text().splitlines()]
    assert len(tries) == 2 and tries[0]["pid"] == killed != tries[1]["pid"]
    # The second try continued the checkpoint (dirl.train --resume), not a new run.
    log = (run / "log.txt").read_text()
    second = log[log.index("try 2"):]
    m = re.search(r"\[rl\] resuming at (\d+) env steps", second)
    assert m and int(m.group(1)) > 0, second[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["rl"]["env_steps"] >= 1500
    outcomes = {o["name"]: o for o in json.loads((out / "runs.json").read_text())}
    assert outcomes["dirl-speedway seed 0 ddpg-features"]["tries"] == 2
    assert outcomes["dirl-speedway seed 0 il"]["tries"] == 1
    assert all(o["status"] == "done" for o in outcomes.values())
    md = (out / "experiment.md").read_text()
    section = md[md.index("## Runs retried or failed"):]
    assert "dirl-speedway seed 0 ddpg-features | done | 2" in section and "retried" in section
    assert "| dirl-speedway | 0 | ddpg-features |" in md  # and the run is in the report's tables


def test_a_run_with_an_invalid_option_fails_once_is_reported_and_the_others_complete(tmp_path, monkeypatch):
    from dirl.learn.distributed import Job, RayOptions, execute, reserve_run_dir, runs_section

    monkeypatch.setenv("DIRL_RENDER_BACKEND", ENV["DIRL_RENDER_BACKEND"])  # the workers inherit it
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    base = {"run": {"algo": "il", "track": "dirl-speedway", "out": str(tmp_path / "runs"), "progress": False},
            "il": {"labels": 128, "epochs": 1},
            "eval": {"lap_seconds": 2.0, "every": 0, "starts": 2, "selection_starts": 2, "dagger_starts": 2, "seconds": 1.0, "reference": False}}
    good = Job("good", base, reserve_run_dir(base))
    bad_cfg = {**base, "rl": {"batch_size": 0}}
    bad = Job("bad", bad_cfg, str(tmp_path / "runs" / "bad"))
    after_bad = Job("after bad", base | {"run": {**base["run"], "seed": 1}}, reserve_run_dir(base | {"run": {**base["run"], "seed": 1}}),
                    after=("bad",))
    outcomes = {o.name: o for o in execute([good, bad, after_bad], RayOptions(local_cpus=2), log=lambda s: None,
                                           status_dir=tmp_path)}
    assert outcomes["good"].status == "done" and (Path(good.run_dir) / "summary.json").is_file()
    assert outcomes["bad"].status == "failed" and outcomes["bad"].tries == 1  # an error is not retried
    assert "Traceback" in outcomes["bad"].error and "rl.batch_size: must be at least 1" in outcomes["bad"].error
    assert len((Path(bad.run_dir) / "tries.jsonl").read_text().splitlines()) == 1
    assert outcomes["after bad"].status == "skipped" and not Path(after_bad.run_dir).exists()
    md = "\n".join(runs_section(list(outcomes.values())))
    assert "| bad | failed | 1 |" in md and "rl.batch_size: must be at least 1" in md and "```" in md
    assert "| after bad | skipped |" in md and "| good |" not in md
    saved = {o["name"]: o["status"] for o in json.loads((tmp_path / "runs.json").read_text())}
    assert saved == {"good": "done", "bad": "failed", "after bad": "skipped"}


def test_a_sweep_file_naming_an_unknown_option_fails_before_anything_runs(tmp_path):
    from dirl.learn.sweep import load_sweep

    f = tmp_path / "bad.toml"
    for text, match in (('[grid]\n"rl.batchsize" = [32, 64]\n', r"unknown option 'rl.batchsize' \(did you mean rl.batch_size"),
                        ("[grid]\nrl.batch_size = [0]\n", "rl.batch_size: must be at least 1"),
                        ('[random]\n"rl.n_step" = { uniform = [1, 3] }\n', "rl.n_step: expected int"),
                        ('[grid]\n"run.seed" = [0]\n[scheduler]\nname = "asha"\ngrace = 3\n', "unknown option.*grace"),
                        ('[grid]\n"run.out" = ["x"]\n', "set by the sweep"), ("quick = true\n", "nothing to sweep")):
        f.write_text(text)
        with pytest.raises(ValueError, match=match):
            load_sweep(f)
    example = load_sweep(Path(__file__).resolve().parent.parent / "configs" / "sweep-example.toml")
    assert set(example.grid) == {"rl.il_anchor", "rl.critic_lr", "run.seed"} and example.scheduler["name"] == "asha"


def test_a_two_by_two_grid_sweep_writes_four_trials_and_the_summary(tmp_path):
    f = tmp_path / "grid.toml"
    f.write_text('name = "grid"\ncpus_per_trial = 1\n[config.il]\nlabels = 128\n[config.rl]\nsteps = 300\n'
                 '[config.eval]\nreference = false\nil = false\n'
                 '[grid]\n"rl.batch_size" = [32, 64]\n"run.seed" = [0, 1]\n')
    r = run_cli(["dirl.sweep", str(f), "--quick", "--storage", str(tmp_path / "sweeps"), "--ray-local-cpus", "2"])
    assert r.returncode == 0, r.stderr[-3000:]
    exp = tmp_path / "sweeps" / "grid"
    trials = sorted(p for p in exp.iterdir() if (p / "result.json").is_file())
    assert len(trials) == 4
    for t in trials:  # Tune's format: a result line per test drive, with the metrics
        results = [json.loads(line) for line in (t / "result.json").read_text().splitlines()]
        assert len(results) >= 2 and all("score" in x and "selection_return" in x for x in results)
        assert (t / "progress.csv").is_file() and (t / "params.json").is_file()
    import csv

    rows = list(csv.DictReader(open(exp / "summary.csv")))
    assert len(rows) == 4 and {(r["rl.batch_size"], r["run.seed"]) for r in rows} == {
        ("32", "0"), ("32", "1"), ("64", "0"), ("64", "1")}
    assert all(r["status"] == "done" and int(r["test drives"]) >= 2 for r in rows)
    assert all((exp / "runs" / r["trial"] / "summary.json").is_file() for r in rows)
    md = (exp / "summary.md").read_text()
    assert "4 trials (4 done" in md and md.count("\n| ") == 5
