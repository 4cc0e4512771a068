"""A tiny Double DQN in PyTorch that learns marl's climbing game through the Python bindings.

    python python/examples/dqn_matrix_game.py --seed 1

The learner is the user's own (torch from their environment; marlcpp itself never loads
libtorch): one Q-network shared by the two agents, with a one-hot agent id, trained on
transitions from a VectorEnv of 8 copies, epsilon-greedy over the legal actions. On the climbing
game (Claus & Boutilier, 1998) independent learners settle at a safe joint action worth 5 or more
(the (2, 2) equilibrium is 5: agent 0's row means under uniform play favour row 2, and once it
plays row 2 column 2 is best; some seeds find 6 or the (1, 1) equilibrium, 7), short of the
optimum 11 that needs coordination. Uniformly random play scores -3.4 on average.
python/tests/test_dqn_example.py checks that it reaches 5 on three seeds.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

import marlcpp


class QNetwork(torch.nn.Module):
    def __init__(self, obs_dim: int, num_agents: int, num_actions: int, hidden: int = 32):
        super().__init__()
        self.num_agents = num_agents
        self.layers = torch.nn.Sequential(
            torch.nn.Linear(obs_dim + num_agents, hidden), torch.nn.ReLU(),
            torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
            torch.nn.Linear(hidden, num_actions))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        """(..., agents, obs_dim) -> Q-values (..., agents, actions)."""
        ids = torch.eye(self.num_agents).expand(*observations.shape[:-1], self.num_agents)
        return self.layers(torch.cat([observations, ids], dim=-1))


def masked(q: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
    return q.masked_fill(masks == 0, -1e9)


def train_dqn(seed: int, steps: int = 300, num_envs: int = 8, batch_size: int = 64, gamma: float = 0.9):
    """Trains for `steps` vector steps; returns the greedy joint action's return and the network."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    vec = marlcpp.VectorEnv("matrix_game", num_envs, num_threads=1, terminal=True)
    spec = vec.scenario_spec
    agents, actions_n, obs_dim = spec["num_agents"], spec["num_actions"], spec["obs_dim"]
    online, target = QNetwork(obs_dim, agents, actions_n), QNetwork(obs_dim, agents, actions_n)
    target.load_state_dict(online.state_dict())
    optimizer = torch.optim.Adam(online.parameters(), lr=1e-3)
    capacity = steps * num_envs
    buffer = {
        "obs": np.zeros((capacity, agents, obs_dim), np.float32),
        "mask": np.zeros((capacity, agents, actions_n), np.int8),
        "action": np.zeros((capacity, agents), np.int64),
        "reward": np.zeros((capacity, agents), np.float32),
        "next_obs": np.zeros((capacity, agents, obs_dim), np.float32),
        "next_mask": np.zeros((capacity, agents, actions_n), np.int8),
        "terminated": np.zeros(capacity, np.float32),
    }
    size = 0
    obs, _ = vec.reset(seed=seed * 1000)
    for step in range(steps):
        epsilon = max(0.05, 1.0 - step / (0.6 * steps))
        with torch.no_grad():
            q = masked(online(torch.from_numpy(obs["observation"])), torch.from_numpy(obs["action_mask"]))
        greedy = q.argmax(-1).numpy()
        noise = np.where(obs["action_mask"] == 1, rng.random(obs["action_mask"].shape), -1.0)
        explore = rng.random(greedy.shape) < epsilon
        actions = np.where(explore, noise.argmax(-1), greedy)
        next_obs, rewards, terminated, truncated, infos = vec.step(actions)
        # A copy whose episode ended was reset: its transition ends in the final observation.
        ended = terminated | truncated
        final_obs, final_mask = next_obs["observation"].copy(), next_obs["action_mask"].copy()
        if ended.any():
            final_obs[ended] = infos["final_observation"]["observation"][ended]
            final_mask[ended] = infos["final_observation"]["action_mask"][ended]
        rows = slice(size, size + num_envs)
        buffer["obs"][rows], buffer["mask"][rows] = obs["observation"], obs["action_mask"]
        buffer["action"][rows], buffer["reward"][rows] = actions, rewards
        buffer["next_obs"][rows], buffer["next_mask"][rows] = final_obs, final_mask
        buffer["terminated"][rows] = terminated
        size += num_envs
        obs = next_obs

        batch = rng.integers(0, size, min(batch_size, size))
        b = {key: torch.from_numpy(value[batch]) for key, value in buffer.items()}
        with torch.no_grad():  # Double DQN: the online network picks, the target network evaluates
            best = masked(online(b["next_obs"]), b["next_mask"]).argmax(-1, keepdim=True)
            next_value = target(b["next_obs"]).gather(-1, best).squeeze(-1)
            y = b["reward"] + gamma * (1.0 - b["terminated"])[:, None] * next_value
        q_taken = online(b["obs"]).gather(-1, b["action"][..., None]).squeeze(-1)
        loss = torch.nn.functional.smooth_l1_loss(q_taken, y)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            for p, t in zip(online.parameters(), target.parameters()):
                t.mul_(0.99).add_(0.01 * p)
    return greedy_return(online), online


def greedy_return(network: QNetwork) -> float:
    """One greedy episode through a ParallelEnv: the mean return per agent."""
    env = marlcpp.make_env("matrix_game", terminal=True)
    obs, _ = env.reset(seed=0)
    total = 0.0
    while env.agents:
        observations = torch.from_numpy(np.stack([obs[a]["observation"] for a in env.possible_agents]))
        masks = torch.from_numpy(np.stack([obs[a]["action_mask"] for a in env.possible_agents]))
        with torch.no_grad():
            choice = masked(network(observations), masks).argmax(-1)
        obs, rewards, _, _, _ = env.step(dict(zip(env.possible_agents, choice.tolist())))
        total += float(np.mean(list(rewards.values())))
    return total


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", type=int, default=300)
    arguments = parser.parse_args()
    result, _ = train_dqn(arguments.seed, arguments.steps)
    print(f"greedy return after {arguments.steps} vector steps: {result:.2f} (random play: -3.44; equilibrium: 5)")
