"""Property-based tests (hypothesis) of the Python API's input checks: whatever is passed, a
Python exception naming the problem or a valid result, and the env stays usable."""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import dirl

N = 3
ENV = dirl.VecEnv("dirl-speedway", num_envs=N, seed=0, image=False)
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


def still_usable():
    obs, rew, term, trunc, info = ENV.step(np.zeros((N, 3), np.float32))
    assert obs["sensors"].shape == (N, len(ENV.sensor_names)) and np.isfinite(obs["sensors"]).all()


@SETTINGS
@given(hnp.arrays(dtype=hnp.floating_dtypes(sizes=(32, 64)), shape=hnp.array_shapes(min_dims=1, max_dims=3, max_side=5),
                  elements=st.floats(allow_nan=True, allow_infinity=True, width=32)))
def test_float_actions_of_any_shape_and_value(actions):
    ok_shape = actions.shape == (N, 3)
    finite = np.isfinite(actions).all()
    if ok_shape and finite:
        obs, *_ = ENV.step(actions)
        assert np.isfinite(obs["sensors"]).all()  # huge values are clipped, not propagated
    else:
        with pytest.raises(ValueError, match="shape|not finite"):
            ENV.step(actions)
    still_usable()


@SETTINGS
@given(hnp.arrays(dtype=st.one_of(hnp.integer_dtypes(), hnp.unsigned_integer_dtypes(), st.just(np.dtype(bool)),
                                  hnp.complex_number_dtypes()), shape=(N, 3)))
def test_non_float_actions_are_type_errors(actions):
    with pytest.raises(TypeError, match="float dtype"):
        ENV.step(actions)
    still_usable()


@SETTINGS
@given(st.one_of(st.integers(min_value=-(2**70), max_value=2**70), st.floats(), st.text(max_size=5),
                 st.booleans(), st.none(), st.lists(st.integers(), max_size=2)))
def test_seeds_of_every_type(seed):
    valid = seed is None or (isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2**64)
    if valid:
        obs, _ = ENV.reset(seed=seed)
        assert obs["sensors"].shape[0] == N
    else:
        with pytest.raises((TypeError, ValueError), match="seed"):
            ENV.reset(seed=seed)
    still_usable()


@settings(max_examples=25, deadline=None)
@given(st.integers(min_value=-(2**40), max_value=0))
def test_num_envs_below_one(n):
    with pytest.raises(ValueError, match="num_envs"):
        dirl.VecEnv("dirl-speedway", num_envs=n, image=False)


def test_num_envs_very_large_is_refused_cleanly():
    with pytest.raises(ValueError, match="num_envs"):
        dirl.VecEnv("dirl-speedway", num_envs=10**9, image=False)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_track_files_with_any_bytes_give_a_track_error(tmp_path_factory, data):
    p = tmp_path_factory.mktemp("t") / "random.xml"
    p.write_bytes(data)
    with pytest.raises(dirl.TrackError, match="random.xml"):
        dirl.load_track(p)


@settings(max_examples=40, deadline=None)
@given(st.text(max_size=30))
def test_track_names_that_do_not_exist(name):
    if name in dirl.list_tracks():
        return
    with pytest.raises((dirl.TrackError, TypeError, ValueError)):
        dirl.load_track(name)
