"""The learning pipeline end to end on tiny budgets: every algorithm updates its weights,
`dirl.train --quick` writes its run folder, `--resume` survives SIGKILL, and
`dirl.experiments paper --quick` writes every plot and table."""
from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
from torch import nn

import dirl
from dirl.ddpg import ALGOS, DDPGConfig, Learner
from dirl.nets import ILNet

ENV = {**os.environ, "DIRL_RENDER_BACKEND": os.environ.get("DIRL_RENDER_BACKEND", "vulkan")}


@pytest.mark.parametrize("algo", ALGOS)
def test_one_update_of_each_algorithm_changes_its_weights(algo):
    torch.manual_seed(0)
    cfg = DDPGConfig(algo=algo, batch_size=8, amddpg_k=2)
    learner = Learner(cfg, ILNet(), torch.device("cpu"))
    ring = dirl.ReplayRing(64, learner.obs_shape, np.uint8 if learner.stores_images else np.float32, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(4):
        if learner.stores_images:
            obs = rng.integers(0, 255, (4, *learner.obs_shape), dtype=np.uint8)
            nxt = rng.integers(0, 255, (4, *learner.obs_shape), dtype=np.uint8)
        else:
            obs = rng.standard_normal((4, *learner.obs_shape)).astype(np.float32)
            nxt = rng.standard_normal((4, *learner.obs_shape)).astype(np.float32)
        ring.add_batch(obs, rng.random((4, 3), dtype=np.float32), rng.standard_normal(4).astype(np.float32),
                       np.zeros(4, bool), np.zeros(4, bool), nxt)
    before = [copy.deepcopy(a.state_dict()) for a in learner.agents]
    learner.update(ring, updates_done=0)
    for a, b in zip(learner.agents, before, strict=True):
        after = a.state_dict()
        for part in ("actor.", "critic."):
            assert any(not torch.equal(after[k], b[k]) for k in after if k.startswith(part)), f"{algo}: {part} unchanged"


@pytest.mark.parametrize("algo", ["dirl", "ddpg-features", "amddpg"])
def test_an_asymmetric_critic_sees_the_sensors_and_the_actor_does_not(algo):
    from dirl.ddpg import CRITIC_SENSORS

    torch.manual_seed(0)
    il = ILNet()
    cfg = DDPGConfig(algo=algo, batch_size=8, amddpg_k=2, critic_sensors=True, il_anchor=1.0)
    learner = Learner(cfg, il, torch.device("cpu"))
    fdim = cfg.net.feature_dim
    assert learner.obs_shape == (fdim + len(CRITIC_SENSORS),)
    images = torch.randint(0, 255, (4, 3, 64, 64), dtype=torch.uint8).numpy()
    sensors = np.random.default_rng(0).standard_normal((4, len(dirl.SENSOR_NAMES))).astype(np.float32) * 50
    stored = learner.encode(images, sensors)
    i_speed = dirl.SENSOR_NAMES.index("speedX")
    np.testing.assert_allclose(stored[:, fdim + list(CRITIC_SENSORS).index("speedX")], sensors[:, i_speed] * 0.01, rtol=1e-6)
    np.testing.assert_array_equal(stored[:, :fdim], learner.encode(images)[:, :fdim])
    # The actor reads the features only; the critic's value depends on the sensors.
    other = stored.copy()
    other[:, fdim:] = 0.0
    np.testing.assert_array_equal(learner.act(stored), learner.act(other))
    agent = learner.agents[0]
    a = torch.zeros(4, 3)
    assert not torch.allclose(agent.critic(torch.from_numpy(stored), a), agent.critic(torch.from_numpy(other), a))
    ring = dirl.ReplayRing(64, learner.obs_shape, np.float32, seed=0)
    for _ in range(4):
        ring.add_batch(stored, np.random.default_rng(1).random((4, 3), dtype=np.float32), np.ones(4, np.float32),
                       np.zeros(4, bool), np.zeros(4, bool), stored)
    before = copy.deepcopy(agent.state_dict())
    learner.update(ring, updates_done=10**6)
    after = agent.state_dict()
    for part in ("actor.", "critic."):
        assert any(not torch.equal(after[k], before[k]) for k in after if k.startswith(part)), part
    with pytest.raises(ValueError, match="critic_sensors"):
        Learner(DDPGConfig(algo="ddpg", critic_sensors=True), None, torch.device("cpu"))


def learn_from_one_batch(learner: Learner, stored: np.ndarray, seed: int, updates: int = 20) -> None:
    """`updates` updates (actor included) from a ring holding `stored` once, with random actions
    and rewards of the size eq7 pays."""
    n = len(stored)
    ring = dirl.ReplayRing(64, learner.obs_shape, np.float32, seed=0)
    rng = np.random.default_rng(seed)
    ring.add_batch(stored, rng.random((n, 3), dtype=np.float32), rng.standard_normal(n).astype(np.float32) * 100,
                   np.zeros(n, bool), np.zeros(n, bool), stored)
    for _ in range(updates):
        learner.update(ring, updates_done=10**6)


def test_il_steering_keeps_the_il_policys_steering_and_learns_the_speed():
    torch.manual_seed(0)
    il = ILNet()
    cfg = DDPGConfig(algo="dirl", batch_size=16, il_steering=True, il_anchor=1.0, actor_lr=1e-2)
    learner = Learner(cfg, il, torch.device("cpu"))
    x = torch.randint(0, 255, (8, 3, 64, 64), dtype=torch.uint8)
    stored = learner.encode(x.numpy())
    learn_from_one_batch(learner, stored, seed=0)
    with torch.no_grad():
        il_a = il(x).numpy()
    a = learner.act(stored)
    np.testing.assert_array_equal(a[:, 0], il_a[:, 0])  # the steering is IL's, exactly
    assert np.abs(a[:, 1:] - il_a[:, 1:]).max() > 1e-3  # the speed has moved
    with pytest.raises(ValueError, match="il_steering"):
        Learner(DDPGConfig(algo="ddpg-features", il_steering=True), il, torch.device("cpu"))


def test_il_steering_with_a_margin_moves_the_line_by_less_than_the_margin():
    from dirl.ddpg import ILSteering

    torch.manual_seed(0)
    il_actor, actor = nn.Linear(4, 3), nn.Linear(4, 3)
    x = torch.randn(64, 4) * 3
    with torch.no_grad():
        il_steer, own = il_actor(x)[:, 0], actor(x)
    assert (own[:, 0] - il_steer).abs().max() > 1.0  # the two actors' lines differ by far more than the margin
    out = ILSteering(il_actor, actor, margin=0.2)(x)
    assert (out[:, 0] - il_steer).abs().max() <= 0.2 + 1e-6 and (out[:, 0] - il_steer).abs().max() > 0.15
    assert torch.equal(out[:, 1:], own[:, 1:]) and torch.equal(ILSteering(il_actor, actor)(x)[:, 0], il_steer)
    out[:, 0].sum().backward()  # the learned actor's steering gets the gradient, within the margin
    assert actor.weight.grad[0].abs().sum() > 0 and il_actor.weight.grad is None
    for bad in (dict(il_steering_margin=0.1), dict(il_steering=True, il_steering_margin=-0.1)):
        with pytest.raises(ValueError, match="il_steering_margin"):
            Learner(DDPGConfig(algo="dirl", **bad), ILNet(), torch.device("cpu"))


@pytest.mark.parametrize("algo", ["dirl", "ddpg-features", "amddpg"])
def test_an_actor_with_the_speed_reads_it_and_starts_as_the_il_actor(algo):
    from dirl.ddpg import CRITIC_SENSORS

    torch.manual_seed(0)
    il = ILNet()
    cfg = DDPGConfig(algo=algo, batch_size=8, amddpg_k=2, critic_sensors=True, actor_speed=True, il_anchor=1.0,
                     il_steering=algo == "dirl", actor_lr=1e-2)
    learner = Learner(cfg, il, torch.device("cpu"))
    fdim = cfg.net.feature_dim
    images = torch.randint(0, 255, (8, 3, 64, 64), dtype=torch.uint8)
    sensors = np.random.default_rng(0).standard_normal((8, len(dirl.SENSOR_NAMES))).astype(np.float32) * 50
    stored = learner.encode(images.numpy(), sensors)
    if algo == "dirl":  # the speed's weights start at zero: the IL actor's actions
        with torch.no_grad():
            np.testing.assert_allclose(learner.act(stored), il(images).numpy(), atol=1e-6)
    learn_from_one_batch(learner, stored, seed=1)
    # The actor now depends on the speed column and on no other sensor; the policy feeds it.
    faster, other = stored.copy(), stored.copy()
    faster[:, fdim + list(CRITIC_SENSORS).index("speedX")] += 1.0
    other[:, fdim:] = 0.0
    other[:, fdim + list(CRITIC_SENSORS).index("speedX")] = stored[:, fdim + list(CRITIC_SENSORS).index("speedX")]
    assert np.abs(learner.act(faster)[:, 1:] - learner.act(stored)[:, 1:]).max() > 1e-4
    np.testing.assert_array_equal(learner.act(other), learner.act(stored))
    obs = {"image": images.numpy(), "sensors": sensors}
    np.testing.assert_allclose(learner.policy()(obs), learner.act(stored), atol=1e-6)
    if algo == "dirl":  # the steering is still exactly IL's
        with torch.no_grad():
            np.testing.assert_array_equal(learner.act(faster)[:, 0], learner.act(stored)[:, 0])
    with pytest.raises(ValueError, match="actor_speed"):
        Learner(DDPGConfig(algo=algo, actor_speed=True), il, torch.device("cpu"))


def test_dirl_actor_starts_from_the_il_action_net():
    il = ILNet()
    learner = Learner(DDPGConfig(algo="dirl"), il, torch.device("cpu"))
    x = torch.randint(0, 255, (3, 3, 64, 64), dtype=torch.uint8)
    stored = learner.encode(x.numpy())
    np.testing.assert_allclose(learner.act(stored), il(x).detach().numpy(), atol=1e-6)
    rand = Learner(DDPGConfig(algo="ddpg-features"), il, torch.device("cpu"))
    assert not np.allclose(rand.act(stored), il(x).detach().numpy(), atol=1e-3)


def run_cli(args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", *args], env=ENV, capture_output=True, text=True, timeout=timeout, **kw)


def test_the_collector_holds_actions_for_the_configured_repeat():
    from dirl.ddpg import Collector

    cfg = DDPGConfig(algo="dirl", num_envs=2, action_repeat=4, max_episode_steps=30, track="dirl-speedway")
    learner = Learner(cfg, ILNet(), torch.device("cpu"))
    ring = dirl.ReplayRing(256, learner.obs_shape, np.float32, seed=0)
    col = Collector(cfg, learner, ring, np.random.default_rng(0))
    assert col.env.action_repeat == 4 and col.noise.dt == pytest.approx(0.08)
    for _ in range(30):
        col.step()
    # 30 actions of 4 control steps each: the cars' episodes were cut after 30 actions, not 30 steps.
    assert col.steps == 60 and len(ring) == 60 and all(e["length"] <= 30 for e in col.episodes)
    assert col.env.max_steps == 120


def test_a_test_drive_with_action_repeat_counts_actions_and_times_the_drive_in_20_ms_steps():
    from dirl.il import evaluate_policy

    names = list(dirl.SENSOR_NAMES)
    i_angle, i_pos = names.index("angle"), names.index("trackPos")

    def hold_axis(obs):
        s = obs["sensors"][0]
        return np.array([[np.clip(2 * s[i_angle] - 0.3 * s[i_pos], -1, 1), 1.0, 0.0]], np.float32)

    one = evaluate_policy(hold_axis, "dirl-speedway", max_steps=200, horizon=200)
    four = evaluate_policy(hold_axis, "dirl-speedway", max_steps=50, horizon=50, action_repeat=4)
    assert one["steps"] == 200 and four["steps"] == 50 and len(four["trajectory"]) == 50
    # The same 4 s of full throttle: the same distance, speed and return, whoever counts the steps.
    assert four["distance_m"] == pytest.approx(one["distance_m"], rel=0.02) and one["distance_m"] > 40
    assert four["avg_speed_kmh"] == pytest.approx(one["avg_speed_kmh"], rel=0.02)
    assert four["return_50"] == pytest.approx(one["return_200"], rel=0.03)


def test_drives_from_many_starts_share_their_starts_and_stop_counting_at_a_failure():
    from dirl.yardstick import drive_from_starts

    names = list(dirl.SENSOR_NAMES)
    i_angle, i_pos = names.index("angle"), names.index("trackPos")

    def hold_axis(obs, env):
        s = obs["sensors"]
        return np.stack([np.clip(2 * s[:, i_angle] - 0.3 * s[:, i_pos], -1, 1), np.full(len(s), 0.5),
                         np.zeros(len(s))], axis=1).astype(np.float32)

    def hard_left(obs, env):
        return np.tile(np.array([[1.0, 1.0, 0.0]], np.float32), (len(obs["sensors"]), 1))

    kw = dict(image_size=(32, 32), action_repeat=4)
    a = drive_from_starts("dirl-speedway", 6, 40, hold_axis, **kw)
    b = drive_from_starts("dirl-speedway", 6, 40, hold_axis, **kw)
    other = drive_from_starts("dirl-speedway", 6, 40, hold_axis, seed=1, **kw)
    np.testing.assert_array_equal(a["return"], b["return"])  # deterministic, start by start
    assert len(np.unique(np.round(a["start_m"]))) == 6 and not np.allclose(a["start_m"], other["start_m"])
    assert not a["failed"].any() and (a["return"] > 0).all()
    # Off the road within 40 actions: a failed car's return is the same after 80 (its resets do not count).
    short = drive_from_starts("dirl-speedway", 6, 40, hard_left, **kw)
    long = drive_from_starts("dirl-speedway", 6, 80, hard_left, **kw)
    assert short["failed"].all()
    np.testing.assert_array_equal(short["return"], long["return"])
    with pytest.raises(ValueError, match="starts"):
        drive_from_starts("dirl-speedway", 0, 40, hold_axis)


def test_the_eq7_yardstick_driver_holds_eq7s_curve_speed():
    """The hand-written eq7 driver (dirl.yardstick) on dirl-speedway: no failure, ~50 km/h in
    curves, much faster on straights; its planned speed at 50 m is the braking profile's."""
    from dirl.yardstick import eq7_driver_actions, target_speed

    assert target_speed(5.0) == 50.0 and target_speed(50.0) == pytest.approx(3.6 * np.sqrt((50 / 3.6) ** 2 + 640))
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, reward="eq7", max_steps=5000, image=False)
    obs, _ = env.reset(seed=0)
    i_v, i_d1 = env.sensor_names.index("speedX"), env.sensor_names.index("d1")
    rows, failures = [], 0
    for _ in range(2000):
        obs, _, term, _, _ = env.step(eq7_driver_actions(env, obs["sensors"]))
        rows.append(obs["sensors"][:, [i_v, i_d1]].copy())
        failures += int(term.sum())
    v, d1 = np.concatenate(rows).T
    assert failures == 0
    assert abs(v[d1 <= 10].mean() - 50.0) < 8.0 and v[d1 > 50].mean() > 90.0
    # Another steering (a policy's) replaces the expert's alone; a curve speed per car plans each.
    own = eq7_driver_actions(env, obs["sensors"])
    given = eq7_driver_actions(env, obs["sensors"], steering=np.array([0.25, -0.5], np.float32))
    assert given[:, 0].tolist() == [0.25, -0.5] and np.array_equal(given[:, 1:], own[:, 1:])
    per_car = eq7_driver_actions(env, obs["sensors"], curve_speed=np.array([50.0, 20.0]))
    assert np.array_equal(per_car[0], own[0])
    assert np.array_equal(per_car[1], eq7_driver_actions(env, obs["sensors"], curve_speed=20.0)[1])


def test_train_quick_writes_a_complete_run_folder(tmp_path):
    r = run_cli(["dirl.train", "--quick", "--out", str(tmp_path), "--no-progress"])
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = list(tmp_path.iterdir())
    for f in ("config.json", "report.md", "summary.json", "learning_curve.png", "return_300.png",
              "trajectories.png", "speed_map.png", "il/il.pt", "il/dataset.npz", "il/dagger.csv",
              "rl/latest.pt", "rl/best.pt", "rl/replay.bin", "rl/episodes.csv"):
        assert (run / f).is_file(), f
    summary = json.loads((run / "summary.json").read_text())
    # The final policy and the one of the best greedy test drive (rl/best.pt).
    assert {r["policy"] for r in summary["evaluation"]} == {"il", "dirl", "dirl-best"}
    # Each also from --eval-starts (2 in --quick) random points: the IL policy earns there.
    il_row = next(r for r in summary["evaluation"] if r["policy"] == "il")
    assert il_row["return (300 steps, random starts)"] > 0 and "random starts" in (run / "report.md").read_text()
    assert summary["rl"]["env_steps"] >= 600
    # Greedy test drives before learning and every --eval-every (300 in --quick) env steps.
    tests = summary["rl"]["tests"]
    assert [t["env_steps"] for t in tests][:1] == [0] and len(tests) >= 3
    assert all(t["steps"] >= 1 and "return_3000" in t for t in tests)
    assert (run / "rl" / "tests.csv").is_file()


def test_train_quick_with_the_shipped_dirl_speed_config(tmp_path):
    """configs/dirl-speed.toml end to end: IL affordances, n-step targets, action repeat 4, the
    asymmetric critic, the per-output anchor; the run says in its report what a step is."""
    config = os.path.join(os.path.dirname(__file__), "..", "configs", "dirl-speed.toml")
    r = run_cli(["dirl.train", "--quick", "--config", config, "--out", str(tmp_path), "--no-progress"])
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = list(tmp_path.iterdir())
    assert "Action repeat 4" in (run / "report.md").read_text()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["config"]["critic_sensors"] and summary["config"]["n_step"] == 3
    assert summary["rl"]["env_steps"] >= 600
    # The IL stage trained an affordance head on the labelled states' true sensors and kept both.
    from dirl.il import AFFORDANCES, load_il_checkpoint
    from dirl.storage import load_dataset

    net, _ = load_il_checkpoint(run / "il" / "il.pt")
    assert net.affordance is not None and net.affordance.out_features == len(AFFORDANCES)
    arrays, _ = load_dataset(run / "il" / "dataset.npz")
    assert arrays["affordances"].shape == (len(arrays["actions"]), len(AFFORDANCES))
    speeds = arrays["affordances"][:, list(AFFORDANCES).index("speedX")]
    assert speeds.max() > 0.2  # the cars drove: over 20 km/h, labelled as speedX x 0.01
    # The analysis scripts' loader rebuilds the run's learner with its options and final weights.
    from dirl.storage import load_checkpoint
    from dirl.train import load_run_learner

    learner, il_net, cfg = load_run_learner(run)
    assert cfg.n_step == 3 and learner.cfg.n_step == 3 and learner.cfg.critic_sensors
    assert il_net.affordance is not None
    saved = load_checkpoint(run / "rl" / "latest.pt")["learner"]["agent0"]["module"]
    assert all(torch.equal(v, saved[k]) for k, v in learner.agents[0].state_dict().items())


def test_train_help_documents_every_option():
    r = run_cli(["dirl.train", "--help"])
    assert r.returncode == 0
    for opt in ("--algo", "--track", "--reward", "--seed", "--il-labels", "--dagger-rounds", "--episodes",
                "--steps", "--num-envs", "--device", "--config", "--out", "--resume", "--il-checkpoint", "--quick"):
        assert opt in r.stdout


def test_bad_options_are_refused(tmp_path):
    r = run_cli(["dirl.train", "--algo", "ppo", "--out", str(tmp_path)])
    assert r.returncode != 0 and "--algo" in r.stderr
    cfg = tmp_path / "c.toml"
    cfg.write_text('steps = 10\nbogus = 1\n')
    r = run_cli(["dirl.train", "--config", str(cfg), "--out", str(tmp_path)])
    assert r.returncode != 0 and "bogus" in r.stderr


def test_resume_after_sigkill_continues_from_the_last_checkpoint(tmp_path):
    args = ["dirl.train", "--quick", "--algo", "ddpg-features", "--steps", "4000", "--checkpoint-every-s", "1",
            "--out", str(tmp_path), "--no-progress", "--no-threaded"]
    p = subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.time() + 300
    latest = None
    while time.time() < deadline:
        runs = list(tmp_path.iterdir())
        if runs and (runs[0] / "rl" / "latest.pt").is_file():
            latest = runs[0] / "rl" / "latest.pt"
            time.sleep(1.5)
            break
        if p.poll() is not None:
            break
        time.sleep(0.2)
    assert latest is not None, p.communicate()[1][-3000:]
    p.send_signal(signal.SIGKILL)
    p.wait()
    from dirl.storage import load_checkpoint

    steps_at_kill = load_checkpoint(latest)["env_steps"]
    assert 0 < steps_at_kill < 4000
    r = run_cli(["dirl.train", "--resume", str(latest.parent.parent), "--no-progress"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "resuming at" in r.stdout
    summary = json.loads((latest.parent.parent / "summary.json").read_text())
    assert summary["rl"]["env_steps"] >= 4000


def test_ctrl_c_writes_a_checkpoint_and_exits_cleanly(tmp_path):
    args = ["dirl.train", "--quick", "--algo", "ddpg-features", "--steps", "100000", "--out", str(tmp_path), "--no-progress"]
    p = subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 300
    runs = []
    while time.time() < deadline and p.poll() is None:
        runs = list(tmp_path.iterdir())
        if runs and (runs[0] / "il" / "il.pt").is_file():
            time.sleep(4)  # well into the RL stage
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-3000:]
    assert "Traceback" not in err
    assert "--resume" in out
    assert (runs[0] / "rl" / "latest.pt").is_file()


def test_experiments_paper_quick_writes_every_plot_and_table(tmp_path, shared_track):
    g1 = shared_track("g-track-1")
    r = run_cli(["dirl.experiments", "paper", "--quick", "--out", str(tmp_path), "--no-progress",
                 "--tracks", f"{g1},dirl-technical,dirl-spirals"], timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    for claim in ("30-60 %", "half the training episodes", "completes every map", "smoother"):
        assert claim in md
    # Beside the 300-step ratios: the eq7 plan steered by each track's IL policy, as a ratio too.
    assert md.count("the eq7 plan with IL's steering: ") == 3
    assert md.count("from random starts: ") == 3  # and DIRL against IL from the runs' random starts
    for png in ("learning_curves_g-track-1.png", "learning_curves_dirl-technical.png", "il_vs_dirl_return_300.png",
                "trajectories_il_vs_dirl.png", "speed_map_dirl.png"):
        assert (tmp_path / png).is_file(), png
    rows = json.loads((tmp_path / "experiment.json").read_text())["rows"]
    algos = {(r["track"], r["algorithm"]) for r in rows}
    for t in ("g-track-1", "dirl-technical", "dirl-spirals"):
        for a in ("il", "ddpg", "amddpg", "dirl"):
            assert (t, a) in algos
    assert ("g-track-1", "dirl-eq6") in algos and ("g-track-1", "dirl-eq6-limit50") in algos
    assert ("g-track-1", "dirl (best test)") in algos and ("g-track-1", "ddpg (best test)") in algos


def test_experiments_dirl_config_splits_its_settings_and_refuses_what_the_experiment_sets(tmp_path):
    from dirl.experiments import read_dirl_config

    config = os.path.join(os.path.dirname(__file__), "..", "configs", "dirl-speed.toml")
    shared, dirl_only = read_dirl_config(config)
    # Every run: the IL rows are measured in the same steps, from the same (affordance-trained) IL stage.
    assert shared == {"action_repeat": 4, "il_affordances": 1.0}
    assert dirl_only["critic_sensors"] and "action_repeat" not in dirl_only and "algo" not in dirl_only
    for text, match in (('algo = "amddpg"\n', "sets algo"), ('reward = "eq6"\n', "set by the experiment"),
                        ("no_such_option = 1\n", "unknown option"), ("action_repeat = 0\n", "--action-repeat")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(SystemExit, match=match):
            read_dirl_config(str(bad))


def test_experiments_paper_quick_with_a_dirl_config(tmp_path):
    config = os.path.join(os.path.dirname(__file__), "..", "configs", "dirl-speed.toml")
    r = run_cli(["dirl.experiments", "paper", "--quick", "--out", str(tmp_path), "--no-progress",
                 "--tracks", "dirl-speedway", "--algos", "dirl", "--dirl-config", config], timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    assert "DIRL settings from" in md and "held for 4 control steps" in md
    configs = {}
    for run in (tmp_path / "runs").iterdir():
        c = json.loads((run / "config.json").read_text())
        configs[(c["algo"], c["reward"])] = c
    assert set(configs) == {("dagger", "eq7"), ("dirl", "eq7"), ("dirl", "eq6"), ("dirl", "eq6-limit50")}
    assert all(c["action_repeat"] == 4 and c["il_affordances"] == 1.0 for c in configs.values())
    assert not configs[("dagger", "eq7")]["critic_sensors"] and configs[("dirl", "eq6")]["critic_sensors"]
    assert configs[("dagger", "eq7")]["n_step"] == 1 and configs[("dirl", "eq7")]["n_step"] == 3
