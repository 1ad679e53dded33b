"""Camera images through the Python API: shapes, content, determinism, options."""
import os
import subprocess
import sys

import numpy as np
import pytest

import dirl


@pytest.mark.parametrize("n", [1, 64])
def test_image_shapes_dtypes_and_content(n):
    env = dirl.VecEnv("dirl-speedway", num_envs=n, seed=0, random_start=True)
    obs, _ = env.reset(seed=0)
    img = obs["image"]
    assert img.shape == (n, 3, 64, 64) and img.dtype == np.uint8
    # Sky (blue-ish) at the top centre, road (grey) just above the speed bar at the bottom centre.
    top = img[:, :, 2, 32].astype(int)
    assert (top[:, 2] > top[:, 0]).all(), "sky is not blue"
    bottom = img[:, :, 58, 32].astype(int)
    assert (np.abs(bottom[:, 0] - bottom[:, 2]) < 20).all() and (bottom.mean(1) > 40).all(), "road is not grey"
    assert img.std() > 10


def test_images_change_when_the_car_moves_and_the_speed_bar_fills():
    env = dirl.VecEnv("dirl-technical", num_envs=1, seed=0)
    obs0, _ = env.reset(seed=0)
    for _ in range(100):
        obs, *_ = env.step(env.expert_actions())
    assert np.abs(obs["image"].astype(int) - obs0["image"]).mean() > 5
    bar0 = (obs0["image"][0, 0, 63] == 255).sum()
    bar = (obs["image"][0, 0, 63] == 255).sum()
    speed = obs["sensors"][0, env.sensor_names.index("speedX")]
    assert bar0 == 0 and bar == round(64 * min(1, speed / 300))


def test_same_seed_same_images_whatever_the_thread_count():
    def run(threads):
        env = dirl.VecEnv("dirl-spirals", num_envs=6, seed=3, threads=threads, random_start=True)
        env.reset(seed=3)
        out = []
        for _ in range(30):
            obs, *_ = env.step(env.expert_actions())
            out.append(obs["image"])
        return np.stack(out)

    np.testing.assert_array_equal(run(1), run(2))


def test_image_options_and_errors():
    env = dirl.VecEnv("dirl-speedway", num_envs=2, image_size=(48, 96), speed_bar=False)
    obs, _ = env.reset()
    assert obs["image"].shape == (2, 3, 48, 96) and env.image_size == (48, 96)
    assert env.render_adapter
    no_img = dirl.VecEnv("dirl-speedway", image=False)
    assert "image" not in no_img.reset()[0] and no_img.image_size is None
    with pytest.raises(ValueError, match="image_size"):
        dirl.VecEnv("dirl-speedway", image_size=(2, 2))
    with pytest.raises(RuntimeError, match="backend"):
        dirl.VecEnv("dirl-speedway", render_backend="metal")
    a = dirl.VecEnv("dirl-speedway", appearance_seed=1).reset()[0]["image"]
    b = dirl.VecEnv("dirl-speedway", appearance_seed=2).reset()[0]["image"]
    assert np.abs(a.astype(int) - b).mean() > 3


def test_view_tool_writes_gif_grid_and_map(tmp_path):
    from PIL import Image

    from dirl import view

    out = tmp_path / "lap.gif"
    view.main(["--track", "dirl-spirals", "--out", str(out), "--steps", "120", "--every", "10"])
    gif = Image.open(out)
    assert gif.n_frames == 12 and gif.size == (192, 192)
    assert (tmp_path / "lap_grid.png").is_file() and (tmp_path / "lap_map.png").is_file()


def test_view_tool_shows_a_track_file_with_randomisation_off_or_on(tmp_path, shared_track):
    """`python -m dirl.view` takes a track file and `--appearance-seed`: dirt-1's road is dirt
    brown in the fixed look, and the seed changes the colours."""
    from dirl import view

    path = str(shared_track("dirt-1"))
    fixed, *_ = view.record(path, steps=20, every=10, size=64)
    seeded, *_ = view.record(path, steps=20, every=10, size=64, appearance_seed=5)
    r, g, b = fixed[0][54:60, 24:40].reshape(-1, 3).astype(int).mean(0)
    assert r > g + 15 and g > b + 15, f"dirt-1's road is not dirt brown: {(r, g, b)}"
    assert np.abs(fixed[0].astype(int) - seeded[0]).mean() > 3
    out = tmp_path / "dirt.gif"
    view.main(["--track", path, "--appearance-seed", "5", "--out", str(out), "--steps", "20", "--every", "10"])
    assert out.is_file() and (tmp_path / "dirt_grid.png").is_file()



def _drive(env, steps, seed):
    obs, _ = env.reset(seed=seed)
    out = [obs["image"]]
    for _ in range(steps):
        obs, *_ = env.step(env.expert_actions())
        out.append(obs["image"])
    return np.stack(out)


def test_visual_randomization_off_is_the_default_to_the_byte():
    """None and False are the images of an env made without the option, driven or not."""
    runs = [_drive(dirl.VecEnv("dirl-technical", num_envs=4, seed=2, random_start=True, **kw), 10, 2)
            for kw in ({}, {"visual_randomization": None}, {"visual_randomization": False})]
    np.testing.assert_array_equal(runs[0], runs[1])
    np.testing.assert_array_equal(runs[0], runs[2])
    on = _drive(dirl.VecEnv("dirl-technical", num_envs=4, seed=2, random_start=True, visual_randomization=True), 10, 2)
    assert np.abs(on.astype(int) - runs[0]).mean() > 3


def test_visual_randomization_is_deterministic_and_differs_between_cars():
    """Same seed, same images; cars at the same spot (all on the start line) look different."""
    def make(seed=4, vr=1.0):
        return dirl.VecEnv("dirl-speedway", num_envs=6, seed=seed, visual_randomization=vr)

    a, b = _drive(make(), 8, 4), _drive(make(), 8, 4)
    np.testing.assert_array_equal(a, b)
    plain = make(vr=None).reset(seed=4)[0]["image"]
    assert all((plain[i] == plain[0]).all() for i in range(6)), "the cars do not start at one spot"
    means = a[0].reshape(6, 3, -1).mean(2)
    gaps = [np.abs(means[i] - means[j]).sum() for i in range(6) for j in range(i)]
    assert min(gaps) > 1.0, f"two cars of the batch look alike: {means}"
    # A half strength stays nearer the fixed look than the full one.
    half = make(vr=0.5).reset(seed=4)[0]["image"].astype(int)
    assert np.abs(half - plain).mean() < np.abs(a[0].astype(int) - plain).mean()
    assert np.abs(make(seed=5).reset(seed=5)[0]["image"].astype(int) - a[0]).mean() > 2


def test_a_cars_look_changes_with_its_episode_and_repeats_with_the_seed():
    env = dirl.VecEnv("dirl-speedway", num_envs=2, seed=3, max_steps=2, visual_randomization=True)
    first = env.reset(seed=3)[0]["image"]
    second = env.reset()[0]["image"]
    assert np.abs(first.astype(int) - second).mean() > 2, "a reset kept the look"
    np.testing.assert_array_equal(env.reset(seed=3)[0]["image"], first)
    # The auto-reset after max_steps starts episode 1: the look of a plain reset's episode 1.
    for _ in range(2):
        *_, trunc, _ = env.step(np.zeros((2, 3), np.float32))
    assert trunc.all()
    obs, *_ = env.step(np.zeros((2, 3), np.float32))
    np.testing.assert_array_equal(obs["image"], second)
    # place() starts a new episode for that car only.
    env.reset(seed=3)
    env.place(1, 0.0)
    img = env.observe()[0]["image"]
    np.testing.assert_array_equal(img[0], first[0])
    assert np.abs(img[1].astype(int) - first[1]).mean() > 2


def test_visual_randomization_bad_values():
    for bad in (0, 0.0, -0.5, 1.5, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"visual_randomization.*\(0, 1\]"):
            dirl.VecEnv("dirl-speedway", visual_randomization=bad)
    with pytest.raises(TypeError, match="visual_randomization"):
        dirl.VecEnv("dirl-speedway", visual_randomization="yes")
    with pytest.raises(ValueError, match="image=True"):
        dirl.VecEnv("dirl-speedway", image=False, visual_randomization=True)
    assert dirl.VecEnv("dirl-speedway", visual_randomization=1).reset()[0]["image"].shape == (1, 3, 64, 64)


def test_view_tool_with_visual_randomization(tmp_path):
    from dirl import view

    fixed, *_ = view.record("dirl-technical", steps=20, every=10, size=64)
    rand, *_ = view.record("dirl-technical", steps=20, every=10, size=64, visual_randomization=1.0)
    assert np.abs(fixed[0].astype(int) - rand[0]).mean() > 2
    out = tmp_path / "vr.gif"
    view.main(["--track", "dirl-technical", "--visual-randomization", "--out", str(out), "--steps", "20", "--every", "10"])
    view.main(["--track", "dirl-technical", "--visual-randomization", "0.3", "--seed", "2",
               "--out", str(tmp_path / "vr2.gif"), "--steps", "20", "--every", "10"])
    assert out.is_file() and (tmp_path / "vr2_grid.png").is_file()

# One process's images: 8 cars for 15 steps of their expert on dirl-technical, hashed, with the
# number of the rasteriser's threads (Mesa names them llvmpipe-N) and the render adapter.
_RUN_AND_HASH = r"""
import hashlib, os, sys
import dirl
threads, backend = int(sys.argv[1]), sys.argv[2] or None
env = dirl.VecEnv("dirl-technical", num_envs=8, seed=5, threads=threads, random_start=True, render_backend=backend)
obs, _ = env.reset(seed=5)
digest = hashlib.sha256(obs["image"].tobytes())
for _ in range(15):
    obs, *_ = env.step(env.expert_actions())
    digest.update(obs["image"].tobytes())
names = []
for task in os.listdir("/proc/self/task"):
    try:
        with open(f"/proc/self/task/{task}/comm") as f:
            names.append(f.read().strip())
    except OSError:
        pass
print(digest.hexdigest(), sum(n.startswith("llvmpipe") for n in names), round(float(obs["image"].std()), 2), env.render_adapter, sep="|")
"""


@pytest.mark.parametrize("backend", ["", "gl"], ids=["default-backend", "gl"])
def test_images_identical_whatever_the_rasteriser_and_physics_threads(backend):
    """Mesa's software rasterisers (llvmpipe, lavapipe) read LP_NUM_THREADS when the driver
    loads, so each count runs in its own process: the same cars give the same image bytes with
    0 (rasterising in the calling thread), 1, 2 and 4 rasteriser threads, and with 1 or 2
    physics threads. On software rendering the test checks the driver started the threads asked for."""
    runs = {}
    for lp, threads in [(1, 1), (2, 2), (4, 1), (0, 2)]:
        env = dict(os.environ, LP_NUM_THREADS=str(lp), NODEVICE_SELECT="1")
        p = subprocess.run([sys.executable, "-c", _RUN_AND_HASH, str(threads), backend], env=env,
                           capture_output=True, text=True, timeout=120)
        if p.returncode != 0 and backend and "no graphics adapter" in p.stderr:
            pytest.skip(f"no {backend} adapter: {p.stderr.strip().splitlines()[-1]}")
        assert p.returncode == 0, p.stderr
        digest, rasterisers, std, adapter = p.stdout.strip().splitlines()[-1].split("|")
        assert float(std) > 10, f"flat images ({std})"
        if "llvmpipe" in adapter:
            assert int(rasterisers) == lp, f"LP_NUM_THREADS={lp} but {rasterisers} llvmpipe threads ({adapter})"
        runs[(lp, threads)] = digest
    print(adapter, runs)
    assert len(set(runs.values())) == 1, f"images differ between thread counts ({adapter}): {runs}"
