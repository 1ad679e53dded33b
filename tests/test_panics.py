"""A panic anywhere in Rust becomes a Python exception, never an abort of the interpreter, and
the envs and rings stay usable. dirl validates every input before it reaches Rust, so the
panics come from ``_core._debug_panic`` (crates/dirl-py/src/debug.rs), in each place one could
start: with the GIL held, with it released, on a rayon worker thread (as VecEnv.step), and on
rayon's global pool (as ReplayRing.sample)."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest
from conftest import expert_rollout

import dirl
from dirl import _core

WHERES = ["here", "detached", "pool", "global"]


@pytest.mark.parametrize("where", WHERES)
def test_a_rust_panic_is_a_python_exception(where):
    with pytest.raises(BaseException) as info:
        _core._debug_panic(where)
    exc = info.value
    assert type(exc).__name__ == "PanicException" and type(exc).__module__ == "pyo3_runtime"
    # A BaseException, like KeyboardInterrupt: `except Exception` does not swallow it.
    assert not isinstance(exc, Exception)
    assert f"dirl debug panic ({where})" in str(exc)


def test_unknown_place_is_a_value_error():
    with pytest.raises(ValueError, match="where must be one of"):
        _core._debug_panic("nowhere")


def test_envs_and_rings_stay_usable_after_panics():
    env = dirl.VecEnv("dirl-technical", num_envs=4, seed=3, threads=2, random_start=True)
    ref = dirl.VecEnv("dirl-technical", num_envs=4, seed=3, threads=2, random_start=True)
    env.reset(seed=3)
    ref.reset(seed=3)
    ring = dirl.ReplayRing(64, (35,), np.float32, seed=0)
    got, want = expert_rollout(env, 20), expert_rollout(ref, 20)
    for where in WHERES:
        with pytest.raises(BaseException, match="dirl debug panic"):
            _core._debug_panic(where)
        got += expert_rollout(env, 20)
        want += expert_rollout(ref, 20)
    # The env that saw four panics steps on exactly like the one that did not.
    for g, w in zip(got, want, strict=True):
        for a, b in zip(g, w, strict=True):
            np.testing.assert_array_equal(a, b)
    obs = got[-1][0]
    ring.add_batch(obs, np.zeros((4, 3), np.float32), got[-1][1], got[-1][2], got[-1][3], obs)
    assert len(ring) == 4 and ring.sample(8)["obs"].shape == (8, 35)


def test_the_interpreter_survives_panics_in_a_fresh_process():
    """In a child process, so that an abort (a build with panic = "abort", a panic while
    panicking, a panic that escapes a thread) would show as its exit status, not kill pytest."""
    code = textwrap.dedent(
        """
        import dirl
        from dirl import _core
        env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, threads=2)
        env.reset(seed=0)
        for where in ["here", "detached", "pool", "global"] * 3:
            try:
                _core._debug_panic(where)
            except BaseException as e:
                assert type(e).__name__ == "PanicException", e
            env.step(env.expert_actions())
        print("survived")
        """
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, f"exit status {r.returncode}\n{r.stderr[-2000:]}"
    assert r.stdout.strip() == "survived"
    assert r.stderr.count("dirl debug panic") == 12  # Rust's panic message, once per panic
