"""Learning components without the simulator: networks, the split, OU noise, the critic,
checkpoints and datasets."""
import copy

import numpy as np
import pytest
import torch

from dirl.ddpg import ActorCritic, DDPGConfig, OUNoise, noise_scale, soft_update
from dirl.nets import ActionNet, ILNet, NetConfig, PerceptionNet, pick_device
from dirl.storage import (
    CorruptFileError,
    load_checkpoint,
    load_dataset,
    save_checkpoint,
    save_dataset,
)


def test_il_net_has_nine_layers_and_three_bounded_heads():
    net = ILNet()
    convs = [m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]
    fcs = [m for m in net.modules() if isinstance(m, torch.nn.Linear)]
    assert len(convs) == 5 and len(fcs) == 4
    x = torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8)
    y = net(x)
    assert y.shape == (8, 3)
    assert (y[:, 0].abs() <= 1).all() and ((y[:, 1:] >= 0) & (y[:, 1:] <= 1)).all()


def test_perception_and_action_compose_to_the_il_net_exactly():
    torch.manual_seed(0)
    net = ILNet()
    x = torch.randint(0, 256, (5, 3, 64, 64), dtype=torch.uint8)
    perception = PerceptionNet(net.cfg)
    action = ActionNet(net.cfg)
    perception.load_state_dict(net.perception.state_dict())
    action.load_state_dict(net.action.state_dict())
    feats = perception(x)
    assert feats.shape == (5, net.cfg.feature_dim)
    assert torch.equal(action(feats), net(x))


def test_bad_image_shapes_raise():
    with pytest.raises(ValueError, match=r"\(N, 3, H, W\)"):
        ILNet()(torch.zeros(2, 64, 64, 3, dtype=torch.uint8))
    with pytest.raises(ValueError, match="too small"):
        PerceptionNet(NetConfig(image_size=(16, 16)))


def test_affordance_targets_are_the_scaled_clipped_sensors():
    from dirl.il import AFFORDANCES, affordance_targets

    names = ["speedX", "angle", "trackPos", "d1", "rpm"]
    s = np.array([[120.0, 0.1, -0.5, 30.0, 5000.0], [20.0, -4.0, 3.0, 400.0, 1000.0]], np.float32)
    t = affordance_targets(s, names)
    assert t.shape == (2, len(AFFORDANCES)) and t.dtype == np.float32
    col = {k: i for i, k in enumerate(AFFORDANCES)}
    assert t[0, col["speedX"]] == pytest.approx(1.2) and t[0, col["d1"]] == pytest.approx(0.6)
    assert t[0, col["trackPos"]] == pytest.approx(-0.5) and t[0, col["angle"]] == pytest.approx(0.1)
    # Capped: d1 at 100 m, trackPos at 2, angle at pi.
    assert t[1, col["d1"]] == pytest.approx(2.0) and t[1, col["trackPos"]] == pytest.approx(2.0)
    assert t[1, col["angle"]] == pytest.approx(-np.pi)


def _images_with_a_brightness_target(n: int, rng: np.random.Generator):
    """Random images whose mean brightness is the first affordance target (the rest zero)."""
    level = rng.uniform(0, 1, n).astype(np.float32)
    images = (rng.uniform(0, 60, (n, 3, 64, 64)) + level[:, None, None, None] * 190).astype(np.uint8)
    targets = np.zeros((n, 4), np.float32)
    targets[:, 0] = level
    return images, rng.uniform(0, 1, (n, 3)).astype(np.float32), targets


def test_the_affordance_head_learns_beside_the_actions_and_round_trips(tmp_path):
    from dirl.il import ILConfig, load_il_checkpoint, save_il_checkpoint, train

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    images, actions, targets = _images_with_a_brightness_target(256, rng)
    net = ILNet(NetConfig(affordances=4))
    x = torch.from_numpy(images)

    def aff_mse():
        with torch.no_grad():
            return float(((net.affordance(net.perception(x)) - torch.from_numpy(targets)) ** 2).mean())

    before = aff_mse()
    cfg = ILConfig(epochs=30, max_updates=0, batch_size=64, affordance_weight=1.0)
    train(net, images, actions, cfg, torch.device("cpu"), rng, affordances=targets)
    assert aff_mse() < 0.2 * before
    # Without the weight the head is not trained (and no targets are needed).
    head = copy.deepcopy(net.affordance.state_dict())
    train(net, images, actions, ILConfig(epochs=1, affordance_weight=0.0), torch.device("cpu"), rng)
    assert all(torch.equal(v, net.affordance.state_dict()[k]) for k, v in head.items())
    with pytest.raises(ValueError, match="affordance targets must be"):
        train(net, images, actions, cfg, torch.device("cpu"), rng, affordances=targets[:10])
    # The checkpoint keeps the head; one that names a head but lacks its weights is refused.
    save_il_checkpoint(tmp_path / "il.pt", net, cfg, [])
    loaded, ck = load_il_checkpoint(tmp_path / "il.pt")
    with torch.no_grad():
        assert torch.equal(loaded.affordance(loaded.perception(x[:8])), net.affordance(net.perception(x[:8])))
    del ck["affordance"]
    save_checkpoint(tmp_path / "broken.pt", ck)
    with pytest.raises(ValueError, match="no weights for it"):
        load_il_checkpoint(tmp_path / "broken.pt")
    # A net without a head saves and loads as before.
    plain = ILNet()
    save_il_checkpoint(tmp_path / "plain.pt", plain, ILConfig(), [])
    assert load_il_checkpoint(tmp_path / "plain.pt")[0].affordance is None


def test_il_affordances_option_is_checked():
    from dirl.train import parse_args

    assert parse_args(["--il-affordances", "0.5"]).il_affordances == 0.5
    for bad in ("-1", "nan"):
        with pytest.raises(SystemExit, match="--il-affordances"):
            parse_args(["--il-affordances", bad])


def test_il_slow_share_option_is_checked():
    from dirl.train import parse_args

    assert parse_args(["--il-slow-share", "0.5"]).il_slow_share == 0.5
    for bad in ("-0.1", "1.5", "nan"):
        with pytest.raises(SystemExit, match="--il-slow-share"):
            parse_args(["--il-slow-share", bad])


def test_il_steering_margin_option_is_checked():
    from dirl.train import parse_args

    assert parse_args(["--il-steering", "--il-steering-margin", "0.05"]).il_steering_margin == 0.05
    for bad in (["--il-steering", "--il-steering-margin", "-0.1"], ["--il-steering", "--il-steering-margin", "nan"],
                ["--il-steering-margin", "0.05"]):
        with pytest.raises(SystemExit, match="--il-steering-margin"):
            parse_args(bad)


def test_actor_speed_option_needs_the_critic_sensors():
    from dirl.train import parse_args

    assert parse_args(["--critic-sensors", "--actor-speed"]).actor_speed
    with pytest.raises(SystemExit, match="--actor-speed"):
        parse_args(["--actor-speed"])


def test_slower_curves_show_the_il_data_slower_states_with_the_experts_labels():
    """`slow_share` 1 with curve speeds 35-40 km/h: the collected curve states are slower than
    the expert's and the labels there still ask for the expert's (higher) speed; with
    `slow_share` 0 the data are exactly those of a collection without the option."""
    from dirl.il import CURVE_D1, ILConfig, collect, make_collect_env

    cfg = ILConfig(track="dirl-speedway", image_size=(32, 32))

    def run(**slow):
        env = make_collect_env(cfg, 0)
        env.reset(seed=0)
        _, acts, affs, stats = collect(env, 2400, 1.0, None, torch.device("cpu"), np.random.default_rng(0), **slow)
        speed, d1 = affs[:, 0] * 100, affs[:, 3] * 50  # AFFORDANCES' scales
        return acts, speed, d1 <= CURVE_D1, stats

    acts0, v0, c0, stats0 = run()
    acts_off, v_off, _, _ = run(slow_share=0.0)
    acts1, v1, c1, stats1 = run(slow_share=1.0, slow_curve_speeds=(35.0, 40.0))
    assert np.array_equal(acts0, acts_off) and np.array_equal(v0, v_off)
    assert stats0["slow_share"] == 0.0 and stats1["slow_share"] == 1.0
    assert c0.sum() > 100 and c1.sum() > 100
    assert v1[c1].mean() < v0[c0].mean() - 10
    # Slower than it would be, the expert asks for more throttle in the curves.
    assert acts1[c1, 1].mean() > acts0[c0, 1].mean() + 0.1


def test_ou_noise_statistics_match_its_parameters():
    rng = np.random.default_rng(0)
    cfg = DDPGConfig()
    n = 4000
    ou = OUNoise(n, cfg.ou_theta, cfg.ou_mu, cfg.ou_sigma, cfg.ou_dt, rng)
    for _ in range(2000):  # 40 s: many time constants for theta >= 0.6
        x = ou.sample()
    theta, mu, sigma = map(np.array, (cfg.ou_theta, cfg.ou_mu, cfg.ou_sigma))
    np.testing.assert_allclose(x.mean(0), mu, atol=0.02)
    np.testing.assert_allclose(x.std(0), sigma / np.sqrt(2 * theta), rtol=0.08)
    # Autocorrelation over 1 s is exp(-theta).
    prev = ou.x.copy()
    for _ in range(50):
        ou.sample()
    corr = [np.corrcoef(prev[:, i], ou.x[:, i])[0, 1] for i in range(3)]
    np.testing.assert_allclose(corr, np.exp(-theta), atol=0.06)


def test_noise_scale_decays_linearly():
    cfg = DDPGConfig(noise_start=1.0, noise_end=0.2, noise_decay_steps=100)
    assert noise_scale(cfg, 0) == 1.0
    assert abs(noise_scale(cfg, 50) - 0.6) < 1e-9
    assert abs(noise_scale(cfg, 1000) - 0.2) < 1e-9


def _batch(n=256, dim=50, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randn(n, dim, generator=g),
        "actions": torch.rand(n, 3, generator=g),
        "rewards": torch.randn(n, generator=g),
        "next_obs": torch.randn(n, dim, generator=g),
        "terminated": (torch.rand(n, generator=g) < 0.1).float(),
    }


def test_critic_loss_on_a_fixed_batch_falls():
    torch.manual_seed(0)
    cfg = DDPGConfig(tau=0.0)  # frozen targets: a fixed regression problem
    agent = ActorCritic(cfg, 50)
    b = _batch()
    losses = [agent.update(b, train_actor=False)["critic_loss"] for _ in range(300)]
    assert losses[-1] < 0.2 * losses[0], (losses[0], losses[-1])


def test_one_update_changes_actor_and_critic_and_targets_follow_softly():
    torch.manual_seed(0)
    cfg = DDPGConfig(tau=0.01)
    agent = ActorCritic(cfg, 50)
    before = copy.deepcopy(agent.state_dict())
    agent.update(_batch())
    after = agent.state_dict()
    for prefix in ("actor.", "critic.", "actor_target.", "critic_target."):
        changed = [k for k in after if k.startswith(prefix) and not torch.equal(after[k], before[k])]
        assert changed, f"{prefix} did not change"
    # Targets moved by tau of the way, not all of it.
    k = "critic.net.0.weight"
    kt = "critic_target.net.0.weight"
    assert not torch.equal(after[k], after[kt])


def _image_batch(n=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "obs": torch.randint(0, 256, (n, 3, 64, 64), generator=g, dtype=torch.uint8),
        "actions": torch.rand(n, 3, generator=g),
        "rewards": torch.randn(n, generator=g),
        "next_obs": torch.randint(0, 256, (n, 3, 64, 64), generator=g, dtype=torch.uint8),
        "terminated": torch.zeros(n),
    }


def _changed(before: dict, after: dict, prefix: str) -> bool:
    return any(k.startswith(prefix) and not torch.equal(after[k], before[k]) for k in after)


@pytest.mark.parametrize("shared", [True, False])
def test_ddpg_from_pixels_trains_its_encoders(shared):
    """Shared: one encoder (the critic's), which the actor reads and does not train; separate:
    each has its own, and one update moves both."""
    torch.manual_seed(0)
    cfg = DDPGConfig(tau=0.01)
    enc = {"critic_encoder": PerceptionNet(cfg.net)}
    if not shared:
        enc["actor_encoder"] = PerceptionNet(cfg.net)
    agent = ActorCritic(cfg, cfg.net.feature_dim, shared_encoder=shared, **enc)
    assert (agent.actor_encoder is agent.critic_encoder) == shared
    actor_encoder_params = {id(p) for p in agent.actor_encoder.parameters()}
    actor_opt_params = {id(p) for g in agent.actor_opt.param_groups for p in g["params"]}
    assert (actor_encoder_params & actor_opt_params == set()) == shared
    before = copy.deepcopy(agent.state_dict())
    agent.update(_image_batch())
    after = agent.state_dict()
    for prefix in ("actor.", "actor_target.", "critic.", "critic_encoder.", "critic_encoder_target.",
                   "actor_encoder.", "actor_encoder_target."):
        assert _changed(before, after, prefix), f"{prefix} did not change"
    if shared:  # the shared target moved by tau once, not twice
        k = "critic_encoder.convs.0.weight"
        kt = "critic_encoder_target.convs.0.weight"
        moved = (after[kt] - before[kt]).abs().sum()
        expected = (0.01 * (after[k] - before[kt])).abs().sum()
        assert moved.item() == pytest.approx(expected.item(), rel=1e-4)
    with pytest.raises(ValueError, match="shared encoder"):
        ActorCritic(cfg, cfg.net.feature_dim, actor_encoder=PerceptionNet(cfg.net), shared_encoder=True)


def test_perception_net_gives_the_same_features_whatever_the_memory_layout():
    torch.manual_seed(0)
    net = PerceptionNet()
    x = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    ref = net.fc(net.convs(x.float() / 255.0 - 0.5))
    torch.testing.assert_close(net(x), ref, rtol=1e-5, atol=1e-5)


def test_the_exploration_noise_default_depends_on_the_actor_initialisation():
    from dirl.train import TrainConfig, exploration_noise

    assert exploration_noise(TrainConfig(algo="dirl")) == 0.3
    for algo in ("ddpg", "ddpg-features", "amddpg"):
        assert exploration_noise(TrainConfig(algo=algo)) == 1.0
    assert exploration_noise(TrainConfig(algo="ddpg", noise=0.5)) == 0.5
    assert exploration_noise(TrainConfig(algo="dirl", noise=0.0)) == 0.0


def test_ou_means_sigmas_thetas_and_anchor_dims_are_configurable_and_checked():
    from dirl.ddpg import DDPGConfig
    from dirl.train import (
        TrainConfig,
        anchor_dims,
        ddpg_config,
        ou_means,
        ou_sigmas,
        ou_thetas,
        parse_args,
    )

    assert ou_means(TrainConfig()) == DDPGConfig().ou_mu  # the literature's by default
    assert ou_means(parse_args(["--ou-mu", "0,0,0"])) == (0.0, 0.0, 0.0)
    assert ou_means(TrainConfig(ou_mu=[0.1, 0.2, 0.3])) == (0.1, 0.2, 0.3)  # a list from a config file
    for bad in ("0,0", "0,x,0", "0,nan,0", "0,0,0,0"):
        with pytest.raises(SystemExit, match="--ou-mu"):
            parse_args(["--ou-mu", bad])
    assert ou_sigmas(TrainConfig()) == DDPGConfig().ou_sigma
    assert ou_sigmas(parse_args(["--ou-sigma", "0.1,0.3,0.3"])) == (0.1, 0.3, 0.3)
    for bad in ("0.1,0.3", "0.1,-0.3,0.3", "0.1,inf,0.3"):
        with pytest.raises(SystemExit, match="--ou-sigma"):
            parse_args(["--ou-sigma", bad])
    assert ou_thetas(TrainConfig()) == DDPGConfig().ou_theta
    assert ddpg_config(parse_args(["--ou-theta", "0.6,0.25,0.25"])).ou_theta == (0.6, 0.25, 0.25)
    for bad in ("0.6,0,1", "0.6,-1,1", "0.6,1"):
        with pytest.raises(SystemExit, match="--ou-theta"):
            parse_args(["--ou-theta", bad])
    assert anchor_dims(parse_args(["--il-anchor-dims", "1,0.03,0.03"])) == (1.0, 0.03, 0.03)
    with pytest.raises(SystemExit, match="--il-anchor-dims"):
        parse_args(["--il-anchor-dims", "1,-1,0"])


def test_the_shipped_dirl_speed_config_parses_and_validates():
    from pathlib import Path

    from dirl.train import anchor_dims, ou_sigmas, parse_args

    path = Path(__file__).resolve().parent.parent / "configs" / "dirl-speed.toml"
    cfg = parse_args(["--config", str(path)])
    assert cfg.algo == "dirl" and cfg.action_repeat == 4 and cfg.critic_sensors
    assert anchor_dims(cfg) == (10.0, 0.1, 0.1) and ou_sigmas(cfg) == (0.1, 0.3, 0.3)
    assert cfg.n_step == 3 and cfg.il_affordances == 1.0


def test_action_repeat_and_n_step_are_checked():
    from dirl.train import parse_args

    assert parse_args(["--action-repeat", "4"]).action_repeat == 4
    for bad in ("0", "101"):
        with pytest.raises(SystemExit, match="--action-repeat"):
            parse_args(["--action-repeat", bad])
    assert parse_args(["--n-step", "3"]).n_step == 3
    for bad in ("0", "101"):
        with pytest.raises(SystemExit, match="--n-step"):
            parse_args(["--n-step", bad])


def test_the_il_anchor_pulls_the_actor_back_to_the_il_actor():
    """With a flat critic (dQ/da = 0) only the pull acts: an actor moved away from its IL
    actor comes back to it; without the anchor it stays where it is."""
    torch.manual_seed(0)
    il_actor = ActionNet()
    b = _batch(64)
    gaps = {}
    for weight in (0.0, 10.0):
        cfg = DDPGConfig(il_anchor=weight, actor_lr=1e-3)
        actor = copy.deepcopy(il_actor)
        with torch.no_grad():
            actor.heads.bias.add_(torch.tensor([0.8, -1.0, 1.0]))
        agent = ActorCritic(cfg, 50, actor=actor, anchor=copy.deepcopy(il_actor) if weight else None)
        with torch.no_grad():
            for p in agent.critic.parameters():
                p.zero_()
        def gap(agent=agent):
            with torch.no_grad():
                return (agent.actor(b["obs"]) - il_actor(b["obs"])).abs().mean().item()
        start = gap()
        for _ in range(300):
            agent.update(b)
        gaps[weight] = (start, gap())
    assert gaps[0.0][1] == pytest.approx(gaps[0.0][0], rel=1e-6), gaps
    assert gaps[10.0][1] < 0.1 * gaps[10.0][0], gaps


def test_the_il_anchor_weighs_each_action_dimension_as_configured():
    """With dims (1, 0, 0) and a flat critic, only the steering is pulled back to IL's."""
    torch.manual_seed(0)
    il_actor = ActionNet()
    b = _batch(64)
    cfg = DDPGConfig(il_anchor=10.0, actor_lr=1e-3, il_anchor_dims=(1.0, 0.0, 0.0))
    actor = copy.deepcopy(il_actor)
    with torch.no_grad():
        actor.heads.bias.add_(torch.tensor([0.8, -1.0, 1.0]))
    agent = ActorCritic(cfg, 50, actor=actor, anchor=copy.deepcopy(il_actor))
    with torch.no_grad():
        for p in agent.critic.parameters():
            p.zero_()

    def gaps():
        with torch.no_grad():
            return (agent.actor(b["obs"]) - il_actor(b["obs"])).abs().mean(0)

    start = gaps()
    for _ in range(300):
        agent.update(b)
    end = gaps()
    assert end[0] < 0.1 * start[0], (start, end)
    # Throttle and brake are not pulled; only their share of the shared hidden layer moves them.
    assert (end[1:] > 0.5 * start[1:]).all(), (start, end)


def _q_fitted_against_a_constant_target(terminated: float, n_step: int = 1) -> float:
    """The mean Q a critic (gamma 0.9) reaches after 400 updates on one batch of reward 1 with
    every target-critic value 10 and `terminated` on every transition."""
    torch.manual_seed(0)
    agent = ActorCritic(DDPGConfig(gamma=0.9, tau=0.0, critic_lr=3e-3, n_step=n_step), 50)
    with torch.no_grad():
        for p in agent.critic_target.parameters():
            p.zero_()
        agent.critic_target.net[-1].bias.fill_(10.0)
    b = _batch(64)
    b["rewards"] = torch.ones(64)
    b["terminated"] = torch.full((64,), terminated)
    for _ in range(400):
        out = agent.update(b, train_actor=False)
    return out["q"]


def test_terminations_do_not_bootstrap_truncations_do():
    """With Q' = 10 everywhere and reward 1, the critic learns 1 for terminated transitions and
    1 + gamma * 10 for the others (truncations bootstrap: the ring marks them not terminated)."""
    assert _q_fitted_against_a_constant_target(1.0) == pytest.approx(1.0, abs=0.1)
    assert _q_fitted_against_a_constant_target(0.0) == pytest.approx(1.0 + 0.9 * 10.0, abs=0.3)


def test_n_step_targets_bootstrap_with_gamma_to_the_n():
    """Q' = 10, reward 1, gamma 0.9, n 3: the critic learns 1 + 0.9^3 * 10."""
    assert _q_fitted_against_a_constant_target(0.0, n_step=3) == pytest.approx(1.0 + 0.9**3 * 10.0, abs=0.3)


def _drive_accumulator(n: int, rewards: list[float], end: str):
    """Feeds one car's episode (obs t = [t], reward t, ending in `end`) through an
    NStepAccumulator for two cars (car 1 idle) and returns what it emitted, concatenated."""
    from dirl.ddpg import NStepAccumulator

    acc = NStepAccumulator(n, 0.5, num_envs=2)
    got = []
    for t, r in enumerate(rewards):
        last = t == len(rewards) - 1
        out = acc.add(np.array([0]), np.array([[t]], np.float32), np.array([[t, 0, 0]], np.float32), np.array([r]),
                      np.array([last and end == "terminated"]), np.array([last and end == "truncated"]),
                      np.array([[t + 1]], np.float32))
        if out is not None:
            got.append(out)
    return [np.concatenate(x) for x in zip(*got, strict=True)]


def test_n_step_accumulator_sums_discounted_rewards_and_treats_episode_ends():
    rewards = [1.0, 2.0, 4.0, 8.0, 16.0]
    # n = 1: every transition as it came.
    obs, act, rew, term, trunc, nxt = _drive_accumulator(1, rewards, "terminated")
    assert rew.tolist() == rewards and nxt[:, 0].tolist() == [1, 2, 3, 4, 5] and term.tolist() == [0, 0, 0, 0, 1]
    # n = 3, terminated: full sums from s_t to s_t+3, then the last two with what is left, terminated.
    obs, act, rew, term, trunc, nxt = _drive_accumulator(3, rewards, "terminated")
    assert obs[:, 0].tolist() == [0, 1, 2, 3, 4] and act[:, 0].tolist() == [0, 1, 2, 3, 4]
    assert rew.tolist() == [1 + 1 + 1, 2 + 2 + 2, 4 + 4 + 4, 8 + 8, 16]
    assert nxt[:, 0].tolist() == [3, 4, 5, 5, 5]
    assert term.tolist() == [False, False, True, True, True] and not trunc.any()
    # n = 3, truncated: the full-length transitions only; the last one bootstraps (truncated).
    obs, act, rew, term, trunc, nxt = _drive_accumulator(3, rewards, "truncated")
    assert obs[:, 0].tolist() == [0, 1, 2] and nxt[:, 0].tolist() == [3, 4, 5]
    assert trunc.tolist() == [False, False, True] and not term.any()
    # An episode shorter than n that is truncated leaves nothing to store.
    assert _drive_accumulator(3, [1.0, 2.0], "truncated") == []
    with pytest.raises(ValueError, match="n_step"):
        from dirl.ddpg import NStepAccumulator

        NStepAccumulator(0, 0.9, 1)


def test_twin_critics_bootstrap_from_the_smaller_target():
    """Target critics at 10 and 4, reward 1, gamma 0.9: both critics learn 1 + 0.9 * 4."""
    torch.manual_seed(0)
    agent = ActorCritic(DDPGConfig(gamma=0.9, tau=0.0, critic_lr=3e-3, twin_q=True, target_noise=0.2), 50)
    with torch.no_grad():
        for target, value in ((agent.critic_target, 10.0), (agent.critic2_target, 4.0)):
            for p in target.parameters():
                p.zero_()
            target.net[-1].bias.fill_(value)
    b = _batch(64)
    b["rewards"] = torch.ones(64)
    b["terminated"] = torch.zeros(64)
    for _ in range(400):
        agent.update(b, train_actor=False)
    with torch.no_grad():
        for critic in (agent.critic, agent.critic2):
            assert critic(b["obs"], b["actions"]).mean().item() == pytest.approx(4.6, abs=0.2)


def test_soft_update_is_a_convex_combination():
    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    wa, wb = a.weight.clone(), b.weight.clone()
    soft_update(a, b, 0.25)
    assert torch.allclose(a.weight, 0.75 * wa + 0.25 * wb)


def test_checkpoints_round_trip_and_detect_corruption(tmp_path):
    net = ILNet()
    p = tmp_path / "ck.pt"
    save_checkpoint(p, {"perception": net.perception.state_dict(), "n": 3, "name": "x"})
    ck = load_checkpoint(p)
    assert ck["n"] == 3 and torch.equal(ck["perception"]["fc.1.weight"], net.perception.state_dict()["fc.1.weight"])
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(CorruptFileError, match="checksum"):
        load_checkpoint(p)


class Evil:
    def __reduce__(self):
        return (exec, ("import pathlib; pathlib.Path('PWNED').write_text('x')",))


def test_a_crafted_pickle_in_a_checkpoint_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = tmp_path / "evil.pt"
    import io

    buf = io.BytesIO()
    torch.save({"payload": Evil()}, buf)
    # A valid checksum: the attacker controls the whole file pair.
    from dirl.storage import save_checked

    save_checked(p, buf.getvalue())
    with pytest.raises(CorruptFileError, match="refused"):
        load_checkpoint(p)
    assert not (tmp_path / "PWNED").exists()


def test_datasets_round_trip_with_metadata_and_no_pickle(tmp_path):
    imgs = np.random.default_rng(0).integers(0, 255, (10, 3, 64, 64), dtype=np.uint8)
    acts = np.random.default_rng(1).random((10, 3), dtype=np.float32)
    p = save_dataset(tmp_path / "d.npz", {"images": imgs, "actions": acts}, {"track": "t", "count": 10})
    arrays, meta = load_dataset(p)
    np.testing.assert_array_equal(arrays["images"], imgs)
    assert meta == {"track": "t", "count": 10}
    # An object array (which would need pickle) is refused even with a valid checksum.
    import io

    buf = io.BytesIO()
    np.savez(buf, images=np.array([Evil()], dtype=object), __meta__=np.frombuffer(b"{}", np.uint8))
    from dirl.storage import save_checked

    save_checked(tmp_path / "e.npz", buf.getvalue())
    with pytest.raises(CorruptFileError):
        load_dataset(tmp_path / "e.npz")


def test_pick_device():
    assert pick_device("cpu").type == "cpu"
    assert pick_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError):
        pick_device("tpu9")


def test_a_corrupt_newest_checkpoint_generation_falls_back_to_the_previous_one(tmp_path):
    from dirl.storage import CorruptFileError, load_generation, save_generation

    def writer(payload):
        return lambda p: open(p, "wb").write(payload)

    logs = []
    assert load_generation(tmp_path, logs.append) is None  # nothing saved yet: a fresh start
    save_generation(tmp_path, {"env_steps": 100}, writer(b"ring at 100"))
    save_generation(tmp_path, {"env_steps": 200}, writer(b"ring at 200"))
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (200, b"ring at 200") and not logs
    # A torn replay file: the newest checkpoint's digest no longer matches, so generation 100.
    (tmp_path / "replay.bin").write_bytes(b"ring at 2")
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (100, b"ring at 100")
    assert "latest.pt" in logs[-1] and "digest" in logs[-1]
    # Saving over a bad newest generation keeps the good previous one.
    save_generation(tmp_path, {"env_steps": 300}, writer(b"ring at 300"))
    assert load_generation(tmp_path, logs.append)[0]["env_steps"] == 300
    # A corrupt newest checkpoint: the same fallback, with the reason.
    save_generation(tmp_path, {"env_steps": 400}, writer(b"ring at 400"))
    (tmp_path / "latest.pt").write_bytes(b"\x80\x04garbage")
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (300, b"ring at 300")
    assert "checksum" in logs[-1]
    # Both generations bad: a clear error, not a silent fresh start.
    (tmp_path / "replay.previous.bin").write_bytes(b"")
    with pytest.raises(CorruptFileError, match="no checkpoint generation"):
        load_generation(tmp_path, logs.append)


def test_flush_denormals_turns_on_flush_to_zero():
    """dirl's commands call it (denormals made DDPG updates 2.5x slower); importing does not."""
    from dirl.nets import flush_denormals

    assert (torch.tensor([1e-39]) * 1.0).item() != 0.0  # imported, not yet called
    try:
        flush_denormals()
        assert (torch.tensor([1e-39]) * 1.0).item() == 0.0
    finally:  # the flag is process-wide: leave it as the other tests expect it
        torch.set_flush_denormal(False)


def test_eq7_zones_split_at_the_simulators_reward_constants():
    import dirl
    from dirl.il import ZONE_NAMES, eq7_zones

    assert dirl.REWARD_PARAMS == {"alpha": 50.0, "beta": 200.0, "d_curve": 10.0, "d_approach": 50.0,
                                  "fail_penalty": -200.0, "limit": 50.0}  # docs/simulator.md
    zones = eq7_zones(np.array([0.0, 10.0, 10.01, 50.0, 50.01, 200.0]))
    assert tuple(zones) == ZONE_NAMES
    assert zones["curve"].tolist() == [True, True, False, False, False, False]
    assert zones["approach"].tolist() == [False, False, True, True, False, False]
    assert zones["straight"].tolist() == [False, False, False, False, True, True]
