"""dirl's gymnasium ids: registration, `gymnasium.make` / `gymnasium.make_vec`, specs, the
observation space's bounds, and gymnasium's and SB3's env checkers."""
import importlib
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import dirl
from dirl import registration

IDS = ["dirl/Speedway-v0", "dirl/Technical-v0", "dirl/Spirals-v0"]
# Sensors without bounds: the observation space has -inf/inf there and nowhere else.
UNBOUNDED = {"trackPos", "speedX", "speedY", "speedZ", "distRaced", "z"} | {f"wheelSpinVel_{i}" for i in range(4)}
HARD_LEFT = np.array([1.0, 1.0, 0.0], np.float32)


def messages(record):
    return [str(w.message) for w in record]


def only_infinity_warnings(record):
    """gymnasium's check_env warnings other than the two about the unbounded sensors."""
    return [m for m in messages(record) if "space minimum value is -infinity" not in m
            and "space maximum value is infinity" not in m]


def test_one_id_per_builtin_track_and_a_generic_one():
    assert dirl.BUILTIN_TRACKS == ["dirl-speedway", "dirl-technical", "dirl-spirals"]
    assert registration.TRACK_IDS == dict(zip(dirl.BUILTIN_TRACKS, IDS, strict=True))
    assert {k for k in gym.registry if k.startswith("dirl/")} == {*IDS, "dirl/Track-v0"}
    for track, env_id in registration.TRACK_IDS.items():
        spec = gym.spec(env_id)
        assert spec.kwargs == {"track": track} and spec.max_episode_steps is None
        assert spec.vector_entry_point == "dirl.envs:DirlVectorEnv"
    assert registration.make_track_env.metadata == dirl.DirlEnv.metadata


def test_registering_again_or_reloading_warns_nothing_and_changes_nothing():
    before = {k: v for k, v in gym.registry.items() if k.startswith("dirl/")}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        registration.register_envs()
        importlib.reload(registration).register_envs()  # what a re-import of dirl runs again
    assert {k: v for k, v in gym.registry.items() if k.startswith("dirl/")} == before


def test_make_passes_keyword_arguments_to_the_core_and_adds_no_time_limit():
    env = gym.make("dirl/Technical-v0", image=False, reward="eq6", max_steps=77, seed=4)
    core = env.unwrapped.core
    assert (core.track.name, core.reward_name, core.max_steps, core.image_size) == ("dirl-technical", "eq6", 77, None)
    assert env.spec.id == "dirl/Technical-v0" and env.spec.max_episode_steps is None
    assert env.spec.kwargs == {"track": "dirl-technical", "image": False, "reward": "eq6", "max_steps": 77, "seed": 4}
    # Only the order enforcer and the passive checker: no TimeLimit beside the core's max_steps.
    assert [type(w).__name__ for w in (env, env.env)] == ["OrderEnforcing", "PassiveEnvChecker"]
    assert isinstance(env.env.env, dirl.DirlEnv)
    env.reset(seed=0)
    for step in range(1, 78):
        obs, r, term, trunc, info = env.step(env.unwrapped.expert_action())
        assert set(obs) == {"sensors"} and obs["sensors"].shape == (len(dirl.SENSOR_NAMES),)
        assert trunc == (step == 77) and not term


def test_track_v0_needs_a_track_and_takes_a_name_or_a_file(shared_track):
    with pytest.raises(TypeError, match="needs track="):
        gym.make("dirl/Track-v0")
    with pytest.raises(TypeError, match="needs track="):
        gym.make_vec("dirl/Track-v0", num_envs=2)
    by_name = gym.make("dirl/Track-v0", track="dirl-spirals", image=False)
    assert by_name.unwrapped.core.track.name == "dirl-spirals"
    path = str(shared_track("g-track-1"))
    by_file = gym.make("dirl/Track-v0", track=path, image=False)
    assert by_file.unwrapped.core.track.source == path and by_file.spec.kwargs["track"] == path
    venv = gym.make_vec("dirl/Track-v0", num_envs=2, track=path, image=False)
    assert isinstance(venv, dirl.DirlVectorEnv) and venv.core.track.source == path
    # An env built directly on that track (or a loaded Track) carries the same spec.
    direct = dirl.make(dirl.load_track(path), image=False)
    assert direct.spec == by_file.unwrapped.spec and direct.spec.id == "dirl/Track-v0"
    again = gym.make(direct.spec)
    assert again.unwrapped.core.track.source == path


@pytest.mark.parametrize("kwargs", [{}, {"image": False}, {"render_mode": "rgb_array", "image_size": (40, 48)}])
def test_direct_envs_carry_the_spec_gymnasium_gives_them(kwargs):
    env = dirl.make("dirl-spirals", **kwargs)
    made = gym.make("dirl/Spirals-v0", **kwargs)
    assert env.spec == made.unwrapped.spec and env.spec.id == "dirl/Spirals-v0"
    vkw = {k: v for k, v in kwargs.items() if k != "render_mode"}
    venv = dirl.make_vec("dirl-spirals", num_envs=3, **vkw)
    made_vec = gym.make_vec("dirl/Spirals-v0", num_envs=3, **vkw)
    assert venv.spec == made_vec.spec and venv.spec.kwargs["num_envs"] == 3
    assert venv.spec.kwargs["vectorization_mode"] == "vector_entry_point"
    remade = gym.make_vec(venv.spec)
    assert isinstance(remade, dirl.DirlVectorEnv) and remade.num_envs == 3
    assert remade.single_observation_space == venv.single_observation_space


def test_make_vec_builds_the_native_batch_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        venv = gym.make_vec("dirl/Speedway-v0", num_envs=4, image_size=(32, 32), max_steps=300)
    assert type(venv) is dirl.DirlVectorEnv  # the Rust batch, not a SyncVectorEnv of 4 copies
    assert venv.num_envs == venv.core.num_envs == 4 and venv.core.max_steps == 300
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    assert venv.spec.id == "dirl/Speedway-v0" and venv.spec.kwargs["num_envs"] == 4
    assert venv.single_observation_space["image"].shape == (3, 32, 32)
    obs, info = venv.reset(seed=1)
    assert obs in venv.observation_space
    obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert obs in venv.observation_space and r.shape == term.shape == trunc.shape == (4,)


def test_gymnasium_check_env_passes_without_a_spec_warning():
    envs = [
        gym.make("dirl/Speedway-v0", render_mode="rgb_array").unwrapped,
        gym.make("dirl/Technical-v0", image=False).unwrapped,
        dirl.make("dirl-spirals"),
        dirl.make("dirl-spirals", image=False, render_mode=None),
    ]
    for env in envs:
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            check_env(env)
        assert not [m for m in messages(record) if "spec" in m]
        # What is left: -inf and inf in the space, for the sensors that have no bounds.
        assert only_infinity_warnings(record) == [], messages(record)
        assert len(record) == 2
    # The wrapped env of gymnasium.make passes too; the checker only notes the wrappers.
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        check_env(gym.make("dirl/Speedway-v0"))
    assert [m for m in only_infinity_warnings(record) if "different from the unwrapped" not in m] == []


@pytest.mark.parametrize("kwargs", [{}, {"image": False}])
def test_sb3_check_env_passes_without_a_spec_warning(kwargs):
    for env in (gym.make("dirl/Speedway-v0", **kwargs), dirl.make("dirl-technical", **kwargs)):
        with warnings.catch_warnings(record=True) as record:
            warnings.simplefilter("always")
            sb3_check_env(env)
        # The one remark: throttle and brake are [0, 1], not SB3's favourite [-1, 1].
        assert [m for m in messages(record) if "symmetric and normalized Box action space" not in m] == []


def test_sensor_space_has_the_simulators_bounds_and_inf_only_where_it_has_none():
    env = dirl.make_vec("dirl-technical", num_envs=2, image=False, max_steps=321)
    box = env.single_observation_space["sensors"]
    assert box.dtype == np.float32 and box.shape == (len(dirl.SENSOR_NAMES),)
    bounds = dict(zip(dirl.SENSOR_NAMES, zip(box.low.tolist(), box.high.tolist(), strict=True), strict=True))
    assert {n for n, (lo, hi) in bounds.items() if lo == -np.inf} == UNBOUNDED
    assert {n for n, (lo, hi) in bounds.items() if hi == np.inf} == UNBOUNDED
    assert bounds["angle"] == (np.float32(-np.pi), np.float32(np.pi))
    for i in range(19):
        assert bounds[f"track_{i}"] == (-1.0, 200.0)
    assert bounds["distFromStart"] == (0.0, np.float32(env.core.track.length))
    assert bounds["damage"] == (0.0, 321.0)
    assert (bounds["rpm"], bounds["gear"], bounds["d1"]) == ((0.0, 10000.0), (-1.0, 6.0), (0.0, 200.0))
    single = dirl.make("dirl-technical", image=False, max_steps=321).observation_space["sensors"]
    assert single == box  # one definition for both envs


@pytest.mark.parametrize("track", dirl.BUILTIN_TRACKS)
def test_observations_stay_within_the_space_while_cars_crash_reverse_and_restart(track):
    """A batch from random starts, mostly a noisy expert, now and then a car that steers hard
    (off the road, into a wall) or one in reverse gear: every observation, final ones and reset
    ones included, lies in the observation space, and the bounded sensors reach their ends."""
    n = 8
    env = dirl.make_vec(track, num_envs=n, seed=2, image=False, random_start=True, perturb=0.8, max_steps=400)
    space = env.observation_space["sensors"]
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=2)
    seen = [obs["sensors"]]
    wild = rng.random(n) < 0.3
    side = rng.choice([-1.0, 1.0], n)
    for t in range(1200):
        actions = (env.expert_actions() + rng.normal(0, 0.3, (n, 3))).astype(np.float32)
        actions[wild] = np.stack([side[wild], np.ones(wild.sum()), np.zeros(wild.sum())], 1)
        gears = None
        if t % 150 < 60:  # for 60 steps in 150, one car in reverse, the others in third gear
            gears = [3] * n
            gears[t // 150 % n] = -1
        obs, _, term, trunc, _ = env.core.step(actions, gears)
        assert obs["sensors"] in space, t
        seen.append(obs["sensors"])
        ended = term | trunc
        wild = np.where(ended, rng.random(n) < 0.3, wild)
        side = np.where(ended, rng.choice([-1.0, 1.0], n), side)
    col = dict(zip(dirl.SENSOR_NAMES, np.concatenate(seen).T, strict=True))
    assert (col["track_9"] == -1).any() and (col["track_9"] > 0).any()  # off the road, on it
    assert (col["gear"] == -1).any() and (col["d1"] == 0).any() and (col["d1"] > 0).any()
    assert (np.abs(col["trackPos"]) > 1).any()  # past the road's edge: trackPos has no bound


def test_native_batch_matches_gymnasiums_sync_vector_env_of_single_envs():
    """gymnasium.make_vec's native batch against its SyncVectorEnv of N gymnasium.make envs
    (gymnasium's own NEXT_STEP implementation): the same observations, rewards, flags and
    infos, masks included, through terminations, truncations and auto-resets."""
    n, kw = 3, {"image": False, "max_steps": 150}
    native = gym.make_vec("dirl/Speedway-v0", num_envs=n, **kw)
    sync = gym.make_vec("dirl/Speedway-v0", num_envs=n, vectorization_mode="sync", **kw)
    assert isinstance(sync, gym.vector.SyncVectorEnv) and isinstance(native, dirl.DirlVectorEnv)

    def masked(info):
        """key -> (mask, value where the mask is set): a key that is absent has an all-False mask."""
        return {k: (info["_" + k], np.where(info["_" + k], info[k], 0)) for k in info if not k.startswith("_")}

    def assert_same_info(a, b):
        a, b = masked(a), masked(b)
        none = (np.zeros(n, bool), np.zeros(n))
        for key in a.keys() | b.keys():
            (ma, va), (mb, vb) = a.get(key, none), b.get(key, none)
            np.testing.assert_array_equal(ma, mb, err_msg=key)
            np.testing.assert_array_equal(va, vb, err_msg=key)

    o1, i1 = native.reset(seed=3)
    o2, i2 = sync.reset(seed=3)
    np.testing.assert_array_equal(o1["sensors"], o2["sensors"])
    assert_same_info(i1, i2)
    ends = np.zeros(n, int)
    for _ in range(400):
        actions = native.expert_actions()
        actions[1] = HARD_LEFT  # ends an episode every ~80 steps
        actions[2, 0] += 0.3  # drifts off now and then; car 0 is truncated at 150
        r1, r2 = native.step(actions), sync.step(actions)
        np.testing.assert_array_equal(r1[0]["sensors"], r2[0]["sensors"])
        for x, y in zip(r1[1:4], r2[1:4], strict=True):
            np.testing.assert_array_equal(x, y)
        assert_same_info(r1[4], r2[4])
        ends += r1[2] | r1[3]
    assert (ends >= 2).all()
