"""Batches whose cars drive different tracks (`tracks=[...]`): one physics step and one render
batch for all, each car as in a batch of its own track, cars moved between tracks by reset."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import dirl

TRACKS = list(dirl.BUILTIN_TRACKS)


def drive(env, steps=40):
    """Expert driving with a per-car steering offset; every observation, car by car."""
    out = []
    for t in range(steps):
        a = env.expert_actions()
        a[:, 0] += 0.2 * np.sin(0.3 * t + np.arange(len(a)))
        obs, rew, term, trunc, info = env.step(a.astype(np.float32))
        out.append((obs["sensors"].copy(), obs.get("image"), rew.copy()))
    return out


def test_cars_are_assigned_round_robin_or_by_list():
    env = dirl.VecEnv(tracks=TRACKS, num_envs=7, image=False)
    assert [t.name for t in env.tracks] == [dirl.load_track(t).name for t in TRACKS]
    assert env.track_of.tolist() == [0, 1, 2, 0, 1, 2, 0]
    _, info = env.reset(seed=0)
    assert info["track"].tolist() == [0, 1, 2, 0, 1, 2, 0]
    env = dirl.VecEnv(tracks=TRACKS, num_envs=3, track_of=[2, 2, 0], image=False)
    assert env.track_of.tolist() == [2, 2, 0]
    assert "tracks=" in repr(env)


def test_each_car_sees_and_drives_as_in_a_batch_of_its_own_track():
    n = 6
    multi = dirl.VecEnv(tracks=TRACKS, num_envs=n, seed=3, random_start=True, threads=2)
    multi.reset(seed=3)
    got = drive(multi)
    for k, name in enumerate(TRACKS):
        single = dirl.VecEnv(name, num_envs=n, seed=3, random_start=True, threads=1)
        single.reset(seed=3)
        want = drive(single)
        for i in range(k, n, len(TRACKS)):
            for (s1, img1, r1), (s2, img2, r2) in zip(got, want, strict=True):
                np.testing.assert_array_equal(s1[i], s2[i])
                np.testing.assert_array_equal(r1[i], r2[i])
                np.testing.assert_array_equal(img1[i], img2[i])
    # the tracks do look different
    assert np.abs(got[0][1][0].astype(int) - got[0][1][1].astype(int)).mean() > 5


def test_reset_moves_cars_to_other_tracks():
    env = dirl.make_vec(tracks=TRACKS, num_envs=3, seed=0)
    obs, info = env.reset(seed=1, options={"track_of": [2, 0, 0]})
    assert info["track"].tolist() == [2, 0, 0] and info["_track"].all()
    ref = dirl.VecEnv(TRACKS[2], num_envs=3, seed=1)
    ref_obs, _ = ref.reset(seed=1)
    np.testing.assert_array_equal(obs["image"][0], ref_obs["image"][0])
    np.testing.assert_array_equal(obs["sensors"][0], ref_obs["sensors"][0])
    with pytest.raises(ValueError, match="unknown reset options"):
        env.reset(options={"track": 1})


def test_gymnasium_make_vec_takes_tracks():
    env = gym.make_vec("dirl/Track-v0", num_envs=4, tracks=TRACKS[:2], image=False)
    assert env.spec.id == "dirl/Track-v0" and env.spec.kwargs["tracks"] == TRACKS[:2]
    obs, info = env.reset(seed=0)
    assert obs["sensors"].shape == (4, len(dirl.SENSOR_NAMES))
    assert info["track"].tolist() == [0, 1, 0, 1]
    longest = max(dirl.load_track(t).length for t in TRACKS[:2])
    high = env.single_observation_space["sensors"].high[dirl.SENSOR_NAMES.index("distFromStart")]
    assert high == np.float32(longest)


def test_bad_track_arguments_raise_clear_errors():
    with pytest.raises(TypeError, match="not both"):
        dirl.VecEnv(TRACKS[0], tracks=TRACKS, image=False)
    with pytest.raises(ValueError, match="at least one track"):
        dirl.VecEnv(tracks=[], image=False)
    with pytest.raises(ValueError, match="track_of must hold num_envs = 2"):
        dirl.VecEnv(tracks=TRACKS, num_envs=2, track_of=[0], image=False)
    with pytest.raises(ValueError, match="track_of: 3 is not a track index"):
        dirl.VecEnv(tracks=TRACKS, num_envs=1, track_of=[3], image=False)
    env = dirl.VecEnv(tracks=TRACKS, num_envs=2, image=False)
    with pytest.raises(ValueError, match="track_of must hold 2"):
        env.reset(track_of=[0])
    with pytest.raises(ValueError, match="assigned track 7"):
        env.reset(track_of=[0, 7])
    with pytest.raises(ValueError, match="not a track index"):
        env.reset(track_of=[0, -1])
    with pytest.raises(dirl.TrackError):
        dirl.VecEnv(tracks=["dirl-speedway", "no-such-track"], image=False)
