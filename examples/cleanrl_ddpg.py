"""DDPG on dirl's sensors, one file in CleanRL's style (ddpg_continuous_action.py), on the
native batched env of `gymnasium.make_vec` and dirl's replay ring.

    python examples/cleanrl_ddpg.py --total-timesteps 100000 --num-envs 8

The vector env resets in gymnasium's NEXT_STEP mode: the step that ends a car's episode
returns its final observation; the car's next step returns its reset observation and ignores
the action, so that step is not a transition and is not stored.
"""
from __future__ import annotations

import random
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import tyro
from torch.utils.tensorboard import SummaryWriter

import dirl  # registers the dirl/ ids


@dataclass
class Args:
    exp_name: str = "cleanrl_ddpg"
    """the name of this experiment (runs/<env>__<exp_name>__<seed>__<time>)"""
    env_id: str = "dirl/Speedway-v0"
    """the gymnasium id (dirl/Speedway-v0, dirl/Technical-v0, dirl/Spirals-v0, dirl/Track-v0)"""
    seed: int = 1
    """seed of the experiment (env, networks, noise)"""
    torch_deterministic: bool = True
    """if toggled, `torch.backends.cudnn.deterministic=True`"""
    cuda: bool = True
    """if toggled, cuda will be used when available"""
    num_envs: int = 8
    """cars stepped together by the native batched env"""
    total_timesteps: int = 100_000
    """total env steps (all cars together)"""
    learning_rate: float = 3e-4
    """the learning rate of both optimisers"""
    buffer_size: int = 200_000
    """the replay ring's capacity (transitions plus episode starts)"""
    gamma: float = 0.99
    """the discount factor gamma"""
    tau: float = 0.005
    """target smoothing coefficient"""
    batch_size: int = 256
    """the batch size of sample from the replay ring"""
    exploration_noise: float = 0.1
    """the scale of the Gaussian exploration noise (in half-ranges of each action)"""
    learning_starts: int = 5_000
    """env steps before learning starts (random actions until then)"""
    policy_frequency: int = 2
    """the frequency of training the policy (delayed)"""
    reward_scale: float = 0.01
    """rewards are multiplied by this (dirl's rewards are in km/h-sized units)"""


class QNetwork(nn.Module):
    def __init__(self, obs_dim: int, act_dim: int):
        super().__init__()
        self.fc1, self.fc2, self.fc3 = nn.Linear(obs_dim + act_dim, 256), nn.Linear(256, 256), nn.Linear(256, 1)

    def forward(self, x, a):
        x = F.relu(self.fc1(torch.cat([x, a], 1)))
        return self.fc3(F.relu(self.fc2(x)))


class Actor(nn.Module):
    def __init__(self, obs_dim: int, space: gym.spaces.Box):
        super().__init__()
        self.fc1, self.fc2, self.fc_mu = nn.Linear(obs_dim, 256), nn.Linear(256, 256), nn.Linear(256, space.shape[0])
        self.register_buffer("action_scale", torch.tensor((space.high - space.low) / 2.0, dtype=torch.float32))
        self.register_buffer("action_bias", torch.tensor((space.high + space.low) / 2.0, dtype=torch.float32))

    def forward(self, x):
        x = F.relu(self.fc2(F.relu(self.fc1(x))))
        return torch.tanh(self.fc_mu(x)) * self.action_scale + self.action_bias


def main(args: Args) -> dict:
    run_name = f"{args.env_id.replace('/', '_')}__{args.exp_name}__{args.seed}__{int(time.time())}"
    writer = SummaryWriter(f"runs/{run_name}")
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.backends.cudnn.deterministic = args.torch_deterministic
    device = torch.device("cuda" if torch.cuda.is_available() and args.cuda else "cpu")

    # env setup: sensors only, flattened, normalised with running statistics
    envs = gym.make_vec(args.env_id, num_envs=args.num_envs, image=False, seed=args.seed)
    envs = gym.wrappers.vector.NormalizeObservation(gym.wrappers.vector.FlattenObservation(envs))
    obs_dim, space = envs.single_observation_space.shape[0], envs.single_action_space
    actor, qf1 = Actor(obs_dim, space).to(device), QNetwork(obs_dim, space.shape[0]).to(device)
    target_actor, qf1_target = Actor(obs_dim, space).to(device), QNetwork(obs_dim, space.shape[0]).to(device)
    target_actor.load_state_dict(actor.state_dict())
    qf1_target.load_state_dict(qf1.state_dict())
    q_optimizer = torch.optim.Adam(qf1.parameters(), lr=args.learning_rate)
    actor_optimizer = torch.optim.Adam(actor.parameters(), lr=args.learning_rate)
    rb = dirl.ReplayRing(args.buffer_size, (obs_dim,), np.float32, action_dim=space.shape[0], seed=args.seed)

    obs, _ = envs.reset(seed=args.seed)
    autoreset = np.zeros(args.num_envs, dtype=bool)  # cars whose next step is their reset step
    episode_return, returns, losses = np.zeros(args.num_envs), [], {}
    start_time, global_step, iteration = time.time(), 0, 0
    while global_step < args.total_timesteps:
        iteration += 1
        if global_step < args.learning_starts:
            actions = envs.action_space.sample()
        else:
            with torch.no_grad():
                actions = actor(torch.as_tensor(obs, device=device)).cpu().numpy()
                actions += np.random.normal(0, actor.action_scale.cpu().numpy() * args.exploration_noise, actions.shape)
                actions = actions.clip(space.low, space.high).astype(np.float32)
        next_obs, rewards, terminations, truncations, _ = envs.step(actions)
        global_step += args.num_envs

        # store the transitions, but not the reset steps (NEXT_STEP autoreset)
        keep = ~autoreset
        if keep.any():
            rb.add_batch(obs[keep], actions[keep], (rewards[keep] * args.reward_scale).astype(np.float32),
                         terminations[keep], truncations[keep], next_obs[keep])
        episode_return[keep] += rewards[keep]
        done = keep & (terminations | truncations)
        for i in np.flatnonzero(done):
            returns.append(episode_return[i])
            writer.add_scalar("charts/episodic_return", episode_return[i], global_step)
            episode_return[i] = 0.0
        autoreset = terminations | truncations
        obs = next_obs

        # training
        if global_step > args.learning_starts:
            data = {k: torch.as_tensor(v, device=device) for k, v in rb.sample(args.batch_size).items()}
            with torch.no_grad():
                next_q = qf1_target(data["next_obs"], target_actor(data["next_obs"])).view(-1)
                target = data["rewards"] + (1 - data["terminated"].float()) * args.gamma * next_q
            qf1_a_values = qf1(data["obs"], data["actions"]).view(-1)
            qf1_loss = F.mse_loss(qf1_a_values, target)
            q_optimizer.zero_grad()
            qf1_loss.backward()
            q_optimizer.step()

            if iteration % args.policy_frequency == 0:
                actor_loss = -qf1(data["obs"], actor(data["obs"])).mean()
                actor_optimizer.zero_grad()
                actor_loss.backward()
                actor_optimizer.step()
                # update the target networks
                with torch.no_grad():
                    for net, target_net in ((actor, target_actor), (qf1, qf1_target)):
                        torch._foreach_lerp_(list(target_net.parameters()), list(net.parameters()), args.tau)
                losses = {"qf1_loss": qf1_loss.item(), "actor_loss": actor_loss.item()}

            if iteration % 100 == 0:
                for k, v in losses.items():
                    writer.add_scalar(f"losses/{k}", v, global_step)
                sps = int(global_step / (time.time() - start_time))
                print(f"step {global_step}: SPS {sps}, mean return {np.mean(returns[-10:]) if returns else float('nan'):.0f}")
                writer.add_scalar("charts/SPS", sps, global_step)
    envs.close()
    writer.close()
    return {"steps": global_step, "episodes": len(returns), "losses": losses,
            "sps": global_step / (time.time() - start_time)}


if __name__ == "__main__":
    print(main(tyro.cli(Args)))
