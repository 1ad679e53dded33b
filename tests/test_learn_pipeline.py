"""The learning pipeline on tiny budgets, through its real paths: every algorithm's update,
the collector's transitions, the rollout's stop rules and figures, `dirl.train --quick` and
its run folder, resume after SIGKILL (state equal to the checkpoint), Ctrl-C, and
`dirl.experiments paper --quick`."""
from __future__ import annotations

import copy
import dataclasses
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
from dirl.learn.evaluate import ZONE_NAMES, Starts, from_starts, rollout, start_line_drive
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
    """Two cars' collector; one-step transitions unless `n_step` is given (one stored a step)."""
    from dirl.learn.rl.collector import Collector
    from dirl.learn.rl.loop import ring_capacity

    cfg = from_dict(TrainConfig, {"run": {"image_size": [32, 32]}, "rl": {"num_envs": 2, "n_step": 1} | rl})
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


def test_starts_are_the_start_line_seeded_points_and_fixed_fractions_of_the_lap():
    length = dirl.load_track("dirl-speedway").length
    st = Starts(True, 3, 5, (0.25, 0.5))
    pos = st.positions(length)
    assert st.n == 6 and pos[0] == 0.0 and pos[4:].tolist() == [0.25 * length, 0.5 * length]
    np.testing.assert_array_equal(pos, Starts(True, 3, 5, (0.25, 0.5)).positions(length))
    assert not np.allclose(pos[1:4], Starts(True, 3, 6).positions(length)[1:4]) and (0 <= pos[1:4]).all()
    assert (pos[1:4] < length).all()
    assert Starts(False, 2, 1, copies=3).positions(length).tolist() == Starts.random(2, 1).positions(length).tolist() * 3
    for bad in (dict(count=2), dict(points=(1.0,)), dict(start_line=False)):
        with pytest.raises(ValueError):
            Starts(**bad)


def test_a_rollout_from_the_start_line_is_the_envs_own_start_line_drive():
    """rollout places its cars (`VecEnv.place`); at distance 0 that is the reset's start line."""
    env = dirl.VecEnv("dirl-speedway", num_envs=1, seed=0, image=False)
    obs, _ = env.reset(seed=0)
    total = 0.0
    for _ in range(150):
        obs, r, *_ = env.step(hold_axis(obs, env))
        total += float(r[0])
    d = rollout("dirl-speedway", hold_axis, Starts.line(), steps=150, laps=None, horizons=(150,), image=False)
    assert d.returns[150][0] == pytest.approx(total, rel=1e-9) and d.distance_m[0] > 20


def test_each_car_of_a_rollout_stops_at_its_own_step_cap():
    d = rollout("dirl-speedway", hold_axis, Starts(True, 2, 0), steps=np.array([30, 10, 20]), laps=None,
                horizons=(30,), image=False)
    assert d.steps.tolist() == [30, 10, 20] and not d.failed.any()
    twice = rollout("dirl-speedway", hold_axis, Starts(True, 2, 0), steps=np.array([30, 10, 20]), laps=None,
                    horizons=(30, 30), image=False)
    np.testing.assert_array_equal(twice.returns[30], d.returns[30])  # a horizon named twice counts once
    assert [len(t) for t in d.trajectories] == [30, 10, 20]
    with pytest.raises(ValueError, match="steps"):
        rollout("dirl-speedway", hold_axis, Starts.line(), steps=0)


def test_a_per_car_policy_sees_only_the_cars_still_driving_and_drives_the_same():
    """rollout gives a `per_car` policy the observations of the cars still driving only (the
    stopped ones get a zero action); the drives are those of the same policy given every car."""
    from dirl.learn.evaluate import per_car

    seen = []

    def marked(obs, env=None):
        seen.append(len(obs["sensors"]))
        return hold_axis(obs, env)

    kw = dict(steps=np.array([30, 10, 20]), laps=None, horizons=(30,), image=False)
    every = rollout("dirl-speedway", hold_axis, Starts(True, 2, 0), **kw)
    rows = rollout("dirl-speedway", per_car(marked), Starts(True, 2, 0), **kw)
    assert seen == [3] * 10 + [2] * 10 + [1] * 10
    for f in ("distance_m", "steps", "total_return", "zone_returns", "lap_time_s"):
        np.testing.assert_array_equal(getattr(rows, f), getattr(every, f), err_msg=f)
    for a, b in zip(rows.trajectories, every.trajectories, strict=True):
        np.testing.assert_array_equal(a, b)
    assert rows.failure == every.failure


def test_the_protocol_drives_the_test_starts_and_laps_from_the_line_and_the_points():
    """The expert laps dirl-speedway from the start line and from every lap point and never
    fails from the test starts; a policy that steers left fails from all of them; the paired
    difference and the headroom are computed on the same starts."""
    from dirl.learn.evaluate import compare, evaluate_policy, headroom_captured
    from dirl.learn.yardstick import expert

    kw = dict(starts=6, seconds=8.0, image=False)
    good = evaluate_policy(expert, "dirl-speedway", "expert", **kw)
    bad = evaluate_policy(hard_left, "dirl-speedway", "left", **kw)
    half = evaluate_policy(lambda o, e: hold_axis(o, e, 0.5), "dirl-speedway", "half", **kw)
    g, b = good.summary(), bad.summary()
    assert good.horizon == 400 and g["test_starts"] == 6 and g["test_failures"] == 0
    assert g["start_line_lap"] and g["lap_points_lapped"] == 4 and g["lap_time_s"] > 10
    assert b["test_failures"] == 6 and not b["start_line_lap"] and b["lap_points_lapped"] == 0
    assert np.isfinite(b["distance_before_failure_m"]) and b["distance_before_failure_m"] < 100
    np.testing.assert_array_equal(good.test.start_m, bad.test.start_m)
    rows = {r["policy"]: r for r in compare({"left": bad, "half": half, "expert": good}, "left", "expert")}
    assert "vs" not in rows["left"] and rows["expert"]["paired_mean"] == pytest.approx(g["test_return"] - b["test_return"])
    assert rows["half"]["headroom_captured"] == pytest.approx(
        (rows["half"]["test_return"] - b["test_return"]) / (g["test_return"] - b["test_return"]))
    for summary in (g, b):  # the zones' parts of the return add up to it, a failure's penalty included
        assert sum(summary[f"test_return_{z}"] for z in ZONE_NAMES) == pytest.approx(summary["test_return"])
    assert b["test_return"] < 0 < g["test_return_straight"]  # the left turn's failures cost more than it earned
    assert headroom_captured(5.0, 3.0, 3.0) != headroom_captured(5.0, 3.0, 3.0)  # NaN: no gap to capture
    assert headroom_captured(4.0, 2.0, 6.0) == 0.5


def test_the_lap_drives_limit_is_simulated_time_at_every_control_rate():
    """Cut at 10 s, the expert's lap drives stop after 500 actions at k = 1 and 125 at k = 4,
    having driven about as far, without a lap, and so does the start line of a training test;
    the 24 s drives from the test starts likewise. Uncut, a lap drive may last one second per
    8 m of the track and 60 s more."""
    from dirl.learn.evaluate import evaluate_policy, lap_actions, training_test
    from dirl.learn.yardstick import expert

    one, four = (evaluate_policy(expert, "dirl-speedway", action_repeat=k, starts=2, image=False, lap_seconds=10.0)
                 for k in (1, 4))
    assert one.laps.steps.tolist() == [500] * 5 and four.laps.steps.tolist() == [125] * 5
    assert not one.laps.laps.any() and not four.laps.laps.any()
    np.testing.assert_allclose(four.laps.distance_m, one.laps.distance_m, rtol=0.1)
    assert one.horizon == 4 * four.horizon == 1200
    assert [training_test(expert, "dirl-speedway", action_repeat=k, starts=0, line_seconds=10.0)["steps"]
            for k in (1, 4)] == [500, 125]
    track = dirl.load_track("dirl-speedway")
    assert lap_actions(track, 1e9, 2) == round((track.length / 8 + 60) / 0.04)


def test_an_evaluation_kept_in_the_run_folder_is_reused_only_for_the_same_weights_and_settings(tmp_path, monkeypatch):
    """evaluate_stage keeps each evaluation of a policy with a checkpoint file: saved and loaded
    back it is the same evaluation, array for array; evaluated again nothing is driven and the
    rows are the same; new weights or another setting drive again; a damaged file is driven again."""
    import dirl.learn.evaluate as evaluate
    from dirl.learn.config import QUICK, merge
    from dirl.learn.pipeline import evaluate_stage
    from dirl.learn.progress import Bar
    from dirl.learn.storage import save_checked
    from dirl.learn.yardstick import expert

    ev = evaluate.evaluate_policy(expert, "dirl-speedway", "expert", starts=3, seconds=2.0, image=False, lap_seconds=5.0)
    evaluate.save_evaluation(tmp_path / "one.npz", ev, "k")
    back = evaluate.load_evaluation(tmp_path / "one.npz", "k")
    same = lambda a, b: json.dumps(a, default=float) == json.dumps(b, default=float)  # noqa: E731 (NaN == NaN)
    assert same(back.summary(), ev.summary()) and evaluate.load_evaluation(tmp_path / "one.npz", "other") is None
    for part in ("test", "laps"):
        a, b = getattr(ev, part), getattr(back, part)
        assert a.failure == b.failure and a.returns.keys() == b.returns.keys()
        assert len(a.trajectories) == len(b.trajectories) == (3 if part == "test" else 0)
        for x, y in zip(a.trajectories, b.trajectories, strict=True):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.zone_returns, b.zone_returns)

    weights = tmp_path / "policy.pt"
    save_checked(weights, b"first weights")
    cfg = from_dict(TrainConfig, merge(QUICK, {"eval": {"reference": False, "starts": 2, "seconds": 2.0,
                                                        "lap_seconds": 5.0}}))
    policies, cache, bar = {"expert": (expert, 1), "left": (hard_left, 1)}, tmp_path / "eval", Bar(False)
    first = evaluate_stage(cfg, policies, bar, cache, {"expert": weights})
    assert sorted(p.name for p in cache.glob("*.npz")) == [f"{t}__expert.npz" for t in cfg.test_tracks]
    driven = []
    real = evaluate.evaluate_policy
    monkeypatch.setattr(evaluate, "evaluate_policy", lambda act, t, name, **kw: driven.append(name) or real(act, t, name, **kw))
    again = evaluate_stage(cfg, policies, bar, cache, {"expert": weights})
    assert driven == ["left"] * len(cfg.test_tracks)  # the policy without a file is driven again
    assert same([r for t in first for r in first[t]["rows"]], [r for t in again for r in again[t]["rows"]])
    # With worker processes too, a kept evaluation is read, not given to a worker.
    driven.clear()
    two = evaluate_stage(dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, workers=2)), policies, bar, cache,
                         {"expert": weights})
    assert driven == ["left"] * len(cfg.test_tracks)
    assert same([r for t in first for r in first[t]["rows"]], [r for t in two for r in two[t]["rows"]])
    save_checked(weights, b"new weights")
    driven.clear()
    evaluate_stage(cfg, {"expert": (expert, 1)}, bar, cache, {"expert": weights})
    assert driven == ["expert"] * len(cfg.test_tracks)
    longer = dataclasses.replace(cfg, eval=dataclasses.replace(cfg.eval, seconds=3.0))
    driven.clear()
    evaluate_stage(longer, {"expert": (expert, 1)}, bar, cache, {"expert": weights})
    assert driven == ["expert"] * len(cfg.test_tracks)
    damaged = cache / f"{cfg.test_tracks[0]}__expert.npz"
    damaged.write_bytes(damaged.read_bytes()[:-10])
    driven.clear()
    evaluate_stage(longer, {"expert": (expert, 1)}, bar, cache, {"expert": weights})
    assert driven == ["expert"]


def test_the_reference_search_ranks_its_family_on_the_selection_starts():
    from dirl.learn.yardstick import candidates, search_reference

    best, rows = search_reference("dirl-speedway", "eq7", starts=3, seconds=6.0)
    assert len(rows) == len(candidates()) == 18
    top = max(rows, key=lambda r: (-r["selection_failures"], r["selection_return"]))
    assert best == {k: top[k] for k in ("expert_speed", "curve_speed", "decel")}
    assert len({r["selection_return"] for r in rows}) > 9  # the drivers differ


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
    from dirl.learn.yardstick import eq7_driver_actions, expert, plan_with_steering, target_speed

    assert target_speed(5.0) == 50.0 and target_speed(50.0) == pytest.approx(3.6 * np.sqrt((50 / 3.6) ** 2 + 640))
    d = rollout("dirl-speedway", plan_with_steering(), Starts.random(2, 0), steps=2000, laps=None, horizons=(2000,),
                image=False)
    traj = np.concatenate(d.trajectories)
    v, d1 = traj[:, 2], traj[:, 4]
    assert not d.failed.any() and abs(v[d1 <= 10].mean() - 50.0) < 8.0 and v[d1 > 50].mean() > 90.0
    fast = rollout("dirl-speedway", expert, Starts.random(2, 0), steps=2000, laps=None, horizons=(2000,), image=False)
    for i in range(2):  # eq7 pays the plan in the curves what it charges the expert's faster curves
        plan, by_expert = d.row(i), fast.row(i)
        assert sum(plan[f"return_{z}"] for z in ZONE_NAMES) == pytest.approx(plan["return"])
        assert plan["speed_error_curves_kmh"] < 8.0 < by_expert["speed_error_curves_kmh"]
        assert plan["return_curve"] > by_expert["return_curve"]
    assert d.zone_returns[:, 0].sum() > 0  # car 0 drives 40 s of one long curve; car 1 reaches a straight
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=0, image=False)
    obs, _ = env.reset(seed=0)
    own = eq7_driver_actions(env, obs["sensors"])
    given = eq7_driver_actions(env, obs["sensors"], steering=np.array([0.25, -0.5], np.float32))
    assert given[:, 0].tolist() == [0.25, -0.5] and np.array_equal(given[:, 1:], own[:, 1:])


def _summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def test_train_quick_writes_a_complete_run_folder(tmp_path):
    r = run_cli(["dirl.train", "--quick", "--run.out", str(tmp_path), "--run.no-progress", "--eval.workers", "2"])
    assert r.returncode == 0, r.stderr[-3000:]
    # The policies with checkpoint files were evaluated in the worker processes (their figures,
    # checked below against drives in this process, are the same).
    for name in ("il", "il@k2", "dirl"):
        assert f"[eval] {name} on dirl-speedway: driven by a worker" in r.stdout, name
    (run,) = list(tmp_path.iterdir())
    for f in ("config.toml", "report.md", "summary.json", "learning_curve.png", "test_starts_map.png",
              "camera_dirl.gif", "test_trajectories.npz", "il/il.pt", "il/dataset.npz", "il/dagger.csv",
              "rl/latest.pt", "rl/best.pt", "rl/replay.bin", "rl/episodes.csv", "rl/tests.csv"):
        assert (run / f).is_file(), f
    summary = _summary(run)
    rows = {r["policy"]: r for r in summary["evaluation"]}
    # IL at its 20 ms and at the run's action repeat (2); the baseline is the better of the two.
    baseline = summary["baseline"]["dirl-speedway"]
    assert set(rows) == {"il", "il@k2", "dirl", "dirl-final", "reference"} and baseline in ("il", "il@k2")
    # `experiments pool` reads the run folder's figures back: DIRL against the run's IL baseline.
    from dirl.learn.pool import load_runs, pool

    (pooled,) = pool(load_runs([run])).values()
    assert pooled["paired"]["mean"] == pytest.approx(rows["dirl"]["paired_mean"])
    assert pooled["failures"] == rows["dirl"]["test_failures"] and pooled["il_failures"] == rows[baseline]["test_failures"]
    # The evaluations of the policies with a checkpoint file are kept for a resumed run.
    files = sorted(p.name for p in (run / "eval").glob("*.npz"))
    assert files == ["dirl-speedway__dirl.npz", "dirl-speedway__il.npz", "dirl-speedway__il@k2.npz"]
    assert summary["rl"]["env_steps"] >= 600 and summary["rl"]["updates"] > 0
    tests = summary["rl"]["tests"]
    assert [t["env_steps"] for t in tests][:1] == [0] and len(tests) >= 3
    # The split, end to end: before any update DIRL's policy is the IL policy, so its first test
    # drive is the IL policy's drive at k = 2 from the same line and selection starts, figure for figure.
    from dirl.learn.evaluate import evaluate_policy, net_policy, training_test
    from dirl.learn.split import load_il_checkpoint

    il_net, _ = load_il_checkpoint(run / "il" / "il.pt")
    again = training_test(net_policy(il_net), "dirl-speedway", action_repeat=2, starts=2, seconds=2.0, line_seconds=12.0)
    for k in ("distance_m", "return_300", "steps", "failure", "selection_return", "selection_failures"):
        assert tests[0][k] == again[k], k
    # The final evaluation: every policy from the same test starts; the figures are the drives'.
    ev = json.loads((run / "eval.json").read_text())
    il = ev["dirl-speedway|il"]
    assert len(il["test_returns"]) == 2 and np.mean(il["test_returns"]) == pytest.approx(il["test_return"])
    assert il["test_returns"] == evaluate_policy(net_policy(il_net), "dirl-speedway", starts=2, seconds=2.0).returns.tolist()
    # `experiments validate`: the same policies from the validation starts (another seed), each
    # drive kept in eval/ and reused; a run against itself differs by nothing.
    from dirl.learn import validate as V
    from dirl.learn.evaluate import VALIDATION_SEED

    (e,) = V.drive_run(run)
    il1 = evaluate_policy(net_policy(il_net), "dirl-speedway", starts=2, seconds=2.0, seed=VALIDATION_SEED).returns
    kept_il = run / "eval" / "validation__dirl-speedway__il.npz"
    assert kept_il.is_file() and il1.tolist() != il["test_returns"]
    assert e["il"]["returns"].tolist() == il1.tolist() if e["il_rate"] == 1 else e["il"]["returns"].mean() >= il1.mean()
    mtime = kept_il.stat().st_mtime_ns
    (v,) = V.validate(V.drive_run(run, il=False), V.drive_run(run, il=False)).values()
    assert kept_il.stat().st_mtime_ns == mtime and v["paired"]["mean"] == 0 and v["failures"][0] == v["failures"][1]
    (v,) = V.validate([e]).values()
    assert v["paired"]["mean"] == pytest.approx(np.mean(e["policy"]["returns"] - e["il"]["returns"]))
    # A checkpoint named in place of the run: latest.pt drives as the final actor, kept apart from best.pt's drives.
    (last,) = V.drive_run(run / "rl" / "latest.pt", il=False)
    assert (run / "eval" / "validation__dirl-speedway__dirl@latest.npz").is_file()
    assert last["best"]["env_steps"] == tests[-1]["env_steps"] and last["best"]["selection_return"] == tests[-1]["selection_return"]
    with pytest.raises(ValueError, match="not a checkpoint in a dirl.train run folder"):
        V.drive_run(run / "il" / "il.pt")
    # Every test drive's weights are kept (rl/tests/<test>.pt); the first is the IL actor's, so it drives as IL does at k = 2.
    assert sorted(int(p.stem) for p in (run / "rl" / "tests").glob("*.pt")) == list(range(len(tests)))
    (first,) = V.drive_run(run / "rl" / "tests" / "0.pt", il=False)
    assert first["best"]["selection_return"] == tests[0]["selection_return"]
    il_k2 = evaluate_policy(net_policy(il_net), "dirl-speedway", action_repeat=2, starts=2, seconds=2.0, seed=VALIDATION_SEED)
    assert first["policy"]["returns"].tolist() == il_k2.returns.tolist()
    from dirl.learn.experiments import main as experiments_main

    experiments_main(["validate", str(run), "--out", str(tmp_path / "validated")])
    assert "From the validation starts" in (tmp_path / "validated" / "validation.md").read_text()
    d, base = ev["dirl-speedway|dirl"], ev[f"dirl-speedway|{baseline}"]
    assert rows["dirl"]["paired_mean"] == pytest.approx(np.mean(np.subtract(d["test_returns"], base["test_returns"])))
    # The run's policy `dirl` is rl/best.pt (the test drive chosen on the selection starts), `dirl-final` latest.pt.
    from dirl.learn.config import saved_config
    from dirl.learn.evaluate import checkpoint_score
    from dirl.learn.pipeline import load_learner
    from dirl.learn.storage import load_checkpoint

    cfg = saved_config(run)
    for name, ck in (("dirl", "best.pt"), ("dirl-final", "latest.pt")):
        act = load_learner(cfg, il_net, run / "rl" / ck).policy()
        again = evaluate_policy(act, "dirl-speedway", action_repeat=2, starts=2, seconds=2.0).returns.tolist()
        assert again == ev[f"dirl-speedway|{name}"]["test_returns"], name
    kept = load_checkpoint(run / "rl" / "best.pt")["test"]
    assert max(tests, key=checkpoint_score)["selection_return"] == kept["selection_return"]
    assert "The run's policy `dirl` (rl/best.pt)" in (run / "report.md").read_text()
    assert sum(il[f"test_return_{z}"] for z in ZONE_NAMES) == pytest.approx(il["test_return"])
    assert "## Where the return is earned" in (run / "report.md").read_text()
    # dirl.view drives the run's policies: the IL policy from the start line as its test drive did
    # (to float rounding: the test drive inferred its start-line car beside the selection starts'
    # cars while they drove, and a convolution's last bits depend on the batch).
    from dirl import view

    view.main(["--run", str(run), "--policy", "il", "--out", str(tmp_path / "view" / "il.gif"), "--steps", "300"])
    view.main(["--run", str(run), "--policy", "dirl", "--out", str(tmp_path / "view" / "best.gif"), "--steps", "40"])
    assert (tmp_path / "view" / "il_map.png").is_file() and (tmp_path / "view" / "best_grid.png").is_file()
    _, path, _, row = view.record("dirl-speedway", 300, 5, (64, 64), act=net_policy(il_net), action_repeat=2)
    assert row["distance_m"] == pytest.approx(tests[0]["distance_m"], rel=1e-4) and len(path) == tests[0]["steps"]
    # The saved config rebuilds the run: the same tree, and a learner with latest.pt's weights.
    from dirl.learn.config import load_file, with_quick
    from dirl.learn.pipeline import load_run

    cfg = load_file(run / "config.toml")
    want = with_quick(TrainConfig())
    assert cfg.rl == want.rl and cfg.il == want.il and cfg.eval == dataclasses.replace(want.eval, workers=2)
    learner, _, _ = load_run(run)
    saved = load_checkpoint(run / "rl" / "latest.pt")["learner"]["module"]
    assert all(torch.equal(v, saved[k]) for k, v in learner.agent.state_dict().items())
    # A run folder written before the run's policy became best.pt names the option eval.best.
    old = tmp_path / "older"
    old.mkdir()
    text = (run / "config.toml").read_text()
    assert "final = true" in text
    (old / "config.toml").write_text(text.replace("final = true", "best = false"))
    assert saved_config(old).eval.final is False
    # One written before the lap drives' limit became seconds gives it in actions at the RL rate.
    assert "lap_seconds = 12.0" in text and cfg.rl.action_repeat == 2
    (old / "config.toml").write_text(text.replace("lap_seconds = 12.0", "steps = 6000"))
    assert saved_config(old).eval.lap_seconds == pytest.approx(240.0)


#: A config file over the defaults, as a user writes one: another control rate, one-step
#: targets, the critic without the true state.
PRESET = '[rl]\naction_repeat = 4\nn_step = 1\ncritic_sensors = false\n'


def _preset(tmp_path: Path) -> Path:
    path = tmp_path / "preset.toml"
    path.write_text(PRESET)
    return path


def test_train_quick_with_a_config_file_and_the_cli_over_it(tmp_path):
    r = run_cli(["dirl.train", "--quick", "--config", str(_preset(tmp_path)), "--run.out", str(tmp_path / "runs"),
                 "--run.no-progress", "--rl.steps", "400"])
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = list((tmp_path / "runs").iterdir())
    assert "Action repeat 4" in (run / "report.md").read_text()
    c = _summary(run)["config"]
    assert not c["rl"]["critic_sensors"] and c["rl"]["n_step"] == 1 and c["rl"]["steps"] == 400  # the CLI over the file
    # The defaults' IL stage learns the affordances beside the actions.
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
    # An option's old name is read only from a run folder's saved config, not from a user's file;
    # a run folder's config that does not parse is refused naming the file.
    from dirl.learn.config import load_file, saved_config

    cfg.write_text('[eval]\nbest = false\n')
    with pytest.raises(ValueError, match="eval.best"):
        load_file(cfg)
    broken = tmp_path / "broken_run"
    broken.mkdir()
    (broken / "config.toml").write_text("[eval\n")
    with pytest.raises(ValueError, match="config.toml"):
        saved_config(broken)


def test_resume_after_sigkill_restores_the_checkpointed_state_and_continues(tmp_path):
    args = ["dirl.train", "--quick", "--run.algo", "ddpg-features", "--rl.steps", "3000", "--run.checkpoint-every-s",
            "1", "--run.out", str(tmp_path), "--run.no-progress", "--run.no-threaded", "--eval.every", "1000"]
    from dirl.learn.storage import CorruptFileError, load_checkpoint

    p = subprocess.Popen([sys.executable, "-m", *args], env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline, latest = time.time() + 300, None
    # Killed once there are two generations and the newest was saved after learning began: from
    # then on every complete generation has updates, however slow the machine.
    while time.time() < deadline and p.poll() is None:
        runs = list(tmp_path.iterdir())
        if runs and (runs[0] / "rl" / "previous.pt").is_file():
            try:
                if load_checkpoint(runs[0] / "rl" / "latest.pt")["updates"] > 0:
                    latest = runs[0] / "rl" / "latest.pt"
                    break
            except (CorruptFileError, OSError):  # being replaced at this moment
                pass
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


def test_experiments_paper_quick_writes_every_claim_table_and_figure(tmp_path, shared_track):
    g1 = shared_track("g-track-1")
    r = run_cli(["dirl.experiments", "paper", "--quick", "--seeds", "1", "--out", str(tmp_path), "--no-progress",
                 "--tracks", f"{g1},dirl-technical,dirl-spirals"], timeout=1800)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    for claim in ("DIRL beats IL from the test starts", "fewer than half the training episodes",
                  "laps every track from the start line", "more carefully in curves"):
        assert claim in md
    for f in ("learning_curves_g-track-1.png", "learning_curves_dirl-technical.png", "test_starts_g-track-1.png",
              "camera_dirl.gif"):
        assert (tmp_path / f).is_file(), f
    rep = json.loads((tmp_path / "experiment.json").read_text())
    policies = {(r["track"], r["policy"]) for r in rep["rows"]}
    for t in ("g-track-1", "dirl-technical", "dirl-spirals"):
        for a in ("reference driver", "ddpg", "ddpg-features", "amddpg", "dirl", "dirl-no-anchor", "dirl (final actor)"):
            assert (t, a) in policies, (t, a)
        # IL at 20 ms and at the runs' k = 2, the better of the two the baseline
        assert {(t, "il (baseline)"), (t, "il@k2")} <= policies or {(t, "il"), (t, "il@k2 (baseline)")} <= policies, t
    assert ("g-track-1", "dirl-eq6") in policies
    assert all(np.isfinite(r["test return"]) for r in rep["rows"])
    # Equal settings: the RL runs differ only in the algorithm, the anchor of the ablation and the reward.
    from dirl.learn.config import load_file, to_dict

    cfgs = [load_file(run / "config.toml") for run in (tmp_path / "runs").iterdir()]
    rl = [c for c in cfgs if c.run.algo != "dagger"]
    assert len(rl) == 3 * 5 + 1
    norm = lambda c: {**to_dict(c.rl), "il_anchor": None}  # noqa: E731
    assert all(norm(c) == norm(rl[0]) for c in rl) and {c.rl.il_anchor for c in rl} == {0.0, TrainConfig().rl.il_anchor}
    assert {c.rl.noise for c in rl} == {TrainConfig().rl.noise}


def test_experiments_config_is_checked_and_refuses_what_the_experiment_sets(tmp_path):
    from dirl.learn.experiments import read_experiment_config

    shared = read_experiment_config(str(_preset(tmp_path)))
    assert shared["rl"] == {"action_repeat": 4, "n_step": 1, "critic_sensors": False}
    for text, match in (('[run]\nreward = "eq6"\n', "set by the experiment"), ("[rl]\nno_such_option = 1\n", "unknown option"),
                        ("[rl]\naction_repeat = 0\n", "rl.action_repeat")):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(SystemExit, match=match):
            read_experiment_config(str(bad))


def test_experiments_paper_quick_with_a_config_gives_it_to_every_run(tmp_path):
    r = run_cli(["dirl.experiments", "paper", "--quick", "--seeds", "1", "--out", str(tmp_path), "--no-progress",
                 "--tracks", "dirl-speedway", "--algos", "dirl,amddpg", "--config", str(_preset(tmp_path))],
                timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "experiment.md").read_text()
    assert "preset.toml" in md and "il@k4" in md
    from dirl.learn.config import load_file

    configs = {}
    for run in (tmp_path / "runs").iterdir():
        c = load_file(run / "config.toml")
        configs[(c.run.algo, c.run.reward)] = c
    assert set(configs) == {("dagger", "eq7"), ("dirl", "eq7"), ("dirl", "eq6"), ("amddpg", "eq7")}
    assert all(c.rl.action_repeat == 4 and c.rl.n_step == 1 and not c.rl.critic_sensors for c in configs.values())
    assert configs[("amddpg", "eq7")].rl.noise == configs[("dirl", "eq7")].rl.noise == 1.0


def test_experiments_il_quick_compares_dagger_and_bc_from_the_same_test_starts(tmp_path):
    r = run_cli(["dirl.experiments", "il", "--quick", "--seeds", "1", "--out", str(tmp_path), "--tracks", "dirl-speedway"],
                timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "il.md").read_text()
    assert "Paired, DAgger against BC" in md and "(track, seed) pairs" in md
    rows = json.loads((tmp_path / "il.json").read_text())["rows"]
    assert {r["method"] for r in rows} == {"dagger", "bc"} and all(np.isfinite(r["test return"]) for r in rows)
    # Each stage's evaluation is kept per start beside its il.pt, the figures of its row.
    from dirl.learn.storage import load_dataset

    for r in rows:
        arrays, meta = load_dataset(tmp_path / f"dirl-speedway__{r['method']}__0" / "evaluation.npz")
        assert meta["policy"] == r["method"] and json.loads(meta["key"])["track"] == "dirl-speedway"
        assert np.mean(arrays[f"test.returns.{meta['horizon']}"]) == pytest.approx(r["test return"])
