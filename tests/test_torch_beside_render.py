"""Rendering with dirl and then training with torch in one process (docs/rendering.md, "Beside
PyTorch"). Each case runs in a subprocess, so that a crash fails its test instead of killing
pytest: Mesa's GL drivers put the system's LLVM in the global symbol scope, and triton's
LLVM, loaded after it by torch's first optimiser step, used to crash on it."""
from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap

import pytest
from conftest import in_ci

# The user's snippet: an env with images first, torch after it, an optimiser step.
RENDER_THEN_TRAIN = """
import dirl
env = dirl.make("dirl-speedway"{backend})
obs, _ = env.reset(seed=0)
assert obs["image"].shape == (64, 64, 3) and obs["image"].std() > 0
print("adapter:", env.core.render_adapter)
import torch
m = torch.nn.Linear(4, 4); m(torch.zeros(1, 4)).sum().backward()
torch.optim.Adam(m.parameters()).step()
print("stepped")
"""


def run_python(code: str, timeout: float = 300, env: dict | None = None) -> subprocess.CompletedProcess:
    """Runs `code` in a fresh interpreter (no DIRL_RENDER_BACKEND unless `env` sets it)."""
    e = {k: v for k, v in os.environ.items() if k != "DIRL_RENDER_BACKEND"}
    e.update(env or {})
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=e)


def assert_clean_exit(p: subprocess.CompletedProcess, *expected: str) -> None:
    assert p.returncode == 0, f"exit {p.returncode} (-11 or 139: segmentation fault)\n{p.stdout}\n{p.stderr[-3000:]}"
    for text in expected:
        assert text in p.stdout, p.stdout


def test_render_then_train_with_the_default_backend():
    assert_clean_exit(run_python(RENDER_THEN_TRAIN.format(backend="")), "stepped")


@pytest.mark.parametrize("backend, api", [("vulkan", "Vulkan"), ("gl", "GL")])
def test_render_then_train_on_each_software_backend(backend, api):
    p = run_python(RENDER_THEN_TRAIN.format(backend=f", render_backend={backend!r}"))
    assert_clean_exit(p, "stepped", f"adapter: {api} ")


def test_render_then_train_with_the_backend_from_the_environment():
    p = run_python(RENDER_THEN_TRAIN.format(backend=""), env={"DIRL_RENDER_BACKEND": "gl"})
    assert_clean_exit(p, "stepped", "adapter: GL ")


def test_render_then_train_with_torch_without_triton():
    # A torch that cannot import triton (CPU builds, other platforms) renders and trains too.
    code = 'import sys; sys.modules["triton"] = None\n' + RENDER_THEN_TRAIN.format(backend=", render_backend='gl'")
    assert_clean_exit(run_python(code), "stepped")


def test_gl_puts_llvm_in_the_global_scope_and_triton_is_bound_before_it():
    # The mechanism, asserted: the default choice (Vulkan) keeps the system's LLVM out of the
    # global symbol scope; GL puts it there, and dirl has loaded triton's library before that
    # without importing triton or torch.
    if importlib.util.find_spec("triton") is None:
        msg = "triton is not installed (torch brings it on Linux x86_64)"
        pytest.fail(msg + "; CI must not skip") if in_ci() else pytest.skip(msg)
    code = """
    import ctypes, sys
    import dirl
    glob = ctypes.CDLL(None)
    a = dirl.VecEnv("dirl-speedway", num_envs=1)
    print("vulkan:", a.render_adapter.split()[0], hasattr(glob, "LLVMContextCreate"))
    def triton_loaded():
        return any("libtriton.so" in line for line in open("/proc/self/maps"))
    print("triton before gl:", triton_loaded())
    b = dirl.VecEnv("dirl-speedway", num_envs=1, render_backend="gl")
    print("gl:", b.render_adapter.split()[0], hasattr(glob, "LLVMContextCreate"))
    print("triton after gl:", triton_loaded(), "imported:", "triton" in sys.modules or "torch" in sys.modules)
    """
    p = run_python(code)
    assert_clean_exit(p, "vulkan: Vulkan False", "triton before gl: False", "gl: GL True",
                      "triton after gl: True imported: False")


def test_sb3_sac_learns_on_images_after_rendering():
    # Stable-Baselines3 renders (env creation, reset) before it builds its networks and steps
    # its optimisers: the order that crashed.
    code = """
    import numpy as np
    import dirl
    from stable_baselines3 import SAC
    env = dirl.make("dirl-speedway", max_steps=100)
    model = SAC("MultiInputPolicy", env, buffer_size=1000, learning_starts=100, batch_size=32, seed=0,
                policy_kwargs={"net_arch": [64, 64]})
    model.learn(total_timesteps=300)
    loss = model.logger.name_to_value.get("train/critic_loss")
    assert loss is not None and np.isfinite(loss), loss
    print("learned", model.num_timesteps)
    """
    assert_clean_exit(run_python(code, timeout=600), "learned 300")
