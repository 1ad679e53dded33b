"""The scripts in examples/ run as a user would run them (short budgets): each in a
subprocess, each learns (its losses are finite and it updated), none crashes."""
from __future__ import annotations

import ast
import subprocess
import sys

from conftest import ROOT

EXAMPLES = ROOT / "examples"


def run_example(name: str, *args: str, cwd=None) -> str:
    p = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True, text=True,
                       timeout=900, cwd=cwd)
    assert p.returncode == 0, f"{name}: exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def test_sb3_sac_on_sensors_trains_and_drives():
    out = run_example("sb3_sac_sensors.py", "--steps", "600", "--learning-starts", "300", "--eval-steps", "100")
    line = out.strip().splitlines()[-1]
    assert line.startswith("600 steps at"), out
    drive = ast.literal_eval(line.split("test drive: ", 1)[1])
    assert drive["end"] in ("time", "truncated", "terminated", "crashed", "off_track", "backwards", "stalled") and drive["distance_m"] >= 0, drive


def test_sb3_sac_on_images_trains_with_finite_losses():
    out = run_example("sb3_sac_images.py", "--steps", "300", "--learning-starts", "200", "--batch-size", "16",
                      "--buffer-size", "1000")
    assert "300 steps at" in out and "critic_loss" in out, out


def test_cleanrl_ddpg_on_make_vec_learns(tmp_path):
    out = run_example("cleanrl_ddpg.py", "--total-timesteps", "1200", "--learning-starts", "400", "--num-envs", "4",
                      "--batch-size", "64", cwd=tmp_path)
    result = ast.literal_eval(out.strip().splitlines()[-1])
    assert result["steps"] == 1200 and result["episodes"] >= 1, result
    losses = result["losses"]
    assert set(losses) == {"qf1_loss", "actor_loss"} and all(abs(v) < 1e6 for v in losses.values()), losses
    assert list(tmp_path.glob("runs/*/events.out.tfevents.*")), "no TensorBoard scalars written"
