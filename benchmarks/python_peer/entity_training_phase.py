#!/usr/bin/env python3
"""A plain PyTorch + numpy peer of marl's BM_TrainingPhaseGeneralCpu: the entity network.

The learner of configs/uavbs/general_cpu.toml at N = 40 user slots (benchmarks/dqn/
bench_dqn_update.cc): Double DQN with per-agent proportional prioritized replay, 4 agents,
batch 64, one update every 2 environment steps, learning rate 5e-4, each agent's Q-network the
entity network of framework/nn/entity_network.h written the way a PyTorch user would write it:

    own     = relu(W_own own_features)                       6 -> 64
    h_i     = relu(W_ent x_i)                                 21 -> 64, every user slot
    summary = [own, masked mean_i h_i, masked max_i h_i]      192
    Q_fixed = MLP([summary]) -> 7 moves                       192 -> 64 -> 64 -> 7
    Q_i     = MLP([summary, h_i]) -> associate with user i    256 -> 64 -> 64 -> 1

The observation has general_cpu's layout at N = 40 (846 values: 6 own features, 21 features per
user slot at their offsets and strides, presence the sixth); 47 actions (7 moves, 40
associations). The environment is a synthetic stand-in of those sizes with every slot present:
it costs almost nothing, while marl's benchmark steps the real uavbs scenario, so the comparison
favours this peer. The replay, the learner and the timing loop are dqn_training_phase.py's.

Usage: entity_training_phase.py [--threads N] [--steps 1000] [--seed 1] [--json PATH]
"""

import math

import numpy as np
import torch

import dqn_training_phase as peer

SLOTS = 40
OBS_DIM = 846
FIXED_ACTIONS = 7
ACTIONS = FIXED_ACTIONS + SLOTS
EMBED = 64
HEAD = (64, 64)
OWN_INDICES = list(range(6))
# general_cpu's 21 per-slot features (marlcpp.make_env(config="configs/uavbs/general_cpu.toml")
# .scenario_spec["entities"]): (offset of slot 0, stride), in marl's order.
ENTITY_FEATURES = [(6, 3), (7, 3), (8, 3), (126, 1), (166, 1), (206, 5), (207, 5), (208, 5), (209, 5), (210, 5),
                   (406, 1), (446, 6), (447, 6), (448, 6), (449, 6), (450, 6), (451, 6), (686, 4), (687, 4),
                   (688, 4), (689, 4)]
PRESENCE_FEATURE = 5

BATCH = 64
CAPACITY = 20_000
WARMUP = 500
LEARNING_RATE = 5e-4
TRAIN_EVERY = 2
EPSILON_DECAY, EPSILON_END = 0.00113, 0.02  # general_cpu.toml's schedule


class SyntheticEntityEnv(peer.SyntheticEnv):
    """general_cpu-sized random transitions; every user slot present."""

    def _observe(self):
        observations = self.rng.random((peer.AGENTS, OBS_DIM), dtype=np.float32)
        offset, stride = ENTITY_FEATURES[PRESENCE_FEATURE]
        observations[:, offset:offset + stride * SLOTS:stride] = 1.0
        masks = self.rng.random((peer.AGENTS, ACTIONS)) < 0.5
        masks[np.arange(peer.AGENTS), self.rng.integers(ACTIONS, size=peer.AGENTS)] = True
        return observations, masks


class EntityQNetwork(torch.nn.Module):
    """One entity network per agent, every layer a peer.BatchedMlp over the agents."""

    def __init__(self):
        super().__init__()
        self.own_encoder = peer.BatchedMlp(peer.AGENTS, (len(OWN_INDICES), EMBED))
        self.entity_encoder = peer.BatchedMlp(peer.AGENTS, (len(ENTITY_FEATURES), EMBED))
        self.fixed_head = peer.BatchedMlp(peer.AGENTS, (3 * EMBED, *HEAD, FIXED_ACTIONS))
        self.value_head = peer.BatchedMlp(peer.AGENTS, (4 * EMBED, *HEAD, 1))
        # observation index of (slot, feature), gathered once per pass
        index = [[offset + slot * stride for offset, stride in ENTITY_FEATURES] for slot in range(SLOTS)]
        self.register_buffer("entity_index", torch.tensor(index).reshape(-1), persistent=False)
        self.register_buffer("own_index", torch.tensor(OWN_INDICES), persistent=False)

    def forward(self, x):  # x: [agents, rows, OBS_DIM] -> [agents, rows, ACTIONS]
        agents, rows = x.shape[:2]
        own = torch.relu_(self.own_encoder(x.index_select(2, self.own_index)))
        entities = x.index_select(2, self.entity_index).reshape(agents, rows * SLOTS, len(ENTITY_FEATURES))
        h = torch.relu_(self.entity_encoder(entities)).reshape(agents, rows, SLOTS, EMBED)
        present = entities.reshape(agents, rows, SLOTS, -1)[..., PRESENCE_FEATURE] != 0
        weight = present.unsqueeze(-1).to(h.dtype)
        count = weight.sum(dim=2)
        mean = (h * weight).sum(dim=2) / count.clamp_min(1.0)
        largest = h.masked_fill(~present.unsqueeze(-1), -math.inf).amax(dim=2)
        largest = torch.where(count > 0, largest, torch.zeros_like(largest))
        summary = torch.cat([own, mean, largest], dim=-1)  # [agents, rows, 192]
        q_fixed = self.fixed_head(summary)
        pairs = torch.cat([summary.unsqueeze(2).expand(agents, rows, SLOTS, 3 * EMBED), h], dim=-1)
        q_entities = self.value_head(pairs.reshape(agents, rows * SLOTS, 4 * EMBED)).reshape(agents, rows, SLOTS)
        return torch.cat([q_fixed, q_entities], dim=-1)


def main():
    peer.measure(__doc__.split("\n\n")[0], SyntheticEntityEnv,
                 lambda replay_rng, act_rng: peer.DoubleDqnLearner(
                     replay_rng, act_rng, EntityQNetwork, obs_dim=OBS_DIM, actions=ACTIONS, batch=BATCH,
                     capacity=CAPACITY, warmup=WARMUP, learning_rate=LEARNING_RATE, train_every=TRAIN_EVERY,
                     epsilon_decay=EPSILON_DECAY, epsilon_end=EPSILON_END))


if __name__ == "__main__":
    main()
