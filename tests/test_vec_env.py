"""The batched environment from Python: shapes, gymnasium semantics, determinism, bad input."""
import gymnasium as gym
import numpy as np
import pytest
from conftest import expert_rollout
from gymnasium.utils.env_checker import check_env

import dirl


def test_reset_and_step_shapes_and_dtypes():
    env = dirl.VecEnv("dirl-speedway", num_envs=4, seed=0)
    obs, info = env.reset(seed=1)
    k = len(env.sensor_names)
    assert obs["sensors"].shape == (4, k) and obs["sensors"].dtype == np.float32
    assert env.sensor_names[:2] == ["angle", "trackPos"] and "d1" in env.sensor_names
    obs, rew, term, trunc, info = env.step(np.zeros((4, 3), np.float32))
    assert rew.shape == (4,) and rew.dtype == np.float32
    assert term.dtype == bool and trunc.dtype == bool
    for key in ("lap", "lap_time", "dist_raced", "crashed", "off_track"):
        assert info[key].shape == (4,)
    assert env.expert_actions().shape == (4, 3)


def test_expert_drives_a_lap_with_lap_info():
    env = dirl.VecEnv("dirl-spirals", num_envs=2, seed=0, max_steps=5000)
    env.reset(seed=0)
    for _ in range(5000):
        obs, rew, term, trunc, info = env.step(env.expert_actions())
        assert not term.any()
        if info["lap"].min() >= 1:
            break
    assert (info["lap"] >= 1).all()
    assert (info["lap_time"] > 20).all() and (info["lap_time"] < 80).all()
    assert (info["dist_raced"] > env.track.length).all()


def test_termination_and_next_step_autoreset():
    env = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0)
    env.reset(seed=0)
    # Full throttle, full left lock: off the road soon.
    act = np.array([[1.0, 1.0, 0.0]], np.float32)
    for _ in range(2000):
        obs, rew, term, trunc, info = env.step(act)
        if term[0]:
            break
    assert term[0] and info["off_track"][0]
    assert rew[0] < -100  # the crash penalty C = -200 is in the reward
    # NEXT_STEP: the next step resets, ignores the action, reward 0.
    obs, rew, term, trunc, info = env.step(act)
    assert rew[0] == 0.0 and not term[0] and not trunc[0]
    assert info["steps"][0] == 0 and abs(obs["sensors"][0, env.sensor_names.index("trackPos")]) < 0.01


def test_a_stalled_car_fails_after_stall_time_unless_it_is_off():
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, image=False, stall_time=1.0)
    env.reset(seed=0)
    brake = np.array([[0.0, 0.0, 1.0]] * 2, np.float32)
    for step in range(1, 51):
        obs, rew, term, trunc, info = env.step(brake)
        assert term.all() == (step == 50) and info["stalled"].all() == (step == 50)
    assert (rew < -199).all()
    off = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0, image=False, stall_time=0.0)
    off.reset(seed=0)
    for _ in range(300):
        assert not off.step(brake[:1])[2].any()


def test_truncation_at_max_steps():
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, max_steps=50)
    env.reset()
    for _ in range(50):
        obs, rew, term, trunc, info = env.step(env.expert_actions())
    assert trunc.all() and not term.any()


def test_action_repeat_holds_each_action_for_k_control_steps_and_sums_the_rewards():
    kw = {"num_envs": 2, "seed": 3, "image_size": (32, 32), "random_start": True, "perturb": 0.3}
    single = dirl.VecEnv("dirl-technical", **kw)
    repeated = dirl.VecEnv("dirl-technical", action_repeat=3, **kw)
    assert repeated.action_repeat == 3 and single.action_repeat == 1
    single.reset(seed=3)
    obs_r, _ = repeated.reset(seed=3)
    for _ in range(40):
        a = repeated.expert_actions()
        total = np.zeros(2, np.float64)
        for _ in range(3):
            obs_s, r, term, trunc, info_s = single.step(a)
            total += r
            assert not (term | trunc).any()
        obs_r, r_r, term_r, trunc_r, info_r = repeated.step(a)
        np.testing.assert_array_equal(obs_r["sensors"], obs_s["sensors"])
        np.testing.assert_array_equal(obs_r["image"], obs_s["image"])  # one frame, after the last of the three
        np.testing.assert_allclose(r_r, total, rtol=1e-5)
        np.testing.assert_array_equal(info_r["steps"], info_s["steps"])
    assert (info_r["steps"] == 120).all() and (obs_r["sensors"][:, single.sensor_names.index("speedX")] > 30).all()


def test_same_seed_same_trajectory_and_thread_count_does_not_matter():
    def run(threads, seed):
        env = dirl.VecEnv("dirl-technical", num_envs=8, seed=seed, threads=threads, random_start=True, perturb=0.5)
        env.reset(seed=seed)
        return expert_rollout(env, 200)

    a, b, c = run(1, 5), run(2, 5), run(2, 6)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):
            np.testing.assert_array_equal(u, v)
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))


def test_reset_with_the_same_seed_twice_gives_the_same_episode():
    env = dirl.VecEnv("dirl-spirals", num_envs=3, seed=0, random_start=True)
    env.reset(seed=9)
    a = expert_rollout(env, 100)
    env.reset(seed=9)
    b = expert_rollout(env, 100)
    for x, y in zip(a, b, strict=True):
        for u, v in zip(x, y, strict=True):  # sensors, rewards, terminated, truncated
            np.testing.assert_array_equal(u, v)


def test_gym_env_reset_with_the_same_seed_twice_gives_the_same_episode():
    """dirl.make (images on): the same seed and actions give bit-identical images, sensors,
    rewards, flags and infos; another seed starts elsewhere (random_start)."""
    env = dirl.make("dirl-spirals", random_start=True, perturb=0.5)

    def episode(seed, steps=40):
        obs, info = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [(obs["image"], obs["sensors"], info)]
        for _ in range(steps):
            action = (env.expert_action() + rng.normal(0, 0.2, 3)).astype(np.float32)
            obs, r, term, trunc, info = env.step(action)
            out.append((obs["image"], obs["sensors"], (r, term, trunc, info)))
        return out

    a, b, c = episode(5), episode(5), episode(6)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        np.testing.assert_array_equal(x[1], y[1])
        assert x[2] == y[2]
    assert not np.array_equal(a[0][1], c[0][1]) and not np.array_equal(a[0][0], c[0][0])


def test_actions_are_clipped_to_their_ranges():
    e1 = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0)
    e2 = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0)
    for _ in range(30):
        o1 = e1.step(np.array([[5.0, 7.0, -3.0]], np.float32))[0]
        o2 = e2.step(np.array([[1.0, 1.0, 0.0]], np.float32))[0]
    np.testing.assert_array_equal(o1["sensors"], o2["sensors"])


@pytest.mark.parametrize(
    "actions, exc, match",
    [
        (np.zeros((3, 3), np.float32), ValueError, r"shape \(2, 3\)"),
        (np.zeros((2, 4), np.float32), ValueError, r"shape \(2, 3\)"),
        (np.zeros((6,), np.float32), ValueError, r"shape \(2, 3\)"),
        (np.zeros((2, 3), np.int64), TypeError, "float dtype"),
        (np.zeros((2, 3), bool), TypeError, "float dtype"),
        (np.full((2, 3), np.nan, np.float32), ValueError, "not finite"),
        (np.array([[0, 0, 0], [0, np.inf, 0]], np.float32), ValueError, r"env 1 \(throttle\).*not finite"),
        ("fast", TypeError, "float dtype"),
    ],
)
def test_bad_actions_raise_and_env_stays_usable(actions, exc, match):
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0)
    env.reset()
    with pytest.raises(exc, match=match):
        env.step(actions)
    env.step(np.zeros((2, 3), np.float32))  # still usable
    env.step(np.zeros((2, 3), np.float64))  # float64 is accepted too


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": -3}, "num_envs"),
        ({"reward": "eq8"}, "unknown reward"),
        ({"max_steps": 0}, "max_steps"),
        ({"substeps": 0}, "substeps"),
        ({"action_repeat": 0}, "action_repeat"),
        ({"action_repeat": 101}, "action_repeat"),
        ({"threads": 0}, "threads"),
        ({"perturb": 2.0}, "perturb"),
        ({"stall_time": -1.0}, "stall_time"),
        ({"stall_time": float("nan")}, "stall_time"),
        ({"stall_speed": 1e9}, "stall_speed"),
        ({"range_finder_angles": [0.0] * 5}, "19 angles"),
        ({"seed": -1}, "seed"),
    ],
)
def test_bad_arguments_raise_value_errors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        dirl.VecEnv("dirl-speedway", **kwargs)


def test_bad_seed_types():
    with pytest.raises(TypeError, match="seed"):
        dirl.VecEnv("dirl-speedway", seed="abc")
    with pytest.raises(TypeError, match="seed"):
        dirl.VecEnv("dirl-speedway", seed=1.5)
    env = dirl.VecEnv("dirl-speedway", seed=np.int64(3))
    env.reset(seed=np.uint32(4))


def test_rewards_by_name_differ_as_documented():
    # At 120 km/h on a straight, eq6 pays the speed, eq6-limit50 pays 50.
    vals = {}
    for name in ("eq6", "eq6-limit50", "eq7"):
        env = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0, reward=name)
        env.place(0, 0.0, speed=120.0)
        _, rew, *_ = env.step(np.array([[0.0, 0.5, 0.0]], np.float32))
        vals[name] = float(rew[0])
    assert 110 < vals["eq6"] < 125
    assert 45 < vals["eq6-limit50"] <= 50.5
    assert abs(vals["eq7"] - vals["eq6"]) < 1.0  # d1 > 50 on the start straight: speed up to beta


def test_gymnasium_single_env_passes_check_env():
    env = dirl.make("dirl-technical", render_mode="rgb_array")
    check_env(env)
    assert env.observation_space["image"].shape == (64, 64, 3)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8
    check_env(dirl.make("dirl-technical", image=False), skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert isinstance(r, float) and isinstance(term, bool)


def test_gymnasium_vector_env():
    venv = dirl.make_vec("dirl-speedway", num_envs=3)
    assert isinstance(venv, gym.vector.VectorEnv)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=2)
    assert venv.observation_space.contains(obs)
    obs, r, term, trunc, info = venv.step(venv.action_space.sample())
    assert r.shape == (3,) and info["_lap"].all()
