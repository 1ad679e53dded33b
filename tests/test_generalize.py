"""Training on several tracks at once (`run.tracks`), choices on other tracks
(`eval.selection_tracks`), and `dirl.experiments generalize --quick` (needs torcs-data: it
skips outside CI without it, and fails under CI=true)."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import in_ci

import dirl
from dirl.learn.config import TrainConfig, from_dict, track_args
from dirl.learn.evaluate import training_test

ENV = {**os.environ, "DIRL_RENDER_BACKEND": os.environ.get("DIRL_RENDER_BACKEND", "vulkan")}
NAMES = list(dirl.SENSOR_NAMES)
I_ANGLE, I_POS = NAMES.index("angle"), NAMES.index("trackPos")


def hold_axis(obs, env=None):
    s = obs["sensors"]
    return np.stack([np.clip(2 * s[:, I_ANGLE] - 0.3 * s[:, I_POS], -1, 1), np.full(len(s), 0.6),
                     np.zeros(len(s))], axis=1).astype(np.float32)


def torcs_data_or_skip():
    if not any(t not in dirl.BUILTIN_TRACKS for t in dirl.list_tracks()):
        msg = "torcs-data is not installed (DIRL_TORCS_DATA=1 bash scripts/setup.sh)"
        if in_ci():
            pytest.fail(msg + " (CI must not skip)")
        pytest.skip(msg)


def test_the_training_selection_and_test_tracks_of_a_config():
    one = TrainConfig()
    assert one.train_tracks == ("dirl-speedway",) == one.selection_tracks == one.test_tracks
    cfg = from_dict(TrainConfig, {"run": {"track": "dirl-speedway", "tracks": ["dirl-technical"]},
                                  "eval": {"tracks": ["dirl-spirals", "dirl-technical"]}})
    assert cfg.train_tracks == ("dirl-speedway", "dirl-technical") == cfg.selection_tracks
    assert cfg.test_tracks == ("dirl-speedway", "dirl-technical", "dirl-spirals")  # each once
    chosen = from_dict(TrainConfig, {"run": {"tracks": ["dirl-technical"]}, "eval": {"selection_tracks": ["dirl-spirals"]}})
    assert chosen.selection_tracks == ("dirl-spirals",)
    assert track_args("dirl-spirals") == {"track": "dirl-spirals"} == track_args(["dirl-spirals"])
    assert track_args(cfg.train_tracks) == {"tracks": ["dirl-speedway", "dirl-technical"]}


@pytest.mark.parametrize("bad, words", [
    ({"run": {"tracks": ["dirl-speedway"]}}, "run.tracks"),
    ({"run": {"tracks": ["dirl-technical", "dirl-spirals"]}, "il": {"num_envs": 2}}, "il.num_envs"),
    ({"run": {"tracks": ["dirl-technical", "dirl-spirals"]}, "rl": {"num_envs": 2}}, "rl.num_envs"),
])
def test_a_multi_track_config_needs_distinct_tracks_and_a_car_for_each(bad, words):
    with pytest.raises(ValueError, match=words):
        from_dict(TrainConfig, bad)


def test_the_rl_collector_drives_every_training_track():
    import torch

    from dirl.learn.nets import ILNet
    from dirl.learn.rl.loop import make_state

    cfg = from_dict(TrainConfig, {"run": {"tracks": ["dirl-technical", "dirl-spirals"]},
                                  "rl": {"num_envs": 6, "buffer_size": 64, "batch_size": 8}})
    torch.manual_seed(0)
    col = make_state(cfg, ILNet()).collector
    assert [t.name for t in col.env.tracks] == ["dirl-speedway", "dirl-technical", "dirl-spirals"]
    assert col.env.track_of.tolist() == [0, 1, 2, 0, 1, 2]
    col.step()
    assert col.steps == 6


def test_the_selection_test_over_several_tracks_sums_failures_and_averages_returns():
    kw = dict(starts=3, seconds=4.0, line_seconds=6.0)
    each = [training_test(hold_axis, t, **kw) for t in ("dirl-technical", "dirl-spirals")]
    both = training_test(hold_axis, ["dirl-technical", "dirl-spirals"], **kw)
    assert both["selection_failures"] == sum(e["selection_failures"] for e in each)
    assert both["selection_return"] == pytest.approx(np.mean([e["selection_return"] for e in each]))
    assert both["return_300"] == each[0]["return_300"]  # the first track's start-line row
    assert both["line_laps"] == sum(e["line_laps"] for e in each)


def test_dagger_labels_every_training_track(tmp_path):
    from dirl.learn.dagger import run_dagger
    from dirl.learn.storage import load_dataset

    cfg = from_dict(TrainConfig, {"run": {"algo": "il", "tracks": ["dirl-spirals"], "progress": False},
                                  "il": {"num_envs": 2, "labels": 64, "epochs": 1, "max_updates": 2},
                                  "eval": {"dagger_starts": 1, "seconds": 1.0, "lap_seconds": 1.0}})
    res = run_dagger(cfg, tmp_path, rounds=0)
    assert len(res["actions"]) == 64
    _, meta = load_dataset(tmp_path / "dataset.npz")
    assert meta["tracks"] == ["dirl-speedway", "dirl-spirals"]
    # the two cars drive different roads: their images differ from the first step on
    assert not np.array_equal(res["images"][0], res["images"][1])


def test_the_track_sets_of_generalize_are_disjoint_and_cover_torcs_data():
    torcs_data_or_skip()
    from dirl.learn.generalize import TRAIN_TRACKS, VALID_TRACKS, test_tracks

    test = test_tracks()
    assert not set(test) & set(TRAIN_TRACKS) and not set(test) & set(VALID_TRACKS)
    assert not set(TRAIN_TRACKS) & set(VALID_TRACKS)
    installed = [t for t in dirl.list_tracks() if t not in dirl.BUILTIN_TRACKS]
    assert set(installed) == (set(TRAIN_TRACKS) | set(VALID_TRACKS) | set(test)) - set(dirl.BUILTIN_TRACKS)
    if in_ci():
        assert len(test) == 38 - 9 - 4  # torcs-data's 38, less 9 training and 4 validation tracks


def test_generalize_quick_writes_its_report_and_reuses_finished_runs(tmp_path):
    torcs_data_or_skip()
    out = tmp_path / "gen"
    cmd = [sys.executable, "-m", "dirl.experiments", "generalize", "--quick", "--no-progress", "--seeds", "2",
           "--out", str(out)]
    r = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    md = (out / "generalize.md").read_text()
    report = json.loads((out / "generalize.json").read_text())
    sets = report["sets"]
    assert [len(sets[k]) for k in ("training", "validation", "test")] == [2, 1, 1]
    tracks = [t for k in ("training", "validation", "test") for t in sets[k]]
    assert report["seeds"] == [0, 1]
    for label in ("IL, multi-track", "DIRL, multi-track"):
        assert label in md
        for seed in (0, 1):
            assert sorted(r["track"] for r in report["rows"] if r["label"] == label and r["seed"] == seed) == sorted(tracks)
        assert sorted(r["track"] for r in report["pooled"] if r["label"] == label) == sorted(tracks)
    baseline = "IL, g-track-1 only"  # evaluated on g-track-1 (not in the quick sets), validation and test tracks
    assert baseline in md and "60 s more, at most 12 s)" in md  # the lap drives' limit, --quick's
    assert sorted(r["track"] for r in report["pooled"] if r["label"] == baseline) == sorted(sets["validation"] + sets["test"])
    assert (out / "test_tracks_map.png").stat().st_size > 10_000
    # Over the seeds: DIRL's paired difference to the IL of its own seed, each start's averaged.
    for p in (p for p in report["pooled"] if p["label"] == "DIRL, multi-track"):
        il = {r["seed"]: r["test_returns"] for r in report["rows"] if r["track"] == p["track"] and r["label"] == "IL, multi-track"}
        dirl_ = {r["seed"]: r["test_returns"] for r in report["rows"] if r["track"] == p["track"] and r["label"] == "DIRL, multi-track"}
        assert p["paired"]["per_seed"] == pytest.approx([np.mean(np.subtract(dirl_[s], il[s])) for s in (0, 1)])
        assert p["paired"]["mean"] == pytest.approx(np.mean(p["paired"]["per_seed"]))
        fails = sum(r["test_failures"] for r in report["rows"] if r["track"] == p["track"] and r["label"] == p["label"])
        assert p["failures"] == f"{fails}/{2 * report['rows'][0]['test_starts']}"
    # By set: every test start of the set's tracks, each start's difference averaged over the seeds.
    test_diffs = [np.mean([np.subtract(r["test_returns"], q["test_returns"]) for r in report["rows"]
                           for q in report["rows"] if r["set"] == "test" and r["label"] == "DIRL, multi-track"
                           and q["label"] == "IL, multi-track" and q["track"] == r["track"] and q["seed"] == r["seed"] == s])
                  for s in (0, 1)]
    assert report["by_set"][0]["test"].startswith(f"{np.mean(test_diffs):+,.0f} [")
    multi = json.loads((out / "runs" / "multi-track-s0" / "summary.json").read_text())
    assert multi["config"]["run"]["tracks"] == sets["training"][1:]
    assert multi["config"]["eval"]["selection_tracks"] == sets["validation"]
    # IL at its labels' 20 ms only (eval.il_at_k false), DIRL at the run's action repeat.
    assert {(r["policy"], r["action_repeat"]) for r in multi["evaluation"]} == {("il", 1), ("dirl", 2)}
    assert "il@k" not in (out / "runs" / "multi-track-s0" / "report.md").read_text()
    assert json.loads((out / "runs" / "multi-track-s1" / "summary.json").read_text())["config"]["run"]["seed"] == 1
    single = json.loads((out / "runs" / "single-track-s0" / "summary.json").read_text())
    assert single["config"]["run"]["track"] == "g-track-1" and single["config"]["run"]["tracks"] == []
    assert {r["policy"] for r in single["evaluation"]} == {"il"}  # at its labels' 20 ms only: no RL stage
    again = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.count("[generalize] reusing") == 4
    rows = json.loads((out / "generalize.json").read_text())["rows"]
    assert json.dumps(rows) == json.dumps(report["rows"])  # the same figures (NaN included), not retrained


def test_il_visual_randomization_changes_the_collected_images_deterministically():
    from dirl.learn.data import collect_env

    def first_images(strength, seed=0):
        env = collect_env(["dirl-speedway", "dirl-technical"], 2, seed, "eq7", 0.0, 0.7, (32, 32), strength)
        return env.observe()[0]["image"].copy(), env.observe()[0]["sensors"].copy()

    plain, s_plain = first_images(0.0)
    looks, s_looks = first_images(1.0)
    assert np.array_equal(s_plain, s_looks)  # the same states: only the look differs
    assert not np.array_equal(plain, looks)
    assert np.array_equal(looks[0], first_images(1.0)[0][0])  # the same seed, the same looks
    with pytest.raises(ValueError, match="il.visual_randomization"):
        from_dict(TrainConfig, {"il": {"visual_randomization": 1.5}})
