"""The learning package's parts, each against what it must compute: networks and the split,
the DDPG update (targets, anchor, soft updates, AMDDPG's batched members), exploration, n-step
transitions, DAgger's schedule, labels and round choice, the config tree, storage, the
rollout's figures and the experiment's verdicts."""
from __future__ import annotations

import copy
import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import dirl
from dirl.learn.config import TrainConfig, from_dict
from dirl.learn.nets import (
    ELU,
    ActionNet,
    Critic,
    Ensemble,
    ILNet,
    NetConfig,
    PerceptionNet,
    pick_device,
)
from dirl.learn.rl.agent import DDPG
from dirl.learn.rl.noise import OUNoise, noise_scale
from dirl.learn.rl.nstep import NStepAccumulator
from dirl.learn.storage import (
    CorruptFileError,
    load_checkpoint,
    load_dataset,
    save_checkpoint,
    save_dataset,
)

CPU = torch.device("cpu")


def agent(actors=None, dim=50, **kw) -> DDPG:
    args = dict(gamma=0.99, n_step=1, tau=0.01, actor_lr=1e-4, critic_lr=1e-3) | kw
    return DDPG(actors or [ActionNet()], dim, **args)


def batch(n=256, dim=50, seed=0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {"obs": torch.randn(n, dim, generator=g), "actions": torch.rand(n, 3, generator=g),
            "rewards": torch.randn(n, generator=g), "next_obs": torch.randn(n, dim, generator=g),
            "terminated": (torch.rand(n, generator=g) < 0.1).float()}


def test_il_net_has_nine_layers_and_three_bounded_heads():
    net = ILNet()
    assert len([m for m in net.modules() if isinstance(m, torch.nn.Conv2d)]) == 5
    assert len([m for m in net.modules() if isinstance(m, torch.nn.Linear)]) == 4
    y = net(torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8))
    assert y.shape == (8, 3) and (y[:, 0].abs() <= 1).all() and ((y[:, 1:] >= 0) & (y[:, 1:] <= 1)).all()


def test_bad_image_shapes_raise():
    with pytest.raises(ValueError, match=r"\(N, 3, H, W\)"):
        ILNet()(torch.zeros(2, 64, 64, 3, dtype=torch.uint8))
    with pytest.raises(ValueError, match="too small"):
        PerceptionNet(NetConfig(image_size=(16, 16)))


def test_dirls_elu_is_torchs_elu_in_value_gradient_and_under_vmap():
    """nets.ELU computes nn.ELU's function by another formula (for speed on the CPU): the same
    values within float rounding, the same gradient, the same IL net's actions, and it batches
    under torch.vmap (an ensemble's members)."""
    x = torch.cat([torch.linspace(-30, 30, 20001), torch.tensor([0.0, -0.0, 1e-30, -1e-30, 88.0, -88.0])])
    torch.testing.assert_close(ELU()(x), torch.nn.functional.elu(x), rtol=0, atol=1e-7)
    assert torch.equal(ELU()(x[x >= 0]), x[x >= 0])  # exactly x where x >= 0
    a, b = x.clone().requires_grad_(), x.clone().requires_grad_()
    ELU()(a).sum().backward()
    torch.nn.functional.elu(b).sum().backward()
    torch.testing.assert_close(a.grad, b.grad, rtol=0, atol=1e-7)
    assert torch.autograd.gradcheck(ELU(), (torch.randn(40, dtype=torch.float64, requires_grad=True),))
    xs = torch.randn(3, 5, 7)
    torch.testing.assert_close(torch.vmap(ELU())(xs), torch.nn.functional.elu(xs), rtol=0, atol=1e-7)
    torch.manual_seed(0)
    net = ILNet().eval()
    theirs = copy.deepcopy(net)
    for m in theirs.modules():
        for name, child in m.named_children():
            if isinstance(child, ELU):
                setattr(m, name, torch.nn.ELU())
    img = torch.randint(0, 256, (8, 3, 64, 64), dtype=torch.uint8)
    with torch.no_grad():
        torch.testing.assert_close(net(img), theirs(img), rtol=0, atol=1e-5)


def test_perception_net_gives_the_same_features_whatever_the_memory_layout():
    torch.manual_seed(0)
    net = PerceptionNet()
    x = torch.randint(0, 256, (4, 3, 64, 64), dtype=torch.uint8)
    torch.testing.assert_close(net(x), net.fc(net.convs(x.float() / 255.0 - 0.5)), rtol=1e-5, atol=1e-5)


def test_an_ensemble_of_one_is_the_module_and_of_k_each_member():
    torch.manual_seed(0)
    critics = [Critic(50, 3, 32) for _ in range(3)]
    x, a = torch.randn(3, 8, 50), torch.rand(3, 8, 3)
    one = Ensemble([critics[0]])
    assert torch.equal(one(x[:1], a[:1])[0], critics[0](x[0], a[0]))
    many = Ensemble(critics)
    out = many(x, a)
    for k in range(3):
        torch.testing.assert_close(out[k], critics[k](x[k], a[k]), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(many.member(k, Critic(50, 3, 32))(x[k], a[k]), out[k], rtol=1e-5, atol=1e-6)


def test_critic_loss_on_a_fixed_batch_falls():
    torch.manual_seed(0)
    ag, b = agent(tau=1e-9), batch()
    losses = [float(ag.update(**b, train_actor=False)["critic_loss"]) for _ in range(300)]
    assert losses[-1] < 0.2 * losses[0], (losses[0], losses[-1])


def test_one_update_changes_actor_and_critic_and_targets_follow_by_tau():
    torch.manual_seed(0)
    ag = agent(tau=0.01)
    before = copy.deepcopy(ag.state_dict())
    ag.update(**batch())
    after = ag.state_dict()
    for prefix in ("actor.", "critic.", "actor_target.", "critic_target."):
        assert any(k.startswith(prefix) and not torch.equal(after[k], before[k]) for k in after), prefix
    k, kt = "critic.one.net.0.weight", "critic_target.one.net.0.weight"
    torch.testing.assert_close(after[kt], 0.99 * before[kt] + 0.01 * after[k])


def test_the_critic_alone_learns_during_its_warm_up():
    ag = agent()
    before = copy.deepcopy(ag.state_dict())
    ag.update(**batch(), train_actor=False)
    after = ag.state_dict()
    assert all(torch.equal(after[k], before[k]) for k in after if k.startswith("actor"))
    assert any(not torch.equal(after[k], before[k]) for k in after if k.startswith("critic."))


def _q_fitted_against_a_constant_target(terminated: float, n_step: int = 1, k: int = 1) -> torch.Tensor:
    """Mean Q per member after 400 updates on one batch of reward 1, every target value 10."""
    torch.manual_seed(0)
    ag = agent([ActionNet() for _ in range(k)], gamma=0.9, tau=1e-9, critic_lr=3e-3, n_step=n_step)
    with torch.no_grad():
        for p in ag.critic_target.parameters():
            p.zero_()
        bias = ag.critic_target.one.net[-1].bias if k == 1 else ag.critic_target.stacked[-1]
        bias.fill_(10.0)
    b = batch(64 * k)
    b["rewards"], b["terminated"] = torch.ones(64 * k), torch.full((64 * k,), terminated)
    for _ in range(400):
        ag.update(**b, train_actor=False)
    with torch.no_grad():
        obs = b["obs"].reshape(k, 64, -1)
        return ag.critic(obs, b["actions"].reshape(k, 64, 3)).mean(1)


def test_terminations_do_not_bootstrap_truncations_do():
    """Q' = 10, reward 1, gamma 0.9: 1 for terminated transitions, 1 + 0.9 x 10 for the others
    (truncations bootstrap: the ring marks them not terminated)."""
    assert float(_q_fitted_against_a_constant_target(1.0)) == pytest.approx(1.0, abs=0.1)
    assert float(_q_fitted_against_a_constant_target(0.0)) == pytest.approx(1.0 + 0.9 * 10.0, abs=0.3)


def test_n_step_targets_bootstrap_with_gamma_to_the_n():
    assert float(_q_fitted_against_a_constant_target(0.0, n_step=3)) == pytest.approx(1.0 + 0.9**3 * 10.0, abs=0.3)


def test_amddpg_members_each_learn_their_own_batch_in_one_update():
    """Three members, one update call: each critic fits the targets of its own rows."""
    q = _q_fitted_against_a_constant_target(0.0, k=3)
    np.testing.assert_allclose(q.numpy(), [10.0] * 3, atol=0.3)
    torch.manual_seed(0)
    ag = agent([ActionNet() for _ in range(3)])
    b = batch(3 * 32)
    before = [p.detach().clone() for p in ag.actor.parameters()]
    stats = ag.update(**b)
    assert {"critic_loss", "q", "actor_loss"} <= set(stats)
    for p0, p1 in zip(before, ag.actor.parameters(), strict=True):  # every member's actor moved
        assert all(not torch.equal(p0[m], p1[m]) for m in range(3))


def test_the_il_anchor_pulls_the_actor_back_to_the_il_actor_per_dimension():
    """With a flat critic (dQ/da = 0) only the pull acts: an actor moved away from its IL actor
    comes back (all dims), only on the steering with dims (1, 0, 0), and not at all without it."""
    torch.manual_seed(0)
    il_actor, b = ActionNet(), batch(64)
    gaps = {}
    for name, w, dims in (("none", 0.0, (1, 1, 1)), ("all", 10.0, (1, 1, 1)), ("steer", 10.0, (1.0, 0.0, 0.0))):
        actor = copy.deepcopy(il_actor)
        with torch.no_grad():
            actor.heads.bias.add_(torch.tensor([0.8, -1.0, 1.0]))
        ag = agent([actor], actor_lr=1e-3, anchor=copy.deepcopy(il_actor) if w else None, il_anchor=w,
                   il_anchor_dims=dims)
        with torch.no_grad():
            for p in ag.critic.parameters():
                p.zero_()

        def gap(ag=ag):
            with torch.no_grad():
                return (ag.actor.one(b["obs"]) - il_actor(b["obs"])).abs().mean(0)
        start = gap()
        for _ in range(300):
            ag.update(**b)
        gaps[name] = (start, gap())
    torch.testing.assert_close(gaps["none"][1], gaps["none"][0])
    assert (gaps["all"][1] < 0.1 * gaps["all"][0]).all(), gaps["all"]
    s0, s1 = gaps["steer"]
    assert s1[0] < 0.1 * s0[0] and (s1[1:] > 0.5 * s0[1:]).all(), (s0, s1)


@pytest.mark.parametrize("shared", [True, False])
def test_ddpg_from_pixels_trains_its_encoders(shared):
    """Shared: one encoder (the critic's), read by the actor and trained by the critic only;
    separate: each has its own, and one update moves both."""
    torch.manual_seed(0)
    kw = {"critic_encoder": PerceptionNet()} | ({} if shared else {"actor_encoder": PerceptionNet()})
    ag = agent(shared_encoder=shared, **kw)
    g = torch.Generator().manual_seed(0)
    b = {"obs": torch.randint(0, 256, (8, 3, 64, 64), generator=g, dtype=torch.uint8), "actions": torch.rand(8, 3),
         "rewards": torch.randn(8), "next_obs": torch.randint(0, 256, (8, 3, 64, 64), generator=g, dtype=torch.uint8),
         "terminated": torch.zeros(8)}
    before = copy.deepcopy(ag.state_dict())
    ag.update(**b)
    after = ag.state_dict()
    prefixes = ["actor.", "actor_target.", "critic.", "critic_encoder.", "critic_encoder_target."]
    prefixes += [] if shared else ["actor_encoder.", "actor_encoder_target."]
    for prefix in prefixes:
        assert any(k.startswith(prefix) and not torch.equal(after[k], before[k]) for k in after), prefix
    opt_params = {id(p) for g in ag.actor_opt.param_groups for p in g["params"]}
    assert not opt_params & {id(p) for p in ag.critic_encoder.parameters()}
    with pytest.raises(ValueError, match="shared encoder"):
        agent(critic_encoder=PerceptionNet(), actor_encoder=PerceptionNet(), shared_encoder=True)


def test_ou_noise_statistics_match_its_parameters():
    theta, mu, sigma = np.array([0.6, 1.0, 1.0]), np.array([0.0, 0.5, -0.1]), np.array([0.3, 0.1, 0.05])
    ou = OUNoise(4000, theta, mu, sigma, 0.02, np.random.default_rng(0))
    for _ in range(2000):
        x = ou.sample()
    np.testing.assert_allclose(x.mean(0), mu, atol=0.02)
    np.testing.assert_allclose(x.std(0), sigma / np.sqrt(2 * theta), rtol=0.08)
    prev = ou.x.copy()
    for _ in range(50):  # 1 s later the correlation is exp(-theta)
        ou.sample()
    corr = [np.corrcoef(prev[:, i], ou.x[:, i])[0, 1] for i in range(3)]
    np.testing.assert_allclose(corr, np.exp(-theta), atol=0.06)


def test_noise_scale_falls_to_a_tenth_over_the_budget_even_an_episode_budget():
    from dirl.learn.rl.collector import noise_decay_steps

    assert noise_scale(1.0, 100, 0) == 1.0 and noise_scale(1.0, 100, 50) == pytest.approx(0.55)
    assert noise_scale(0.3, 100, 10**6) == pytest.approx(0.03)
    episodes_only = from_dict(TrainConfig, {"rl": {"steps": 0, "episodes": 10, "max_episode_steps": 200}})
    assert noise_decay_steps(episodes_only) == 2000  # not one step


def _drive_accumulator(n: int, rewards: list[float], end: str):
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
    obs, act, rew, term, trunc, nxt = _drive_accumulator(1, rewards, "terminated")
    assert rew.tolist() == rewards and nxt[:, 0].tolist() == [1, 2, 3, 4, 5] and term.tolist() == [0, 0, 0, 0, 1]
    obs, act, rew, term, trunc, nxt = _drive_accumulator(3, rewards, "terminated")
    assert obs[:, 0].tolist() == [0, 1, 2, 3, 4] and rew.tolist() == [3, 6, 12, 16, 16]
    assert nxt[:, 0].tolist() == [3, 4, 5, 5, 5] and term.tolist() == [False, False, True, True, True]
    obs, act, rew, term, trunc, nxt = _drive_accumulator(3, rewards, "truncated")
    assert obs[:, 0].tolist() == [0, 1, 2] and trunc.tolist() == [False, False, True] and not term.any()
    assert _drive_accumulator(3, [1.0, 2.0], "truncated") == []
    with pytest.raises(ValueError, match="n_step"):
        NStepAccumulator(0, 0.9, 1)


def test_n_step_returns_are_per_car_when_cars_end_at_different_times():
    """Two cars, n = 2, gamma 0.5: car 0 terminates at its step 1 while car 1 goes on; each
    car's sums use its own rewards only."""
    acc = NStepAccumulator(2, 0.5, num_envs=2)
    o = lambda *v: np.array([[x] for x in v], np.float32)  # noqa: E731
    a = np.zeros((2, 3), np.float32)
    assert acc.add(np.array([0, 1]), o(0, 100), a, np.array([1.0, 10.0]), np.array([False, False]),
                   np.array([False, False]), o(1, 101)) is None
    out = acc.add(np.array([0, 1]), o(1, 101), a, np.array([2.0, 20.0]), np.array([True, False]),
                  np.array([False, False]), o(2, 102))
    obs, _, rew, term, _, nxt = out
    got = {float(x): (float(r), bool(t), float(nx)) for x, r, t, nx in zip(obs[:, 0], rew, term, nxt[:, 0], strict=True)}
    assert got == {0.0: (1 + 0.5 * 2, True, 2.0), 1.0: (2.0, True, 2.0), 100.0: (10 + 0.5 * 20, False, 102.0)}
    out = acc.add(np.array([1]), o(102), a[:1], np.array([40.0]), np.array([False]), np.array([False]), o(103))
    assert out[0][:, 0].tolist() == [101.0] and out[2].tolist() == [20 + 0.5 * 40]


def test_the_options_table_of_the_docs_is_the_config_tree():
    from dirl.learn.config import option_names

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "scripts"))
    import options_table

    assert options_table.documented() == options_table.table(), "run python scripts/options_table.py --write"
    assert len(options_table.table().splitlines()) == 2 + len(option_names())


def test_config_every_option_round_trips_through_toml_and_is_in_help(tmp_path):
    from dirl.learn.config import load_file, option_names, save_file

    names = option_names()
    assert len(names) == len(set(names)) > 40
    cfg = from_dict(TrainConfig, {"run": {"algo": "amddpg", "track": "dirl-spirals", "image_size": [48, 64]},
                                  "il": {"beta0": 0.25}, "rl": {"batch_size": 64, "ou_mu": [0, 0, 0], "noise": 0.5},
                                  "eval": {"tracks": ["dirl-technical"]}})
    save_file(cfg, tmp_path / "c.toml")
    assert load_file(tmp_path / "c.toml") == cfg
    assert load_file(tmp_path / "c.toml").run.image_size == (48, 64)
    save_file(TrainConfig(), tmp_path / "d.toml")
    assert load_file(tmp_path / "d.toml") == TrainConfig()
    out = subprocess.run([sys.executable, "-m", "dirl.train", "--help"], capture_output=True, text=True, timeout=120,
                         env={"COLUMNS": "200", "PATH": ""})
    assert out.returncode == 0, out.stderr
    for name in names:
        flag = "--" + name.replace("_", "-")
        assert flag in out.stdout, flag
    for meta in ("--config", "--quick", "--resume"):
        assert meta in out.stdout


def test_the_main_job_runs_the_defaults_with_its_config_file_over_them():
    from dirl.learn.config import read_file, to_dict

    root = Path(__file__).resolve().parent.parent
    assert "--config configs/main-job.toml" in (root / "scripts" / "main.sh").read_text()
    given = read_file(root / "configs" / "main-job.toml")
    cfg = from_dict(TrainConfig, given)  # every key a current option
    ours, defaults = to_dict(cfg), to_dict(TrainConfig())
    changed = {(s, k) for s in defaults for k in defaults[s] if ours[s][k] != defaults[s][k]}
    assert changed == {(s, k) for s, sec in given.items() for k in sec}
    assert cfg.run.track == "dirl-speedway" and cfg.rl.steps < TrainConfig().rl.steps


@pytest.mark.parametrize("bad, match", [
    ({"run": {"algo": "ppo"}}, "run.algo"), ({"rl": {"bogus": 1}}, "rl.bogus"), ({"rl": {"n_step": 0}}, "rl.n_step"),
    ({"rl": {"ou_theta": [0, 1, 1]}}, "rl.ou_theta"), ({"rl": {"ou_sigma": [0.1, 0.2]}}, "rl.ou_sigma"),
    ({"rl": {"action_repeat": 0}}, "rl.action_repeat"), ({"il": {"affordances": -1.0}}, "il.affordances"),
    ({"rl": {"batch_size": "big"}}, "rl.batch_size"), ({"rl": {"updates_per_step": 0}}, "rl.updates_per_step"),
    ({"run": {"reward": "eq9"}}, "run.reward"), ({"rl": {"steps": 0, "episodes": 0}}, "rl.steps"),
])
def test_bad_options_are_refused_with_their_name(bad, match):
    with pytest.raises(ValueError, match=match.replace(".", r"\.")):
        from_dict(TrainConfig, bad)


def test_the_critic_sees_the_sensors_only_beside_stored_features():
    assert TrainConfig().critic_sees_sensors  # dirl, frozen encoder
    assert from_dict(TrainConfig, {"run": {"algo": "amddpg"}}).critic_sees_sensors
    assert not from_dict(TrainConfig, {"run": {"algo": "ddpg"}}).critic_sees_sensors  # the ring stores images
    assert not from_dict(TrainConfig, {"rl": {"encoder_lr": 1e-4}}).critic_sees_sensors
    assert not from_dict(TrainConfig, {"rl": {"critic_sensors": False}}).critic_sees_sensors
    from dirl.learn.rl.learner import Learner

    ddpg = Learner(from_dict(TrainConfig, {"run": {"algo": "ddpg"}}), None, CPU)
    assert ddpg.stores_images and ddpg.sensor_columns is None


def test_dagger_beta_schedule_is_as_documented():
    from dirl.learn.dagger import beta_for_round

    assert [beta_for_round(0.5, 0.5, k) for k in range(4)] == [1.0, 0.5, 0.25, 0.125]


def test_rounds_rank_by_selection_failures_first_and_checkpoints_by_selection_return_alone():
    from dirl.learn.evaluate import checkpoint_score, selection_score

    tests = [{"selection_failures": 1, "selection_return": 9e4}, {"selection_failures": 0, "selection_return": 5e4},
             {"selection_failures": 0, "selection_return": 6e4}, {"selection_failures": 2, "selection_return": 1e5}]
    assert max(range(4), key=lambda i: selection_score(tests[i])) == 2
    assert max(range(2), key=lambda i: selection_score(tests[i])) == 1
    # An RL checkpoint that fails from one start more but earns more over all of them is kept.
    assert max(range(4), key=lambda i: checkpoint_score(tests[i])) == 3
    assert max(range(3), key=lambda i: checkpoint_score(tests[i])) == 0


def test_dagger_labels_are_the_experts_actions_on_the_states_the_mixture_led_to():
    """beta = 0 with a learner that steers hard left: the cars go where the learner takes them,
    and every stored label is the expert's action for that state, not the executed one (checked
    against a twin env driven with the same executed actions); beta 0.5 mixes about half."""
    from dirl.learn.data import collect, collect_env

    def env():
        return collect_env("dirl-speedway", 2, 0, "eq7", 0.0, 0.7, (32, 32))
    left = lambda images: np.tile(np.array([[1.0, 1.0, 0.0]], np.float32), (len(images), 1))  # noqa: E731
    twin = env()
    images, labels, _, stats = collect(env(), 120, 0.0, left, np.random.default_rng(0))
    assert stats["expert_share"] == 0.0
    obs, _ = twin.observe()
    for t in range(60):
        np.testing.assert_array_equal(labels[2 * t:2 * t + 2], twin.expert_actions())
        np.testing.assert_array_equal(images[2 * t:2 * t + 2], obs["image"])
        obs, *_ = twin.step(left(obs["image"]))
    assert np.abs(labels[-10:, 0] - 1.0).max() > 0.5  # the expert would not have steered hard left
    _, _, _, stats = collect(env(), 400, 0.5, left, np.random.default_rng(0))
    assert 0.4 < stats["expert_share"] < 0.6


def test_dagger_rounds_accumulate_and_the_kept_net_is_the_round_the_rule_picks(tmp_path):
    from dirl.learn.dagger import run_dagger
    from dirl.learn.evaluate import selection_score, training_test

    cfg = from_dict(TrainConfig, {"run": {"image_size": [32, 32]}, "eval": {"lap_seconds": 1.2, "dagger_starts": 3, "seconds": 1.0},
                                  "il": {"labels": 24, "dagger_rounds": 2, "epochs": 1, "num_envs": 2}})
    res = run_dagger(cfg, tmp_path)
    rows = res["rounds"]
    assert len(res["actions"]) == 72 and [r["labels"] for r in rows] == [24, 48, 72]
    assert [r["beta"] for r in rows] == [1.0, 0.5, 0.25] and rows[0]["expert_share"] == 1.0
    scores = [selection_score({k[5:]: v for k, v in r.items() if k.startswith("eval_")}) for r in rows]
    assert res["selected_round"] == max(range(3), key=lambda k: scores[k])
    assert [r["selected"] for r in rows].count(True) == 1
    from dirl.learn.evaluate import net_policy

    again = training_test(net_policy(res["net"]), "dirl-speedway", starts=3, seconds=1.0, line_seconds=1.2, image_size=(32, 32))
    kept = rows[res["selected_round"]]
    assert again["distance_m"] == kept["eval_distance_m"] and again["selection_return"] == kept["eval_selection_return"]
    assert (tmp_path / "il.pt").is_file() and (tmp_path / "dataset.npz").is_file()


def test_affordance_targets_are_the_scaled_clipped_sensors():
    from dirl.learn.data import AFFORDANCES, affordance_targets

    s = np.array([[120.0, 0.1, -0.5, 30.0, 5000.0], [20.0, -4.0, 3.0, 400.0, 1000.0]], np.float32)
    t = affordance_targets(s, ["speedX", "angle", "trackPos", "d1", "rpm"])
    col = {k: i for i, k in enumerate(AFFORDANCES)}
    assert t[0, col["speedX"]] == pytest.approx(1.2) and t[0, col["d1"]] == pytest.approx(0.6)
    assert t[1, col["d1"]] == pytest.approx(2.0) and t[1, col["trackPos"]] == pytest.approx(2.0)
    assert t[1, col["angle"]] == pytest.approx(-np.pi)


def test_the_affordance_head_learns_beside_the_actions_and_round_trips(tmp_path):
    from dirl.learn.dagger import train
    from dirl.learn.split import load_il_checkpoint, save_il_checkpoint

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    level = rng.uniform(0, 1, 256).astype(np.float32)
    images = (rng.uniform(0, 60, (256, 3, 64, 64)) + level[:, None, None, None] * 190).astype(np.uint8)
    targets = np.zeros((256, 4), np.float32)
    targets[:, 0] = level
    actions = rng.uniform(0, 1, (256, 3)).astype(np.float32)
    net, x = ILNet(NetConfig(affordances=4)), torch.from_numpy(images)

    def aff_mse():
        with torch.no_grad():
            return float(((net.affordance(net.perception(x)) - torch.from_numpy(targets)) ** 2).mean())
    before = aff_mse()
    train(net, images, actions, 12, 0, 64, 1e-3, CPU, rng, targets, 1.0)
    assert aff_mse() < 0.3 * before
    with pytest.raises(ValueError, match="affordance targets must be"):
        train(net, images, actions, 1, 0, 64, 1e-3, CPU, rng, targets[:10], 1.0)
    save_il_checkpoint(tmp_path / "il.pt", net, {}, [])
    loaded, ck = load_il_checkpoint(tmp_path / "il.pt")
    with torch.no_grad():
        assert torch.equal(loaded.affordance(loaded.perception(x[:8])), net.affordance(net.perception(x[:8])))
    del ck["affordance"]
    save_checkpoint(tmp_path / "broken.pt", ck)
    with pytest.raises(ValueError, match="no weights for it"):
        load_il_checkpoint(tmp_path / "broken.pt")


def test_the_split_through_il_pt_gives_the_dirl_learner_the_il_policy_bit_for_bit(tmp_path):
    """il.pt -> the IL loader -> the DIRL learner's frozen encoder and actor: its actions on
    images equal the trained IL net's, exactly; a random actor's do not."""
    from dirl.learn.dagger import train
    from dirl.learn.rl.learner import Learner
    from dirl.learn.split import load_il_checkpoint, save_il_checkpoint

    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    net = ILNet()
    images = rng.integers(0, 255, (64, 3, 64, 64), dtype=np.uint8)
    train(net, images, rng.uniform(0, 1, (64, 3)).astype(np.float32), 2, 0, 32, 1e-3, CPU, rng)
    save_il_checkpoint(tmp_path / "il.pt", net, {}, [])
    loaded, _ = load_il_checkpoint(tmp_path / "il.pt")
    x = rng.integers(0, 255, (7, 3, 64, 64), dtype=np.uint8)
    with torch.no_grad():
        want = net(torch.from_numpy(x)).numpy()
    for sensors in (False, True):
        cfg = from_dict(TrainConfig, {"rl": {"critic_sensors": sensors}})
        learner = Learner(cfg, loaded, CPU)
        np.testing.assert_array_equal(learner.act(learner.encode(x)), want)
        np.testing.assert_array_equal(learner.policy()({"image": x}, None), want)
        np.testing.assert_array_equal(learner.actor_copy().act(learner.encode(x)), want)
    rand = Learner(from_dict(TrainConfig, {"run": {"algo": "ddpg-features"}}), loaded, CPU)
    assert not np.allclose(rand.act(rand.encode(x)), want, atol=1e-3)


def test_an_asymmetric_critic_sees_the_sensors_and_the_actor_does_not():
    from dirl.learn.rl.learner import CRITIC_SENSORS, Learner

    torch.manual_seed(0)
    learner = Learner(from_dict(TrainConfig, {"rl": {"critic_sensors": True}}), ILNet(), CPU)
    images = torch.randint(0, 255, (4, 3, 64, 64), dtype=torch.uint8).numpy()
    sensors = np.random.default_rng(0).standard_normal((4, len(dirl.SENSOR_NAMES))).astype(np.float32) * 50
    stored = learner.encode(images, sensors)
    assert stored.shape == (4, 50 + len(CRITIC_SENSORS))
    i = 50 + list(CRITIC_SENSORS).index("speedX")
    np.testing.assert_allclose(stored[:, i], sensors[:, dirl.SENSOR_NAMES.index("speedX")] * 0.01, rtol=1e-6)
    other = stored.copy()
    other[:, 50:] = 0.0
    np.testing.assert_array_equal(learner.act(stored), learner.act(other))
    a = torch.zeros(1, 4, 3)
    q = learner.agent.critic
    assert not torch.allclose(q(torch.from_numpy(stored)[None], a), q(torch.from_numpy(other)[None], a))


def test_the_collectors_copy_of_the_actor_follows_the_learner_after_each_update():
    from dirl.learn.rl.learner import Learner

    learner = Learner(from_dict(TrainConfig, {"run": {"algo": "ddpg-features"}, "rl": {"batch_size": 8}}), ILNet(), CPU)
    copy_ = learner.actor_copy()
    stored = np.random.default_rng(0).standard_normal((8, learner.stored_dim)).astype(np.float32)
    ring = dirl.ReplayRing(64, learner.obs_shape, np.float32, seed=0)
    ring.add_batch(stored, np.random.default_rng(1).random((8, 3), dtype=np.float32), np.ones(8, np.float32) * 50,
                   np.zeros(8, bool), np.zeros(8, bool), stored)
    before = copy_.act(stored)
    for _ in range(5):
        learner.update(ring, train_actor=True)
    assert not np.array_equal(learner.act(stored), before)
    np.testing.assert_array_equal(copy_.act(stored), learner.act(stored))


def test_checkpoints_round_trip_and_detect_corruption(tmp_path):
    net = ILNet()
    p = tmp_path / "ck.pt"
    save_checkpoint(p, {"perception": net.perception.state_dict(), "n": 3})
    assert load_checkpoint(p)["n"] == 3
    p.write_bytes(p.read_bytes()[:100])
    with pytest.raises(CorruptFileError, match="checksum"):
        load_checkpoint(p)


class Evil:
    def __reduce__(self):
        return (exec, ("import pathlib; pathlib.Path('PWNED').write_text('x')",))


def test_a_crafted_pickle_in_a_checkpoint_or_dataset_is_refused(tmp_path, monkeypatch):
    from dirl.learn.storage import save_checked

    monkeypatch.chdir(tmp_path)
    buf = io.BytesIO()
    torch.save({"payload": Evil()}, buf)
    save_checked(tmp_path / "evil.pt", buf.getvalue())  # a valid checksum: the attacker wrote both
    with pytest.raises(CorruptFileError, match="refused"):
        load_checkpoint(tmp_path / "evil.pt")
    buf = io.BytesIO()
    np.savez(buf, images=np.array([Evil()], dtype=object), __meta__=np.frombuffer(b"{}", np.uint8))
    save_checked(tmp_path / "e.npz", buf.getvalue())
    with pytest.raises(CorruptFileError):
        load_dataset(tmp_path / "e.npz")
    assert not (tmp_path / "PWNED").exists()
    p = save_dataset(tmp_path / "d.npz", {"a": np.arange(3)}, {"track": "t"})
    arrays, meta = load_dataset(p)
    assert arrays["a"].tolist() == [0, 1, 2] and meta == {"track": "t"}


def test_a_corrupt_newest_checkpoint_generation_falls_back_to_the_previous_one(tmp_path):
    from dirl.learn.storage import load_generation, save_generation

    def writer(payload):
        return lambda p: open(p, "wb").write(payload)
    logs = []
    assert load_generation(tmp_path, logs.append) is None  # nothing saved yet: a fresh start
    save_generation(tmp_path, {"env_steps": 100}, writer(b"ring at 100"))
    save_generation(tmp_path, {"env_steps": 200}, writer(b"ring at 200"))
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (200, b"ring at 200") and not logs
    (tmp_path / "replay.bin").write_bytes(b"ring at 2")  # torn: generation 100
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (100, b"ring at 100") and "digest" in logs[-1]
    save_generation(tmp_path, {"env_steps": 300}, writer(b"ring at 300"))  # keeps the good previous
    assert load_generation(tmp_path, logs.append)[0]["env_steps"] == 300
    save_generation(tmp_path, {"env_steps": 400}, writer(b"ring at 400"))
    (tmp_path / "latest.pt").write_bytes(b"\x80\x04garbage")
    ck, rb = load_generation(tmp_path, logs.append)
    assert (ck["env_steps"], rb.read_bytes()) == (300, b"ring at 300") and "checksum" in logs[-1]
    (tmp_path / "replay.previous.bin").write_bytes(b"")
    with pytest.raises(CorruptFileError, match="no checkpoint generation"):
        load_generation(tmp_path, logs.append)


def test_pick_device_and_flush_denormals():
    from dirl.learn.nets import flush_denormals

    assert pick_device("cpu").type == "cpu" and pick_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError):
        pick_device("tpu9")
    assert (torch.tensor([1e-39]) * 1.0).item() != 0.0
    try:
        flush_denormals()
        assert (torch.tensor([1e-39]) * 1.0).item() == 0.0
    finally:
        torch.set_flush_denormal(False)


def test_eq7_zones_split_at_the_simulators_reward_constants():
    from dirl.learn.evaluate import ZONE_NAMES, eq7_zones

    assert dirl.REWARD_PARAMS["d_curve"] == 10.0 and dirl.REWARD_PARAMS["d_approach"] == 50.0
    zones = eq7_zones(np.array([0.0, 10.0, 10.01, 50.0, 50.01, 200.0]))
    assert tuple(zones) == ZONE_NAMES
    assert zones["curve"].tolist() == [True, True, False, False, False, False]
    assert zones["approach"].tolist() == [False, False, True, True, False, False]


def test_paired_differences_and_their_bootstrap_interval():
    from dirl.learn.evaluate import paired_difference

    rng = np.random.default_rng(0)
    base = rng.normal(100, 30, 64)
    better = paired_difference(base + 5 + rng.normal(0, 1, 64), base)
    assert better["mean"] == pytest.approx(5, abs=0.5) and better["ci95"][0] > 3 and better["n"] == 64
    same = paired_difference(base + rng.normal(0, 1, 64), base)
    assert same["ci95"][0] < 0 < same["ci95"][1]


def test_the_experiments_verdicts_on_made_up_results():
    """The claims' yes/no from made-up comparisons: DIRL beats IL only where every track's CI
    lies above 0, the mean headroom is >= 0.5 and DIRL fails no more often; a first lap in
    fewer than half the baselines' episodes (or they never lap)."""
    from dirl.learn.experiments import paper_claims

    def row(lo=10.0, head=0.6, fails=0, il_fails=0, line=True, points=4, first=(2,)):
        return {"seeds": [0], "paired": {"mean": lo + 5, "ci95": (lo, lo + 10), "per_seed": [lo + 5]},
                "headroom": [head], "failures": [fails], "il_failures": [il_fails], "line_lap": [line],
                "points": [points], "first_lap_episodes": list(first)}

    def claims(dirl_a, base=(10,), amddpg=(5,)):
        baselines = {"ddpg": base, "amddpg": amddpg}
        cmp = {t: {"per_seed": {}, "rows": {"dirl": dirl_a if t == "a" else row()}
                   | {b: row(first=f) for b, f in baselines.items() if f is not False}} for t in ("a", "b")}
        return [c["holds"] for c in paper_claims(cmp, ["a", "b"])[:3]]
    assert claims(row()) == ["yes", "yes", "yes"]
    assert claims(row(lo=-1.0))[0] == "no" and claims(row(head=0.3))[0] == "no" and claims(row(fails=1))[0] == "no"
    assert claims(row(line=False))[1] == "no" and claims(row(points=3))[1] == "yes" and claims(row(points=2))[1] == "no"
    assert claims(row(), amddpg=(3,))[2] == "no"  # DIRL 2 against 3: not half
    assert claims(row(), base=(None,), amddpg=(None,))[2] == "yes"  # they never lap
    assert claims(row(first=(None,)))[2] == "no"
    # A baseline not run leaves the claim unmeasured against it rather than refuted.
    assert claims(row(), base=False)[2] == "yes against amddpg; ddpg not run"
    assert claims(row(), base=False, amddpg=(3,))[2] == "no"
    assert claims(row(), base=False, amddpg=False)[2] == "not measured"


def test_the_paper_comparison_reads_each_runs_policy_in_new_and_older_run_folders(tmp_path):
    """compare_runs pools the run's policy (best.pt): named `dirl` beside `dirl-final` today,
    `dirl-best` beside `dirl` (the final actor) in run folders written before."""
    import json

    from dirl.learn.experiments import compare_runs

    def ev(returns, fails=0):
        return {"test_returns": list(returns), "test_return": float(np.mean(returns)), "test_failures": fails,
                "start_line_lap": True, "lap_points_lapped": 4}

    def folder(name, evals):
        d = tmp_path / name
        d.mkdir()
        (d / "eval.json").write_text(json.dumps({f"t|{k}": v for k, v in evals.items()}))
        return str(d)

    base = {"il": ev([10.0, 20.0]), "reference": ev([40.0, 50.0])}
    il = {"run_dir": folder("il", base), "baseline": {"t": "il"}, "config": {"run": {"algo": "dagger", "reward": "eq7"}}}
    for name, evals in (("new", {"dirl": ev([20.0, 30.0]), "dirl-final": ev([0.0, 10.0], 2)}),
                        ("older", {"dirl-best": ev([20.0, 30.0]), "dirl": ev([0.0, 10.0], 2)})):
        rl = {"run_dir": folder(name, evals), "config": {"run": {"algo": "dirl", "reward": "eq7"}}, "rl": {}}
        out = compare_runs({(0, "t", "il"): il, (0, "t", "dirl"): rl}, ["t"])["t"]
        row = out["rows"]["dirl"]
        assert row["return"] == [25.0] and row["failures"] == [0] and row["paired"]["mean"] == pytest.approx(10.0), name
        assert out["per_seed"][0]["dirl"]["final"]["test_failures"] == 2, name


def _run_folder(root: Path, name: str, rng, *, reward: str = "eq7", algo: str = "dirl", starts: int = 8) -> Path:
    """A finished run folder's summary.json and eval.json, with random per-start figures."""
    import json

    run = root / name
    run.mkdir()
    ev = {}
    for policy, shift in (("il", 0.0), ("il@k2", -50.0), (algo, 300.0), (f"{algo}-final", 100.0), ("reference", 900.0)):
        ret = rng.normal(1000.0 + shift, 200.0, starts)
        failed = rng.random(starts) < 0.25
        speed = rng.normal(60.0 - shift / 100, 5.0, starts)
        speed[0] = np.nan  # a drive that failed before its first curve
        ev[f"t|{policy}"] = {"test_returns": ret.tolist(), "test_failed": failed.tolist(), "test_return": float(ret.mean()),
                             "test_failures": int(failed.sum()), "start_line_lap": bool(rng.random() < 0.5),
                             "lap_points_lapped": int(rng.integers(0, 5)), "test_speed_curves_kmh": speed.tolist(),
                             "speed_curves_kmh": float(np.nanmean(speed)), "test_abs_trackpos_curves": (speed / 500).tolist(),
                             "abs_trackpos_curves": float(np.nanmean(speed / 500))}
    (run / "eval.json").write_text(json.dumps(ev))
    (run / "summary.json").write_text(json.dumps({"baseline": {"t": "il"}, "config": {"run": {"algo": algo, "reward": reward}}}))
    return run


def test_pooled_runs_average_each_starts_difference_and_pair_a_second_set_run_by_run(tmp_path):
    from dirl.learn import pool as P
    from dirl.learn.evaluate import headroom_captured

    rng = np.random.default_rng(0)
    first = [_run_folder(tmp_path, f"a{i}", rng) for i in range(3)]
    runs = P.load_runs(first)
    (p,) = P.pool(runs).values()
    ev = runs
    per_start = np.mean([r["policy"]["test_returns"] - r["il"]["test_returns"] for r in ev], axis=0)
    assert p["paired"]["mean"] == pytest.approx(per_start.mean())
    assert p["paired"]["ci95"][0] < p["paired"]["mean"] < p["paired"]["ci95"][1]
    assert p["paired"]["per_seed"] == pytest.approx([np.mean(r["policy"]["test_returns"] - r["il"]["test_returns"]) for r in ev])
    assert p["headroom"] == pytest.approx([headroom_captured(r["policy"]["test_return"], r["il"]["test_return"],
                                                             r["reference"]["test_return"]) for r in ev])
    assert p["failures"] == sum(int(r["policy"]["test_failures"]) for r in ev)
    assert p["lapping"] == sum(bool(r["policy"]["start_line_lap"]) and r["policy"]["lap_points_lapped"] >= 3 for r in ev)
    md = P.markdown(P.pool(runs))
    assert P.ci_text(p["paired"]) in md and "a0" in md
    # Against a second set with another reward: no return difference (other units); curve speed
    # per start averaged over the runs where both drives have one.
    second = [_run_folder(tmp_path, f"b{i}", rng, reward="eq6") for i in range(3)]
    (v,) = P.against(runs, P.load_runs(second)).values()
    assert v["rewards"] == ("eq7", "eq6")
    other = P.load_runs(second)
    for which in ("policy", "final"):
        assert "test_returns" not in v[which]
        d = np.stack([a[which]["test_speed_curves_kmh"] - b[which]["test_speed_curves_kmh"]
                      for a, b in zip(runs, other, strict=True)])
        assert v[which]["test_speed_curves_kmh"]["mean"] == pytest.approx(np.nanmean(d[:, 1:], axis=0).mean())
        assert v[which]["test_speed_curves_kmh"]["n"] == 7  # start 0 has no curve speed in any run
    (same,) = P.against(runs, runs[::-1]).values()  # the same reward: the returns compare too
    assert same["policy"]["test_returns"]["mean"] == pytest.approx(
        np.mean([a["policy"]["test_returns"] - b["policy"]["test_returns"] for a, b in zip(runs, runs[::-1], strict=True)]))
    # What does not pool is refused with the reason.
    with pytest.raises(ValueError, match="different rewards"):
        P.pool(runs + other)
    with pytest.raises(ValueError, match="in pairs"):
        P.against(runs, other[:2])
    with pytest.raises(ValueError, match="not a finished dirl.train run folder"):
        P.load_runs([tmp_path])
    # The command line: the tables on stdout, pool.md and pool.json with --out; a clear error otherwise.
    from dirl.learn.experiments import main

    main(["pool", *map(str, first), "--against", *map(str, second), "--out", str(tmp_path / "pooled")])
    assert "## Against the second set" in (tmp_path / "pooled" / "pool.md").read_text()
    assert (tmp_path / "pooled" / "pool.json").is_file()
    for argv in (["pool"], ["pool", str(tmp_path)], ["paper", str(first[0])], ["validate", str(first[0])]):
        with pytest.raises(SystemExit):
            main(argv)
