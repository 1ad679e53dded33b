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
    assert venv.observation_space.contains(obs) and r.shape == (3,)


HARD_LEFT = np.array([1.0, 1.0, 0.0], np.float32)  # full lock and full throttle: off the road in ~80 steps


def _copy(result):
    """A deep copy of a (obs, reward, terminated, truncated, info) step of a DirlVectorEnv."""
    obs, *rest, info = result
    return ({k: v.copy() for k, v in obs.items()}, *(x.copy() for x in rest), {k: v.copy() for k, v in info.items()})


def _assert_car_equal(a, b, i, j=None):
    """Car i of step a equals car j (default i) of step b: observation, reward, flags, info, masks."""
    j = i if j is None else j
    (oa, *fa, ia), (ob, *fb, ib) = a, b
    for key in oa:
        np.testing.assert_array_equal(oa[key][i], ob[key][j], err_msg=key)
    for x, y in zip(fa, fb, strict=True):
        assert x[i] == y[j]
    assert ia.keys() == ib.keys()
    for key in ia:
        assert ia[key][i] == ib[key][j], key


def test_next_step_autoreset_resets_only_the_car_whose_episode_ended():
    """dirl.make_vec with images, NEXT_STEP mode: car 1 steers hard off the road while cars 0 and
    2 follow the expert. The step after car 1's termination ignores its action (hard left again)
    and returns its reset observation, sensors and image, with reward 0, neither flag and a new
    episode's info; from there car 1 repeats the first steps of a run in which it never crashed,
    and cars 0 and 2 are, step for step, exactly as in that run."""
    steps = 150

    def run(crash):
        env = dirl.make_vec("dirl-speedway", num_envs=3, seed=0, image_size=(32, 32))
        obs, info = env.reset(seed=0)
        out = [_copy((obs, np.zeros(3, np.float32), np.zeros(3, bool), np.zeros(3, bool), info))]
        t_end = None
        for t in range(1, steps + 1):
            actions = env.expert_actions()
            if crash and (t_end is None or t == t_end + 1):
                actions[1] = HARD_LEFT
            out.append(_copy(env.step(actions)))
            if crash and t_end is None and out[-1][2][1]:
                t_end = t
        return out, t_end

    calm, none = run(crash=False)
    crashed, t_end = run(crash=True)
    assert none is None and not any(s[2].any() or s[3].any() for s in calm)
    assert t_end is not None and t_end < steps - 20
    end, reset = crashed[t_end], crashed[t_end + 1]
    assert end[2].tolist() == [False, True, False] and not end[3].any()
    assert end[4]["off_track"][1] and end[1][1] < -100  # the fail penalty is in the last reward
    # The reset step: reward exactly 0, no flag, the first observation and info of an episode.
    assert reset[1][1] == 0.0 and not reset[2][1] and not reset[3][1]
    assert reset[4]["steps"][1] == 0 and reset[4]["dist_raced"][1] == 0.0 and reset[4]["lap"][1] == 0
    _assert_car_equal(reset, calm[0], 1)
    # Car 1's new episode is the calm run's first episode again, step for step.
    for k in range(steps - t_end):
        _assert_car_equal(crashed[t_end + 1 + k], calm[k], 1)
    # The other cars never noticed.
    for t in range(steps + 1):
        _assert_car_equal(crashed[t], calm[t], 0)
        _assert_car_equal(crashed[t], calm[t], 2)


def test_a_time_limit_on_the_step_of_a_termination_reports_the_termination():
    """Car 0 steers off the road and fails on step T, car 1 follows the expert. With max_steps = T
    both end on step T: car 0 terminated (its failure, penalty included; truncated False, the core's
    flags are exclusive), car 1 truncated; on step T + 1 both restart (reward 0, no flags, steps 0).
    With max_steps = T - 1 car 0 is truncated one step before it would fail."""

    def run(max_steps, steps=120):
        env = dirl.make_vec("dirl-speedway", num_envs=2, seed=0, image=False, max_steps=max_steps)
        env.reset(seed=0)
        out = [None]
        for _ in range(steps):
            actions = env.expert_actions()
            actions[0] = HARD_LEFT
            out.append(_copy(env.step(actions)))
        return out

    free = run(10_000)
    t_fail = next(t for t in range(1, len(free)) if free[t][2][0])
    assert not free[t_fail][3].any() and not free[t_fail][2][1]
    limited = run(t_fail)
    _, reward, term, trunc, info = limited[t_fail]
    assert term.tolist() == [True, False] and trunc.tolist() == [False, True]
    assert reward[0] == free[t_fail][1][0] < -100 and info["off_track"][0]
    for t in range(1, t_fail):
        assert not (limited[t][2].any() or limited[t][3].any())
    _, reward, term, trunc, info = limited[t_fail + 1]
    assert reward.tolist() == [0.0, 0.0] and not term.any() and not trunc.any() and info["steps"].tolist() == [0, 0]
    early = run(t_fail - 1)
    assert early[t_fail - 1][2].tolist() == [False, False] and early[t_fail - 1][3].tolist() == [True, True]
    assert early[t_fail][1].tolist() == [0.0, 0.0] and early[t_fail][4]["steps"].tolist() == [0, 0]


def test_info_masks_are_true_only_where_the_value_is_real():
    """Every info key of DirlVectorEnv has a bool `_key` mask. `lap_time` (the last completed
    lap's time) is real only once a car's episode has completed a lap: its mask is False before
    (the value 0 there means nothing), True after, and False again from the reset step of the
    car's next episode. The other keys are real on every step, so their masks are all True.
    dirl.make's info has `lap_time` exactly where the vector env's mask is True."""
    env = dirl.make_vec("dirl-spirals", num_envs=2, seed=0, image=False, max_steps=5000)
    single = dirl.make("dirl-spirals", image=False, max_steps=5000)
    obs, info = env.reset(seed=0)
    _, single_info = single.reset(seed=0)
    history = []

    def check(info, single_info):
        keys = [k for k in info if not k.startswith("_")]
        assert sorted(info) == sorted(keys + ["_" + k for k in keys])
        for key in keys:
            mask = info["_" + key]
            assert mask.dtype == bool and mask.shape == (2,)
            expected = info["lap"] >= 1 if key == "lap_time" else np.ones(2, bool)
            np.testing.assert_array_equal(mask, expected, err_msg=key)
        assert (info["lap_time"][~info["_lap_time"]] == 0).all()
        assert single_info == {k: info[k][0].item() for k in keys if info["_" + k][0]}
        history.append(info["_lap_time"].copy())

    check(info, single_info)
    for _ in range(3000):
        actions = env.expert_actions()
        info = env.step(actions)[4]
        single_info = single.step(actions[0])[4]
        check(info, single_info)
        if info["_lap_time"].all():
            break
    assert info["_lap_time"].all() and (20 < info["lap_time"]).all() and (info["lap_time"] < 80).all()
    assert not history[0].any() and not history[-2].all()  # False for a whole lap first
    # Car 0 crashes: on its reset step its lap time is no longer real; car 1's still is.
    for _ in range(300):
        actions = env.expert_actions()
        actions[0] = HARD_LEFT
        _, _, term, _, info = env.step(actions)
        if term[0]:
            break
    assert term[0] and info["_lap_time"].all()  # the final step still belongs to the lapped episode
    info = env.step(env.expert_actions())[4]
    assert info["_lap_time"].tolist() == [False, True] and info["lap_time"][0] == 0 and info["steps"][0] == 0
