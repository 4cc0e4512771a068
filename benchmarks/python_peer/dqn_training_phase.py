#!/usr/bin/env python3
"""A plain PyTorch + numpy peer of marl's BM_TrainingPhaseUavbs2x256Prioritized.

The same learner as marl's benchmark (benchmarks/dqn/bench_dqn_update.cc): Double DQN with
per-agent proportional prioritized replay, 4 agents, observation 126, 47 masked actions,
one [256, 256] ReLU MLP per agent held as one batched network, batch 256 per agent, one
gradient update per environment step. It is written the way a competent PyTorch user would
write it (a vectorised numpy sum tree, torch for the networks), so that seconds per 1,000
environment steps can be compared with marl's on the same machine.

The environment is a synthetic stand-in with uavbs's sizes. It costs almost nothing, while
marl's benchmark steps the real uavbs scenario, so the comparison favours this peer.

Usage: dqn_training_phase.py [--threads N] [--steps 1000] [--seed 1] [--json PATH]

entity_training_phase.py is the same learner with general_cpu.toml's entity network; it reuses
the replay, the learner and the timing loop of this file.
"""

import argparse
import json
import math
import os
import platform
import re
import time

import numpy as np
import torch

AGENTS = 4
OBS_DIM = 126
ACTIONS = 47
HORIZON = 60
HIDDEN = (256, 256)

BATCH = 256
CAPACITY = 50_000
WARMUP = 1_000
LEARNING_RATE = 1e-4
GAMMA = 0.99
TAU = 0.01
GRAD_CLIP = 10.0

PER_ALPHA = 0.6
PER_EPSILON = 1e-6
BETA_START, BETA_END = 0.4, 1.0
PLANNED_EPISODES = 1000  # beta reaches BETA_END after this many episodes

# marl's default schedule: linear_rate per episode, start - decay * episodes, floored at end.
EPSILON_START, EPSILON_DECAY, EPSILON_END = 0.7, 0.00035, 0.01

FILL_TRANSITIONS = 1_200  # stored before timing starts, as marl's benchmark does


class SyntheticEnv:
    """uavbs-sized random transitions; never terminates, truncates at HORIZON."""

    def __init__(self, rng):
        self.rng = rng
        self.t = 0

    def _observe(self):
        observations = self.rng.random((AGENTS, OBS_DIM), dtype=np.float32)
        masks = self.rng.random((AGENTS, ACTIONS)) < 0.5
        # Every agent keeps at least one legal action, as the real scenario guarantees.
        masks[np.arange(AGENTS), self.rng.integers(ACTIONS, size=AGENTS)] = True
        return observations, masks

    def reset(self):
        self.t = 0
        return self._observe()

    def step(self, actions):
        del actions  # the stand-in's dynamics ignore the actions
        self.t += 1
        observations, masks = self._observe()
        rewards = self.rng.standard_normal(AGENTS).astype(np.float32)
        return observations, masks, rewards, False, self.t >= HORIZON


class BatchedMlp(torch.nn.Module):
    """AGENTS independent MLPs stored as [members, in, out] weights, run by one baddbmm per layer."""

    def __init__(self, members, widths):
        super().__init__()
        self.weights = torch.nn.ParameterList()
        self.biases = torch.nn.ParameterList()
        for fan_in, fan_out in zip(widths[:-1], widths[1:]):
            # torch.nn.Linear's default initialisation, so each member starts as a Linear stack would.
            bound = 1.0 / math.sqrt(fan_in)
            self.weights.append(torch.nn.Parameter(torch.empty(members, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(torch.nn.Parameter(torch.empty(members, 1, fan_out).uniform_(-bound, bound)))

    def forward(self, x):  # x: [members, batch, in]
        last = len(self.weights) - 1
        for layer, (weight, bias) in enumerate(zip(self.weights, self.biases)):
            x = torch.baddbmm(bias, x, weight)
            if layer != last:
                x = torch.relu_(x)
        return x


class PerAgentSumTrees:
    """One sum tree per agent in a single [agents, 2 * leaves] float64 array (node 1 is the root).

    Every operation handles all agents and a whole batch at once, walking the tree level by
    level with numpy, so no Python loop runs over samples.
    """

    def __init__(self, agents, capacity):
        self.leaves = 1 << (capacity - 1).bit_length()
        self.depth = self.leaves.bit_length() - 1
        self.nodes = np.zeros((agents, 2 * self.leaves))
        # Flat indexing (one offset per agent's row) is cheaper than 2-D fancy indexing.
        self.flat = self.nodes.reshape(-1)
        self.row_offset = (np.arange(agents) * 2 * self.leaves)[:, None]

    def set(self, slots, values):
        """slots, values: [agents, k]. Duplicated slots are fine: parents are recomputed from children."""
        node = slots + self.leaves
        self.flat[self.row_offset + node] = values
        for _ in range(self.depth):
            node = node >> 1
            left = self.row_offset + 2 * node
            self.flat[self.row_offset + node] = self.flat[left] + self.flat[left + 1]

    def total(self):
        return self.nodes[:, 1]

    def leaf_values(self, slots):
        return self.flat[self.row_offset + slots + self.leaves]

    def min_leaf(self, filled):
        # Min over the filled leaves directly: one numpy reduction per update is cheaper than
        # keeping a second (min) tree up to date level by level.
        return self.nodes[:, self.leaves:self.leaves + filled].min(axis=1)

    def find_prefix_sums(self, points):
        """points: [agents, k] prefix sums; returns the leaf each falls in."""
        node = np.ones(points.shape, dtype=np.int64)
        for _ in range(self.depth):
            left_index = self.row_offset + 2 * node
            left = self.flat[left_index]
            right = self.flat[left_index + 1]
            # Going right needs mass there, so a point at or past the total (rounding) lands on
            # the last positive leaf, never on an empty one.
            go_right = (points >= left) & (right > 0.0)
            points = np.where(go_right, points - left, points)
            node = 2 * node + go_right
        return node - self.leaves


class PrioritizedReplay:
    """Ring buffer of joint transitions with per-agent proportional priorities (Schaul et al.)."""

    def __init__(self, capacity, rng, obs_dim, actions):
        self.capacity = capacity
        self.rng = rng
        self.size = 0
        self.position = 0
        self.observations = np.zeros((capacity, AGENTS, obs_dim), dtype=np.float32)
        self.next_observations = np.zeros((capacity, AGENTS, obs_dim), dtype=np.float32)
        self.next_masks = np.zeros((capacity, AGENTS, actions), dtype=bool)
        self.actions = np.zeros((capacity, AGENTS), dtype=np.int64)
        self.rewards = np.zeros((capacity, AGENTS), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.trees = PerAgentSumTrees(AGENTS, capacity)
        self.max_priority = np.ones(AGENTS)  # new transitions enter at each agent's running max
        self.agent_column = np.arange(AGENTS)[:, None]

    def add(self, observations, actions, rewards, next_observations, next_masks, terminated):
        slot = self.position
        self.observations[slot] = observations
        self.next_observations[slot] = next_observations
        self.next_masks[slot] = next_masks
        self.actions[slot] = actions
        self.rewards[slot] = rewards
        self.terminated[slot] = float(terminated)
        self.trees.set(np.full((AGENTS, 1), slot), (self.max_priority ** PER_ALPHA)[:, None])
        self.position = (slot + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch, beta):
        """Each agent draws its own `batch` slots, one per equal-mass stratum of its tree."""
        segment = self.trees.total() / batch
        points = (np.arange(batch) + self.rng.random((AGENTS, batch))) * segment[:, None]
        slots = self.trees.find_prefix_sums(points)  # [agents, batch]
        # w_i = (N P(i))^-beta / max_j w_j = (p_i^alpha / min_j p_j^alpha)^-beta.
        ratio = self.trees.leaf_values(slots) / self.trees.min_leaf(self.size)[:, None]
        weights = (ratio ** -beta).astype(np.float32)
        agent = self.agent_column
        batch_arrays = (
            self.observations[slots, agent],  # [agents, batch, obs]
            self.actions[slots, agent],
            self.rewards[slots, agent],
            self.next_observations[slots, agent],
            self.next_masks[slots, agent],
            self.terminated[slots],
            weights,
        )
        return slots, tuple(torch.from_numpy(array) for array in batch_arrays)

    def update_priorities(self, slots, td_errors):
        priorities = np.abs(td_errors).astype(np.float64) + PER_EPSILON
        self.trees.set(slots, priorities ** PER_ALPHA)
        np.maximum(self.max_priority, priorities.max(axis=1), out=self.max_priority)


class DoubleDqnLearner:
    """make_network() builds one agent-batched Q-network ([AGENTS, rows, obs] -> [AGENTS, rows,
    actions]; every parameter [AGENTS, ...]); the sizes and rates are the benchmark's."""

    def __init__(self, replay_rng, act_rng, make_network, obs_dim=OBS_DIM, actions=ACTIONS, batch=BATCH,
                 capacity=CAPACITY, warmup=WARMUP, learning_rate=LEARNING_RATE, train_every=1,
                 epsilon_decay=EPSILON_DECAY, epsilon_end=EPSILON_END):
        self.online = make_network()
        self.target = make_network()
        self.target.load_state_dict(self.online.state_dict())
        self.target.requires_grad_(False)
        self.parameters = list(self.online.parameters())
        self.optimizer = torch.optim.Adam(self.parameters, lr=learning_rate)
        self.replay = PrioritizedReplay(capacity, replay_rng, obs_dim, actions)
        self.act_rng = act_rng
        self.num_actions, self.batch, self.warmup, self.train_every = actions, batch, warmup, train_every
        self.epsilon_decay, self.epsilon_end = epsilon_decay, epsilon_end
        self.episodes = 0
        self.updates = 0
        self.steps = 0

    def epsilon(self):
        return max(self.epsilon_end, EPSILON_START - self.epsilon_decay * self.episodes)

    def beta(self):
        progress = min(1.0, self.episodes / PLANNED_EPISODES)
        return BETA_START + (BETA_END - BETA_START) * progress

    def act(self, observations, masks):
        explore = self.act_rng.random(AGENTS) < self.epsilon()
        # A uniformly random legal action per agent: the argmax of random keys over the legal set.
        actions = np.where(masks, self.act_rng.random((AGENTS, self.num_actions)), -1.0).argmax(axis=1)
        if not explore.all():  # the network runs only when some agent acts greedily
            with torch.no_grad():
                q = self.online(torch.from_numpy(observations).unsqueeze(1)).squeeze(1).numpy()
            greedy = np.where(masks, q, -np.inf).argmax(axis=1)
            actions = np.where(explore, actions, greedy)
        return actions

    def update(self):
        slots, batch = self.replay.sample(self.batch, self.beta())
        observations, actions, rewards, next_observations, next_masks, terminated, weights = batch

        q_taken = self.online(observations).gather(2, actions.unsqueeze(-1)).squeeze(-1)  # [agents, batch]
        with torch.no_grad():
            # A next state without any legal action counts as all legal.
            legal = next_masks | ~next_masks.any(dim=-1, keepdim=True)
            best = self.online(next_observations).masked_fill(~legal, -math.inf).argmax(dim=-1, keepdim=True)
            next_value = self.target(next_observations).gather(2, best).squeeze(-1)
            targets = rewards + GAMMA * (1.0 - terminated) * next_value
        td = targets - q_taken
        # Each agent's loss is its weighted batch mean; the sum over agents leaves each agent's
        # gradient what its own network alone would get.
        loss = (weights * td.pow(2)).mean(dim=1).sum()

        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        with torch.no_grad():
            # Clip each agent's network by its own gradient norm, as separate networks would be.
            norms = torch.stack([p.grad.pow(2).flatten(1).sum(dim=1) for p in self.parameters]).sum(dim=0).sqrt()
            scale = (GRAD_CLIP / (norms + 1e-6)).clamp_max(1.0)
            for p in self.parameters:
                p.grad.mul_(scale.view(AGENTS, *([1] * (p.dim() - 1))))
        loss_value = loss.item()
        if not math.isfinite(loss_value):
            raise FloatingPointError(f"non-finite loss at update {self.updates + 1}")
        self.optimizer.step()
        with torch.no_grad():
            for target, online in zip(self.target.parameters(), self.parameters):
                target.lerp_(online, TAU)
        self.updates += 1
        self.replay.update_priorities(slots, td.detach().numpy())
        return loss_value


def run_episode(env, learner):
    """One episode of act, store, update; returns (steps, losses of the updates it ran)."""
    observations, masks = env.reset()
    steps, losses = 0, []
    while True:
        actions = learner.act(observations, masks)
        next_observations, next_masks, rewards, terminated, truncated = env.step(actions)
        learner.replay.add(observations, actions, rewards, next_observations, next_masks, terminated)
        steps += 1
        learner.steps += 1
        if learner.replay.size >= learner.warmup and learner.steps % learner.train_every == 0:
            losses.append(learner.update())
        if terminated or truncated:
            break
        observations, masks = next_observations, next_masks
    learner.episodes += 1
    return steps, losses


def blas_description():
    """The BLAS line of torch's build config, and the BLAS library this process actually mapped."""
    match = re.search(r"BLAS_INFO=[^,\s]+", torch.__config__.show())
    info = match.group(0) if match else "BLAS_INFO unknown"
    torch.mm(torch.ones(64, 64), torch.ones(64, 64))  # make sure the BLAS is loaded
    library = None
    try:
        with open("/proc/self/maps") as maps:
            paths = {line.split()[-1] for line in maps if "/" in line}
        candidates = sorted(p for p in paths if any(k in os.path.basename(p) for k in ("blas", "mkl_core")))
        if candidates:
            library = os.path.realpath(candidates[0])
    except OSError:  # not Linux
        pass
    return f"{info}; loaded {library}" if library else info


def measure(description, make_env, make_learner):
    """Parses the command line, fills the replay, times --steps environment steps and reports."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--threads", type=int, default=1, help="torch.set_num_threads (default 1)")
    parser.add_argument("--steps", type=int, default=1000, help="timed environment steps, at least (default 1000)")
    parser.add_argument("--seed", type=int, default=1, help="seeds torch and numpy (default 1)")
    parser.add_argument("--json", metavar="PATH", help="also write the result as JSON to PATH")
    args = parser.parse_args()

    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    env_rng, replay_rng, act_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(args.seed).spawn(3))
    env = make_env(env_rng)
    learner = make_learner(replay_rng, act_rng)

    stored = 0
    while stored < FILL_TRANSITIONS:
        stored += run_episode(env, learner)[0]

    ran, losses = 0, []
    start = time.perf_counter()
    while ran < args.steps:
        steps, episode_losses = run_episode(env, learner)
        ran += steps
        losses += episode_losses
    elapsed = time.perf_counter() - start
    seconds = elapsed * 1000.0 / ran

    print(f"s_per_1000_env_steps={seconds:.4f}")
    if args.json:
        result = {
            "s_per_1000_env_steps": seconds,
            "threads": torch.get_num_threads(),
            "torch_version": torch.__version__,
            "blas": blas_description(),
            "steps": ran,
            "updates": len(losses),
            "final_loss": losses[-1] if losses else None,
            "numpy_version": np.__version__,
            "python_version": platform.python_version(),
            "seed": args.seed,
        }
        with open(args.json, "w") as out:
            json.dump(result, out, indent=2)
            out.write("\n")


def main():
    widths = (OBS_DIM, *HIDDEN, ACTIONS)
    measure(__doc__.split("\n\n")[0], SyntheticEnv,
            lambda replay_rng, act_rng: DoubleDqnLearner(replay_rng, act_rng, lambda: BatchedMlp(AGENTS, widths)))


if __name__ == "__main__":
    main()
