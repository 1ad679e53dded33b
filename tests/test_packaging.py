"""What pyproject.toml promises a user who installs dirl with pip, tested in fresh virtual
environments: the core (`pip install .`, or the wheel `maturin build` makes) needs numpy and
gymnasium only and renders without torch; `pip install '.[learn]'` runs the main job's code.

Each of these builds the Rust extension (sharing $CARGO_TARGET_DIR, when set, with the
developer's build) and installs packages from PyPI's cache, so they take a minute or more.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest
from conftest import ROOT

# `import dirl` with an env that renders: the core without torch.
CORE_CHECK = """
import importlib.util, sys
import dirl, dirl.envs, dirl.scr, dirl.view, dirl.demo
env = dirl.make("dirl-speedway")
obs, _ = env.reset(seed=0)
assert obs["image"].shape == (64, 64, 3) and obs["image"].std() > 0, "no image"
assert "torch" not in sys.modules, "import dirl imported torch"
print("torch installed:", importlib.util.find_spec("torch") is not None)
"""


def run(cmd: list[str], cwd: Path = ROOT, timeout: float = 1800) -> str:
    p = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, f"{' '.join(map(str, cmd))}: exit {p.returncode}\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def fresh_venv(path: Path) -> Path:
    """A new virtual environment of this interpreter's base Python; returns its python."""
    run([getattr(sys, "_base_executable", sys.executable), "-m", "venv", str(path)])
    return path / "bin" / "python"


def test_pyproject_declares_the_core_and_the_extras():
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    deps = [d.split(">")[0].split("=")[0] for d in meta["project"]["dependencies"]]
    assert deps == ["numpy", "gymnasium"]
    extras = meta["project"]["optional-dependencies"]
    learn = {d.split(">")[0].split("=")[0] for d in extras["learn"]}
    assert {"torch", "matplotlib", "tensorboard", "tqdm", "pyyaml", "tyro", "tomli-w"} <= learn
    assert {"pytest", "stable-baselines3"} <= {d.split(">")[0].split("=")[0] for d in extras["test"]}
    # requires-python and the abi3 floor of the binding agree.
    floor = meta["project"]["requires-python"].removeprefix(">=")
    cargo = (ROOT / "Cargo.toml").read_text()
    assert f'"abi3-py{floor.replace(".", "")}"' in cargo, (floor, "abi3 feature in Cargo.toml")


def test_import_dirl_does_not_import_torch():
    code = ("import sys, dirl, dirl.envs, dirl.scr, dirl.view, dirl.demo, dirl.learn, dirl.learn.config, "
            "dirl.learn.evaluate; print(sorted(m for m in sys.modules if m.startswith('torch')))")
    assert run([sys.executable, "-c", code]).strip() == "[]"


def test_pip_install_dot_gives_the_core_without_torch(tmp_path):
    py = fresh_venv(tmp_path / "venv")
    run([str(py), "-m", "pip", "install", "-q", str(ROOT)])
    out = run([str(py), "-c", CORE_CHECK], cwd=tmp_path)
    assert "torch installed: False" in out, out


def test_the_wheel_maturin_builds_installs_and_renders(tmp_path):
    wheels = tmp_path / "wheels"
    run([str(Path(sys.executable).parent / "maturin"), "build", "--release", "-q", "-o", str(wheels)])
    (wheel,) = wheels.glob("dirl-*.whl")
    assert "abi3" in wheel.name, wheel.name
    py = fresh_venv(tmp_path / "venv")
    run([str(py), "-m", "pip", "install", "-q", str(wheel)])
    out = run([str(py), "-c", CORE_CHECK], cwd=tmp_path)
    assert "torch installed: False" in out, out


@pytest.mark.skipif(not os.environ.get("CI") and not os.environ.get("DIRL_TEST_LEARN_INSTALL"),
                    reason="installs torch into a fresh venv (minutes, GBs): runs under CI or with DIRL_TEST_LEARN_INSTALL=1")
def test_pip_install_learn_runs_the_quick_main_job(tmp_path):
    py = fresh_venv(tmp_path / "venv")
    run([str(py), "-m", "pip", "install", "-q", f"{ROOT}[learn]"])
    run([str(py), "-m", "dirl.train", "--quick", "--run.out", str(tmp_path / "runs")], cwd=tmp_path)
    (run_dir,) = (tmp_path / "runs").iterdir()
    assert (run_dir / "report.md").is_file()
    rows = json.loads((run_dir / "summary.json").read_text())["evaluation"]
    by_policy = {r["policy"]: r for r in rows}
    assert {"il", "dirl"} <= set(by_policy), by_policy.keys()
    for r in by_policy.values():  # each policy was driven and scored
        assert r["test_distance_m"] > 0 and math.isfinite(r["test_return"]), r
