"""The learning pipeline on tiny budgets, through its real paths: every algorithm's update,
the collector's transitions, the rollout's stop rules and figures, `dirl.train --quick` and
its run folder, resume after SIGKILL (state equal to the checkpoint), Ctrl-C, and
`dirl.experiments paper --quick`."""
from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import dirl
from dirl.learn.config import RL_ALGOS, TrainConfig, from_dict
from dirl.learn.evaluate import Starts, from_starts, rollout, start_line_drive
from dirl.learn.nets import ILNet, NetConfig
from dirl.learn.rl.learner import Learner

ENV = {**os.environ, "DIRL_RENDER_BACKEND": os.environ.get("DIRL_RENDER_BACKEND", "vulkan")}
CPU = torch.device("cpu")
CONFIGS = Path(__file__).resolve().parent.parent / "configs"
NAMES = list(dirl.SENSOR_NAMES)
I_ANGLE, I_POS = NAMES.index("angle"), NAMES.index("trackPos")


def hold_axis(obs, env=None, throttle=1.0):
    s = obs["sensors"]
    return np.stack([np.clip(2 * s[:, I_ANGLE] - 0.3 * s[:, I_POS], -1, 1), np.full(len(s), throttle),
                     np.zeros(len(s))], axis=1).astype(np.float32)


def hard_left(obs, env=None):
    return np.tile(np.array([[1.0, 1.0, 0.0]], np.float32), (len(obs["sensors"]), 1))


def run_cli(args, timeout=600, **kw):
    return subprocess.run([sys.executable, "-m", *args], env=ENV, capture_output=True, text=True, timeout=timeout, **kw)


@pytest.mark.parametrize("algo", RL_ALGOS)
def test_one_update_of_each_algorithm_changes_its_actor_and_critic(algo):
    torch.manual_seed(0)
    cfg = from_dict(TrainConfig, {"run": {"algo": algo}, "rl": {"batch_size": 8, "amddpg_k": 2}})
    learner = Learner(cfg, ILNet(), CPU)
    ring = dirl.ReplayRing(64, learner.obs_shape, np.uint8 if learner.stores_images else np.float32, seed=0)
    rng = np.random.default_rng(0)
    for _ in range(8):
        if learner.stores_images:
            obs, nxt = (rng.integers(0, 255, (4, *learner.obs_shape), dtype=np.uint8) for _ in range(2))
        else:
            obs, nxt = (rng.standard_normal((4, *learner.obs_shape)).astype(np.float32) for _ in range(2))
        ring.add_batch(obs, rng.random((4, 3), dtype=np.float32), rng.standard_normal(4).astype(np.float32),
                       np.zeros(4, bool), np.zeros(4, bool), nxt)
    before = copy.deepcopy(learner.agent.state_dict())
    stats = learner.update(ring, train_actor=True)
    after = learner.agent.state_dict()
    for part in ("actor.", "critic."):
        assert any(not torch.equal(after[k], before[k]) for k in after if k.startswith(part)), f"{algo}: {part}"
    assert np.isfinite(float(stats["critic_loss"])) and np.isfinite(float(stats["actor_loss"]))


def _collector(**rl):
    from dirl.learn.rl.collector import Collector
    from dirl.learn.rl.loop import ring_capacity

    cfg = from_dict(TrainConfig, {"run": {"image_size": [32, 32]}, "rl": {"num_envs": 2} | rl})
    learner = Learner(cfg, ILNet(NetConfig(image_size=(32, 32))), CPU)
    ring = dirl.ReplayRing(ring_capacity(cfg), learner.obs_shape, np.float32, seed=0)
    return Collector(cfg, learner, ring, np.random.default_rng(0)), ring


def test_the_collector_holds_actions_for_the_repeat_and_truncates_in_actions():
    col, ring = _collector(action_repeat=4, max_episode_steps=30, random_start=False)
    col.actor.act = lambda stored, member=None: np.tile(np.array([[0.0, 0.5, 0.0]], np.float32), (len(stored), 1))
    col.noise_start = 0.0  # straight down the start straight: no failure before the time limit
    assert col.env.action_repeat == 4 and col.noise.dt == pytest.approx(0.08) and col.env.max_steps == 120
    for _ in range(31):
        col.step()
    assert col.steps == 62 - 2  # 31 steps of 2 cars, less each car's reset step after its truncation
    trunc = [e for e in col.episodes if e["truncated"]]
    assert trunc and all(e["length"] == 30 for e in trunc)
    s = ring.sample(4096)
    # A real truncation: stored as truncated and not terminated (so it bootstraps); the reset
    # step after it is no transition (no stored next_obs equals a reset observation's successor).
    assert s["truncated"].any() and not (s["truncated"] & s["terminated"]).any()
    assert len(ring) == col.steps


def test_terminated_transitions_are_stored_terminated_and_the_reset_step_is_not_stored():
    col, ring = _collector(max_episode_steps=400)
    col.actor.act = lambda stored, member=None: np.tile(np.array([[1.0, 1.0, 0.0]], np.float32), (len(stored), 1))
    col.noise_start = 0.0
    for _ in range(400):
        col.step()
        if col.episodes:
            break
    assert col.episodes and not col.episodes[0]["truncated"] and col.episodes[0]["off_track"]
    n = len(ring)
    s = ring.sample(4096)
    assert s["terminated"].any() and not s["truncated"].any()
    ended = int(col.ended.sum())
    assert ended >= 1
    col.step()  # the failed cars' reset step is no transition: only the others' are stored
    assert len(ring) == n + 2 - ended


def test_a_drive_with_action_repeat_counts_actions_and_times_the_drive_in_20_ms_steps():
    one = start_line_drive(hold_axis, "dirl-speedway", steps=200, laps=None, horizons=(200,))
    four = start_line_drive(hold_axis, "dirl-speedway", steps=50, action_repeat=4, laps=None, horizons=(50,))
    assert one["steps"] == 200 and four["steps"] == 50 and len(four["trajectory"]) == 50
    assert four["distance_m"] == pytest.approx(one["distance_m"], rel=0.02) and one["distance_m"] > 40
    assert four["avg_speed_kmh"] == pytest.approx(one["avg_speed_kmh"], rel=0.02)
    assert four["return_50"] == pytest.approx(one["return_200"], rel=0.03)


def test_drives_from_many_starts_share_their_starts_and_stop_counting_at_a_failure():
    kw = dict(image_size=(32, 32), action_repeat=4)
    a = from_starts(lambda o, e: hold_axis(o, e, 0.5), "dirl-speedway", 6, steps=40, **kw)
    b = from_starts(lambda o, e: hold_axis(o, e, 0.5), "dirl-speedway", 6, steps=40, **kw)
    other = from_starts(lambda o, e: hold_axis(o, e, 0.5), "dirl-speedway", 6, seed=1, steps=40, **kw)
    np.testing.assert_array_equal(a.returns[40], b.returns[40])
    assert len(np.unique(np.round(a.start_m))) == 6 and not np.allclose(a.start_m, other.start_m)
    assert not a.failed.any() and (a.returns[40] > 0).all()
    short = from_starts(hard_left, "dirl-speedway", 6, steps=40, **kw)
    long = from_starts(hard_left, "dirl-speedway", 6, steps=80, **kw)
    assert short.failed.all() and set(short.failure) <= {"off_track", "crashed"}
    np.testing.assert_array_equal(short.returns[40], long.returns[80])  # a failed car's resets do not count
    with pytest.raises(ValueError, match="starts"):
        Starts.random(0, 0)


def test_a_lap_stops_a_car_at_its_horizon_and_the_figures_are_the_drives():
    """The expert laps dirl-speedway: its drive stops once it has a lap and 300 actions, with
    a lap time, no failure and its first-300 return equal to a 300-action drive's."""
    from dirl.learn.yardstick import expert

    lap = rollout("dirl-speedway", expert, steps=20_000, laps=1, horizons=(300,), image=False)
    r = lap.row(0)
    assert r["laps"] == 1 and r["failure"] == "none" and r["lap_time_s"] > 10
    assert r["distance_m"] >= dirl.load_track("dirl-speedway").length and r["steps"] < 20_000
    assert r["lap_time_s"] == pytest.approx(r["steps"] * 0.02, abs=1.0)
    short = rollout("dirl-speedway", expert, steps=300, laps=None, horizons=(300,), image=False)
    assert short.row(0)["return_300"] == pytest.approx(r["return_300"]) and short.row(0)["laps"] == 0


def test_the_reference_driver_holds_eq7s_curve_speed():
    from dirl.learn.yardstick import eq7_driver_actions, plan_with_steering, target_speed

    assert target_speed(5.0) == 50.0 and target_speed(50.0) == pytest.approx(3.6 * np.sqrt((50 / 3.6) ** 2 + 640))
    d = rollout("dirl-speedway", plan_with_steering(), Starts.random(2, 0), steps=2000, laps=None, horizons=(2000,),
                image=False)
    traj = np.concatenate(d.trajectories)
    v, d1 = traj[:, 2], traj[:, 4]
    assert not d.failed.any() and abs(v[d1 <= 10].mean() - 50.0) < 8.0 and v[d1 > 50].mean() > 90.0
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, image=False)
    obs, _ = env.reset(seed=0)
    own = eq7_driver_actions(env, obs["sensors"])
    given = eq7_driver_actions(env, obs["sensors"], steering=np.array([0.25, -0.5], np.float32))
    assert given[:, 0].tolist() == [0.25, -0.5] and np.array_equal(given[:, 1:], own[:, 1:])


def _summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def test_train_quick_writes_a_complete_run_folder(tmp_path):
    r = run_cli(["dirl.train", "--quick", "--run.out", str(tmp_path), "--run.no-progress"])
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = list(tmp_path.iterdir())
    for f in ("config.toml", "report.md", "summary.json", "learning_curve.png", "return_300.png",
              "trajectories.png", "speed_map.png", "il/il.pt", "il/dataset.npz", "il/dagger.csv",
              "rl/latest.pt", "rl/best.pt", "rl/replay.bin", "rl/episodes.csv", "rl/tests.csv"):
        assert (run / f).is_file(), f
    summary = _summary(run)
    rows = {r["policy"]: r for r in summary["evaluation"]}
    assert set(rows) == {"il", "dirl", "dirl-best"}
    assert summary["rl"]["env_steps"] >= 600 and summary["rl"]["updates"] > 0
    tests = summary["rl"]["tests"]
    assert [t["env_steps"] for t in tests][:1] == [0] and len(tests) >= 3
    # The split, end to end: before any update DIRL's policy is the IL policy, so its first
    # test drive is the IL policy's test drive, figure for figure.
    il = json.loads((run / "eval.json").read_text())[f"{summary['config']['run']['track']}|il"]
    for k in ("distance_m", "return_300", "steps", "failure", "lap_time_s"):
        assert tests[0][k] == il[k], k
    assert len(il["returns_300_starts"]) == 2 and np.mean(il["returns_300_starts"]) == pytest.approx(il["return_300_starts"])
    # The saved config rebuilds the run: the same tree, and a learner with latest.pt's weights.
    from dirl.learn.config import load_file, with_quick
    from dirl.learn.pipeline import load_run
    from dirl.learn.storage import load_checkpoint

    cfg = load_file(run / "config.toml")
    want = with_quick(TrainConfig())
    assert cfg.rl == want.rl and cfg.il == want.il and cfg.eval == want.eval
    learner, _, _ = load_run(run)
    saved = load_checkpoint(run / "rl" / "latest.pt")["learner"]["module"]
    assert all(torch.equal(v, saved[k]) for k, v in learner.agent.state_dict().items())


def test_train_quick_with_the_shipped_preset(tmp_path):
    r = run_cli(["dirl.train", "--quick", "--config", str(CONFIGS / "dirl-speed.toml"), "--run.out", str(tmp_path),
                 "--run.no-progress", "--rl.steps", "400"])
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = list(tmp_path.iterdir())
    assert "Action repeat 4" in (run / "report.md").read_text()
    c = _summary(run)["config"]
    assert c["rl"]["critic_sensors"] and c["rl"]["n_step"] == 3 and c["rl"]["steps"] == 400  # the CLI over the file
    from dirl.learn.data import AFFORDANCES
    from dirl.learn.split import load_il_checkpoint
    from dirl.learn.storage import load_dataset

    net, _ = load_il_checkpoint(run / "il" / "il.pt")
    assert net.affordance is not None and net.affordance.out_features == len(AFFORDANCES)
    arrays, _ = load_dataset(run / "il" / "dataset.npz")
    assert arrays["affordances"][:, list(AFFORDANCES).index("speedX")].max() > 0.2


def test_bad_options_and_old_run_folders_are_refused_with_a_reason(tmp_path):
    r = run_cli(["dirl.train", "--run.algo", "ppo", "--run.out", str(tmp_path)])
    assert r.returncode != 0 and "run.algo" in r.stderr.replace("-", "_").replace("run_algo", "run.algo")
    cfg = tmp_path / "c.toml"
    cfg.write_text('[rl]\nsteps = 10\nbogus = 1\n')
    r = run_cli(["dirl.train", "--config", str(cfg), "--run.out", str(tmp_path)])
    assert r.returncode != 0 and "rl.bogus" in r.stderr
    old = tmp_path / "old_run"
    old.mkdir()
    (old / "config.json").write_text('{"algo": "dirl", "steps": 100}')
    r = run_cli(["dirl.train", "--resume", str(old)])
    assert r.returncode != 0 and "earlier dirl" in r.stderr and "cannot be resumed" in r.stderr


def test_resume_after_sigkill_restores_the_checkpointed_state_and_continues(tmp_path):
    args = ["dirl.train", "--quick", "--run.algo", "ddpg-features", "--rl.steps", "3000", "--run.checkpoint-every-s",
            "1", "--run.out", str(tmp_path), "--run.no-progress", "--run.no-threaded", "--eval.every", "1000"]
    p = subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline, latest = time.time() + 300, None
    while time.time() < deadline and p.poll() is None:
        runs = list(tmp_path.iterdir())
        if runs and (runs[0] / "rl" / "previous.pt").is_file():
            latest = runs[0] / "rl" / "latest.pt"
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGKILL)
    p.wait()
    assert latest is not None, p.communicate()[1][-3000:]
    run = latest.parent.parent
    from dirl.learn.config import saved_config
    from dirl.learn.rl.loop import make_state
    from dirl.learn.split import load_il_checkpoint
    from dirl.learn.storage import load_generation

    ck, replay = load_generation(run / "rl", print)
    assert 0 < ck["env_steps"] < 3000 and ck["updates"] > 0
    cfg = saved_config(run)
    il_net, _ = load_il_checkpoint(run / "il" / "il.pt")
    st = make_state(cfg, il_net, {**ck, "ring": dirl.ReplayRing.load(str(replay))})
    # Weights and optimiser state are the checkpoint's, the ring holds what was saved, the
    # counters and the noise's random stream continue from it.
    saved = ck["learner"]
    assert all(torch.equal(v, saved["module"][k]) for k, v in st.learner.agent.state_dict().items())
    opt = st.learner.agent.critic_opt.state_dict()["state"]
    assert opt and all(torch.equal(opt[i]["exp_avg"], saved["critic_opt"]["state"][i]["exp_avg"]) for i in opt)
    assert st.updates == ck["updates"] and st.collector.steps == ck["env_steps"]
    assert st.collector.episodes == ck["episodes"] and st.tests == ck["tests"]
    assert st.collector.noise.rng.bit_generator.state == ck["noise_rng"]
    rebuilt = tmp_path / "rebuilt.bin"
    st.ring.save(str(rebuilt))
    assert rebuilt.read_bytes() == replay.read_bytes()
    r = run_cli(["dirl.train", "--resume", str(run), "--run.no-progress"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert f"resuming at {ck['env_steps']} env steps" in r.stdout
    rl = _summary(run)["rl"]
    assert rl["env_steps"] >= 3000 and rl["updates"] > ck["updates"]
    assert rl["tests"][: len(ck["tests"])] == json.loads(json.dumps(ck["tests"]))


def test_ctrl_c_writes_a_checkpoint_and_exits_cleanly(tmp_path):
    args = ["dirl.train", "--quick", "--run.algo", "ddpg-features", "--rl.steps", "100000", "--run.out", str(tmp_path),
            "--run.no-progress"]
    p = subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline, runs = time.time() + 300, []
    while time.time() < deadline and p.poll() is None:
        runs = list(tmp_path.iterdir())
        if runs and (runs[0] / "il" / "il.pt").is_file():
            time.sleep(4)  # well into the RL stage
            break
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-3000:]
    assert "Traceback" not in err and "--resume" in out
    assert (runs[0] / "rl" / "latest.pt").is_file()


def test_experiments_paper_quick_writes_every_plot_and_table(tmp_path, shared_track):
    g1 = shared_track("g-track-1")
    r = run_cli(["dirl.experiments", "paper", "--quick", "--out", str(tmp_path), "--no-progress",
                 "--tracks", f"{g1},dirl-technical,dirl-spirals"], timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    for claim in ("30-60 %", "half the training episodes", "completes every map", "smoother"):
        assert claim in md
    assert md.count("the eq7 plan with IL's steering: ") == 3 and md.count("from random starts: ") == 3
    for png in ("learning_curves_g-track-1.png", "learning_curves_dirl-technical.png", "il_vs_dirl_return_300.png",
                "trajectories_il_vs_dirl.png", "speed_map_dirl.png"):
        assert (tmp_path / png).is_file(), png
    rows = json.loads((tmp_path / "experiment.json").read_text())["rows"]
    algos = {(r["track"], r["algorithm"]) for r in rows}
    for t in ("g-track-1", "dirl-technical", "dirl-spirals"):
        for a in ("il", "ddpg", "amddpg", "dirl"):
            assert (t, a) in algos
    assert ("g-track-1", "dirl-eq6") in algos and ("g-track-1", "dirl (best test)") in algos
    # Every row was driven: a test drive with a return and a distance.
    assert all(np.isfinite(r["return (300 steps)"]) and r["test steps"] >= 1 for r in rows)


def test_experiments_dirl_config_splits_its_settings_and_refuses_what_the_experiment_sets(tmp_path):
    from dirl.learn.experiments import read_dirl_config

    shared, dirl_only = read_dirl_config(str(CONFIGS / "dirl-speed.toml"))
    assert shared == {"il": {"affordances": 1.0}, "rl": {"action_repeat": 4}}
    assert dirl_only["rl"]["critic_sensors"] and "action_repeat" not in dirl_only["rl"] and "run" not in dirl_only
    for text, match in (('[run]\nalgo = "amddpg"\n', "sets run.algo"), ('[run]\nreward = "eq6"\n', "set by the experiment"),
                        ("[rl]\nno_such_option = 1\n", "unknown option"), ("[rl]\naction_repeat = 0\n", "rl.action_repeat")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(SystemExit, match=match):
            read_dirl_config(str(bad))


def test_experiments_paper_quick_with_a_dirl_config(tmp_path):
    r = run_cli(["dirl.experiments", "paper", "--quick", "--out", str(tmp_path), "--no-progress",
                 "--tracks", "dirl-speedway", "--algos", "dirl", "--dirl-config", str(CONFIGS / "dirl-speed.toml")],
                timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    assert "DIRL settings from" in md and "held for 4 control steps" in md
    from dirl.learn.config import load_file

    configs = {}
    for run in (tmp_path / "runs").iterdir():
        c = load_file(run / "config.toml")
        configs[(c.run.algo, c.run.reward)] = c
    assert set(configs) == {("dagger", "eq7"), ("dirl", "eq7"), ("dirl", "eq6"), ("dirl", "eq6-limit50")}
    assert all(c.rl.action_repeat == 4 and c.il.affordances == 1.0 for c in configs.values())
    assert not configs[("dagger", "eq7")].rl.critic_sensors and configs[("dirl", "eq6")].rl.critic_sensors
