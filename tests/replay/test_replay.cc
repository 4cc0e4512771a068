// Tests of replay storage, segment trees, uniform and prioritised samplers and the buffer that
// ties them together.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <numeric>
#include <vector>

#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/rng.h"
#include "framework/replay/replay_buffer.h"
#include "framework/replay/replay_storage.h"
#include "framework/replay/samplers.h"
#include "framework/replay/segment_tree.h"

namespace marl {
namespace {

constexpr int kAgents = 3;
constexpr int kObs = 4;
constexpr int kActions = 5;
constexpr int kState = 2;

// Owns the arrays of one joint transition whose every value encodes (id, agent, position), so a
// gathered element can be traced back to the slot and agent it came from.
struct OwnedTransition {
  std::vector<float> observations, state, rewards, next_observations, next_state;
  std::vector<std::uint8_t> masks, next_masks;
  std::vector<int> actions;
  bool terminated = false, truncated = false;

  explicit OwnedTransition(int id, int agents = kAgents, int obs = kObs, int actions_count = kActions,
                           int state_dim = kState) {
    for (int a = 0; a < agents; ++a) {
      for (int k = 0; k < obs; ++k) {
        observations.push_back(static_cast<float>(id * 1000 + a * 100 + k));
        next_observations.push_back(static_cast<float>(-(id * 1000 + a * 100 + k)));
      }
      for (int k = 0; k < actions_count; ++k) {
        masks.push_back(static_cast<std::uint8_t>((id + a + k) % 2));
        next_masks.push_back(static_cast<std::uint8_t>((id + a + k + 1) % 2));
      }
      actions.push_back((id + a) % actions_count);
      rewards.push_back(static_cast<float>(id) + 0.25f * static_cast<float>(a));
    }
    for (int k = 0; k < state_dim; ++k) {
      state.push_back(static_cast<float>(id * 10 + k));
      next_state.push_back(static_cast<float>(id * 10 + k + 5));
    }
    terminated = id % 3 == 0;
    truncated = id % 3 == 1;
  }

  TransitionView view() const {
    return TransitionView{observations, masks, state, actions, rewards, next_observations, next_masks,
                          next_state, terminated, truncated};
  }
};

ReplayStorage make_storage(std::size_t capacity) { return ReplayStorage(capacity, kAgents, kObs, kActions, kState); }

// Chi-square statistic of observed counts against expected probabilities.
double chi_square(const std::vector<double>& counts, const std::vector<double>& probabilities) {
  const double total = std::accumulate(counts.begin(), counts.end(), 0.0);
  double statistic = 0.0;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    const double expected = total * probabilities[i];
    statistic += (counts[i] - expected) * (counts[i] - expected) / expected;
  }
  return statistic;
}

// ---------------------------------------------------------------------------------------------
// Storage

TEST(ReplayStorage, AddStoresEveryField) {
  ReplayStorage storage = make_storage(8);
  const OwnedTransition t(7);
  EXPECT_EQ(storage.add(t.view()), 0u);
  EXPECT_EQ(storage.size(), 1u);
  const TransitionView stored = storage.at(0);
  EXPECT_EQ(std::vector<float>(stored.observations.begin(), stored.observations.end()), t.observations);
  EXPECT_EQ(std::vector<float>(stored.next_observations.begin(), stored.next_observations.end()), t.next_observations);
  EXPECT_EQ(std::vector<std::uint8_t>(stored.masks.begin(), stored.masks.end()), t.masks);
  EXPECT_EQ(std::vector<std::uint8_t>(stored.next_masks.begin(), stored.next_masks.end()), t.next_masks);
  EXPECT_EQ(std::vector<float>(stored.state.begin(), stored.state.end()), t.state);
  EXPECT_EQ(std::vector<float>(stored.next_state.begin(), stored.next_state.end()), t.next_state);
  EXPECT_EQ(std::vector<int>(stored.actions.begin(), stored.actions.end()), t.actions);
  EXPECT_EQ(std::vector<float>(stored.rewards.begin(), stored.rewards.end()), t.rewards);
  EXPECT_EQ(stored.terminated, t.terminated);
  EXPECT_EQ(stored.truncated, t.truncated);
}

TEST(ReplayStorage, RingWrapsOverOldest) {
  ReplayStorage storage = make_storage(3);
  std::vector<std::size_t> slots;
  for (int id = 0; id < 5; ++id) slots.push_back(storage.add(OwnedTransition(id).view()));
  EXPECT_EQ(slots, (std::vector<std::size_t>{0, 1, 2, 0, 1}));
  EXPECT_EQ(storage.size(), 3u);
  EXPECT_EQ(storage.capacity(), 3u);
  EXPECT_EQ(storage.next_slot(), 2u);
  EXPECT_EQ(storage.total_added(), 5u);
  EXPECT_EQ(storage.at(0).observations[0], OwnedTransition(3).observations[0]);
  EXPECT_EQ(storage.at(1).observations[0], OwnedTransition(4).observations[0]);
  EXPECT_EQ(storage.at(2).observations[0], OwnedTransition(2).observations[0]);
}

TEST(ReplayStorage, AddRejectsMismatchedTransitions) {
  ReplayStorage storage = make_storage(4);
  OwnedTransition short_obs(1);
  short_obs.observations.pop_back();
  EXPECT_THROW(storage.add(short_obs.view()), Error);
  OwnedTransition bad_action(1);
  bad_action.actions[1] = kActions;
  EXPECT_THROW(storage.add(bad_action.view()), Error);
  OwnedTransition no_state(1);
  no_state.state.clear();
  EXPECT_THROW(storage.add(no_state.view()), Error);
  EXPECT_EQ(storage.size(), 0u);
  EXPECT_THROW(ReplayStorage(0, kAgents, kObs, kActions, kState), Error);
}

TEST(ReplayStorage, GatherTransitionMajor) {
  ReplayStorage storage = make_storage(6);
  for (int id = 0; id < 6; ++id) storage.add(OwnedTransition(id).view());
  const std::vector<std::size_t> slots = {4, 1, 4};
  ReplayBatch batch;
  storage.gather(slots, BatchLayout::kTransitionMajor, batch);
  ASSERT_EQ(batch.observations.size(), 3u * kAgents * kObs);
  for (std::size_t b = 0; b < slots.size(); ++b) {
    const OwnedTransition expected(static_cast<int>(slots[b]));
    for (int a = 0; a < kAgents; ++a) {
      for (int k = 0; k < kObs; ++k) {
        EXPECT_EQ(batch.observations[(b * kAgents + a) * kObs + k], expected.observations[a * kObs + k]);
        EXPECT_EQ(batch.next_observations[(b * kAgents + a) * kObs + k], expected.next_observations[a * kObs + k]);
      }
      for (int k = 0; k < kActions; ++k)
        EXPECT_EQ(batch.next_masks[(b * kAgents + a) * kActions + k], expected.next_masks[a * kActions + k]);
      EXPECT_EQ(batch.actions[b * kAgents + a], expected.actions[a]);
      EXPECT_EQ(batch.rewards[b * kAgents + a], expected.rewards[a]);
    }
    for (int k = 0; k < kState; ++k) EXPECT_EQ(batch.next_state[b * kState + k], expected.next_state[k]);
    EXPECT_EQ(batch.terminated[b], expected.terminated ? 1.0f : 0.0f);
    EXPECT_EQ(batch.truncated[b], expected.truncated ? 1.0f : 0.0f);
  }
}

TEST(ReplayStorage, GatherAgentMajor) {
  ReplayStorage storage = make_storage(6);
  for (int id = 0; id < 6; ++id) storage.add(OwnedTransition(id).view());
  const std::vector<std::size_t> slots = {2, 5};
  ReplayBatch batch;
  storage.gather(slots, BatchLayout::kAgentMajor, batch);
  const std::size_t batch_size = slots.size();
  for (int a = 0; a < kAgents; ++a) {
    for (std::size_t b = 0; b < batch_size; ++b) {
      const OwnedTransition expected(static_cast<int>(slots[b]));
      for (int k = 0; k < kObs; ++k)
        EXPECT_EQ(batch.observations[(a * batch_size + b) * kObs + k], expected.observations[a * kObs + k]);
      for (int k = 0; k < kActions; ++k)
        EXPECT_EQ(batch.masks[(a * batch_size + b) * kActions + k], expected.masks[a * kActions + k]);
      EXPECT_EQ(batch.actions[a * batch_size + b], expected.actions[a]);
      EXPECT_EQ(batch.rewards[a * batch_size + b], expected.rewards[a]);
    }
  }
  for (std::size_t b = 0; b < batch_size; ++b)
    for (int k = 0; k < kState; ++k) EXPECT_EQ(batch.state[b * kState + k], OwnedTransition(static_cast<int>(slots[b])).state[k]);
}

TEST(ReplayStorage, GatherWithOneIndexGroupPerAgent) {
  ReplayStorage storage = make_storage(6);
  for (int id = 0; id < 6; ++id) storage.add(OwnedTransition(id).view());
  // Agent 0 reads slots {0, 1}, agent 1 {2, 3}, agent 2 {4, 5}.
  const std::vector<std::size_t> slots = {0, 1, 2, 3, 4, 5};
  const GatherIndices indices{slots, 2, kAgents};
  for (const BatchLayout layout : {BatchLayout::kAgentMajor, BatchLayout::kTransitionMajor}) {
    ReplayBatch batch;
    storage.gather(indices, layout, batch);
    for (int a = 0; a < kAgents; ++a) {
      for (std::size_t b = 0; b < 2; ++b) {
        const OwnedTransition expected(static_cast<int>(slots[a * 2 + b]));
        const std::size_t row = layout == BatchLayout::kAgentMajor ? a * 2 + b : b * kAgents + a;
        EXPECT_EQ(batch.observations[row * kObs], expected.observations[a * kObs]);
        EXPECT_EQ(batch.actions[row], expected.actions[a]);
        // Per-transition fields follow the index groups: [groups, batch].
        EXPECT_EQ(batch.terminated[a * 2 + b], expected.terminated ? 1.0f : 0.0f);
        EXPECT_EQ(batch.state[(a * 2 + b) * kState], expected.state[0]);
      }
    }
  }
}

TEST(ReplayStorage, GatherRejectsBadIndicesAndBuffers) {
  ReplayStorage storage = make_storage(6);
  for (int id = 0; id < 3; ++id) storage.add(OwnedTransition(id).view());
  ReplayBatch batch;
  const std::vector<std::size_t> unfilled = {0, 3};
  EXPECT_THROW(storage.gather(unfilled, BatchLayout::kTransitionMajor, batch), Error);
  const std::vector<std::size_t> slots = {0, 1};
  std::vector<float> too_small(2 * kAgents * kObs - 1);
  EXPECT_THROW(storage.gather_observations(GatherIndices{slots, 2, 1}, BatchLayout::kAgentMajor, too_small), Error);
  EXPECT_THROW(storage.gather(GatherIndices{slots, 1, 2}, BatchLayout::kAgentMajor, batch), Error);
}

TEST(ReplayStorage, StatelessEnvironmentStoresNoState) {
  ReplayStorage storage(4, 2, 3, 2, 0);
  const OwnedTransition t(1, 2, 3, 2, 0);
  storage.add(t.view());
  ReplayBatch batch;
  const std::vector<std::size_t> slots = {0};
  storage.gather(slots, BatchLayout::kTransitionMajor, batch);
  EXPECT_TRUE(batch.state.empty());
  EXPECT_EQ(batch.observations, t.observations);
}

// ---------------------------------------------------------------------------------------------
// Segment trees

TEST(SumTree, TotalsAndUpdatesWithNonPowerOfTwoCapacity) {
  SumTree tree(5);
  EXPECT_EQ(tree.total(), 0.0);
  for (std::size_t i = 0; i < 5; ++i) tree.set(i, static_cast<double>(i + 1));
  EXPECT_DOUBLE_EQ(tree.total(), 15.0);
  tree.set(2, 10.0);
  EXPECT_DOUBLE_EQ(tree.total(), 22.0);
  EXPECT_DOUBLE_EQ(tree.get(2), 10.0);
  tree.set(2, 0.0);
  EXPECT_DOUBLE_EQ(tree.total(), 12.0);
  EXPECT_THROW(tree.set(5, 1.0), Error);
  EXPECT_THROW(tree.set(0, -1.0), Error);
  EXPECT_THROW(tree.set(0, std::nan("")), Error);
}

TEST(SumTree, FindPrefixSumBoundaries) {
  SumTree tree(6);
  const std::vector<double> values = {1.0, 0.0, 2.0, 3.0, 0.0, 0.5};
  for (std::size_t i = 0; i < values.size(); ++i) tree.set(i, values[i]);
  EXPECT_EQ(tree.find_prefix_sum(0.0), 0u);
  EXPECT_EQ(tree.find_prefix_sum(0.999), 0u);
  EXPECT_EQ(tree.find_prefix_sum(1.0), 2u);  // leaf 1 has no mass
  EXPECT_EQ(tree.find_prefix_sum(2.999), 2u);
  EXPECT_EQ(tree.find_prefix_sum(3.0), 3u);
  EXPECT_EQ(tree.find_prefix_sum(5.999), 3u);
  EXPECT_EQ(tree.find_prefix_sum(6.0), 5u);
  // At or past the total, and below zero, the search clamps to a leaf that has mass.
  EXPECT_EQ(tree.find_prefix_sum(6.5), 5u);
  EXPECT_EQ(tree.find_prefix_sum(100.0), 5u);
  EXPECT_EQ(tree.find_prefix_sum(-1.0), 0u);
}

TEST(SumTree, SamplingFrequenciesFollowValues) {
  // Ten leaves (not a power of two) with values 1..10; 200k uniform prefix sums. With 9 degrees
  // of freedom the chi-square statistic exceeds 27.88 with probability 0.001.
  constexpr std::size_t kLeaves = 10;
  SumTree tree(kLeaves);
  std::vector<double> probabilities(kLeaves);
  for (std::size_t i = 0; i < kLeaves; ++i) {
    tree.set(i, static_cast<double>(i + 1));
    probabilities[i] = static_cast<double>(i + 1) / 55.0;
  }
  Rng rng(12345);
  std::vector<double> counts(kLeaves, 0.0);
  for (int draw = 0; draw < 200000; ++draw) counts[tree.find_prefix_sum(rng.uniform() * tree.total())] += 1.0;
  EXPECT_LT(chi_square(counts, probabilities), 27.88);
}

TEST(SumTree, UpdatesChangeSamplingFrequencies) {
  SumTree tree(3);
  tree.set(0, 1.0);
  tree.set(1, 1.0);
  tree.set(2, 1.0);
  tree.set(1, 8.0);  // now 1/10, 8/10, 1/10
  Rng rng(7);
  std::vector<double> counts(3, 0.0);
  for (int draw = 0; draw < 100000; ++draw) counts[tree.find_prefix_sum(rng.uniform() * tree.total())] += 1.0;
  EXPECT_LT(chi_square(counts, {0.1, 0.8, 0.1}), 13.82);  // 2 dof, p = 0.001
}

TEST(MinTree, TracksMinimumThroughUpdates) {
  MinTree tree(7);
  EXPECT_EQ(tree.min(), MinTree::kEmpty);
  tree.set(3, 5.0);
  EXPECT_DOUBLE_EQ(tree.min(), 5.0);
  tree.set(6, 2.0);
  EXPECT_DOUBLE_EQ(tree.min(), 2.0);
  tree.set(0, 4.0);
  EXPECT_DOUBLE_EQ(tree.min(), 2.0);
  tree.set(6, 9.0);  // raising the minimum leaf exposes the next smallest
  EXPECT_DOUBLE_EQ(tree.min(), 4.0);
  EXPECT_DOUBLE_EQ(tree.get(6), 9.0);
  EXPECT_THROW(tree.set(7, 1.0), Error);
  tree.clear();
  EXPECT_EQ(tree.min(), MinTree::kEmpty);
}

// ---------------------------------------------------------------------------------------------
// Samplers

TEST(UniformSampler, DrawsInRangeWithUnitWeights) {
  UniformSampler sampler;
  Rng rng(3);
  SampledIndices out;
  std::vector<double> counts(7, 0.0);
  for (int round = 0; round < 2000; ++round) {
    sampler.sample(7, 64, rng, 0.4, out);
    ASSERT_EQ(out.slots.size(), 64u);
    for (std::size_t i = 0; i < out.slots.size(); ++i) {
      ASSERT_LT(out.slots[i], 7u);
      counts[out.slots[i]] += 1.0;
      EXPECT_EQ(out.weights[i], 1.0f);
    }
  }
  EXPECT_LT(chi_square(counts, std::vector<double>(7, 1.0 / 7.0)), 22.46);  // 6 dof, p = 0.001
  EXPECT_THROW(sampler.sample(0, 4, rng, 1.0, out), Error);
}

PrioritizedConfig config_with(PriorityMode mode, double alpha = 0.6, double epsilon = 1e-6) {
  PrioritizedConfig config;
  config.mode = mode;
  config.alpha = alpha;
  config.epsilon = epsilon;
  return config;
}

TEST(PrioritizedSampler, ImportanceWeightsMatchHandComputation) {
  // Four slots with TD errors 1, 2, 3, 4; epsilon 0, alpha 0.5, beta 0.4.
  const double alpha = 0.5, beta = 0.4;
  PrioritizedSampler sampler(4, 1, config_with(PriorityMode::kSharedMax, alpha, 0.0));
  for (std::size_t slot = 0; slot < 4; ++slot) sampler.on_add(slot);
  const std::vector<std::size_t> slots = {0, 1, 2, 3};
  const std::vector<float> td = {1.0f, -2.0f, 3.0f, -4.0f};
  sampler.update_priorities(0, slots, td);

  // By hand: P(i) = |td_i|^a / sum, w_i = (N P(i))^-b / max_j (N P(j))^-b.
  std::vector<double> probability(4), weight(4);
  double sum = 0.0;
  for (int i = 0; i < 4; ++i) sum += std::pow(i + 1.0, alpha);
  double max_weight = 0.0;
  for (int i = 0; i < 4; ++i) {
    probability[i] = std::pow(i + 1.0, alpha) / sum;
    weight[i] = std::pow(4.0 * probability[i], -beta);
    max_weight = std::max(max_weight, weight[i]);
  }
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(sampler.probability(0, i), probability[i], 1e-12);
    EXPECT_NEAR(sampler.priority(0, i), i + 1.0, 1e-12);
  }

  Rng rng(99);
  SampledIndices out;
  sampler.sample(4, 256, rng, beta, out);
  ASSERT_EQ(out.groups, 1u);
  for (std::size_t i = 0; i < out.slots.size(); ++i)
    EXPECT_NEAR(out.weights[i], weight[out.slots[i]] / max_weight, 1e-6) << "slot " << out.slots[i];
  // The smallest priority always gets weight 1; beta 0 gives all-ones.
  sampler.sample(4, 16, rng, 0.0, out);
  for (const float w : out.weights) EXPECT_FLOAT_EQ(w, 1.0f);
}

TEST(PrioritizedSampler, StratifiedSamplingFrequenciesFollowPriorities) {
  constexpr std::size_t kCapacity = 12;  // not a power of two
  const double alpha = 0.7;
  PrioritizedSampler sampler(kCapacity, 1, config_with(PriorityMode::kSharedMax, alpha, 0.0));
  std::vector<std::size_t> slots(kCapacity);
  std::vector<float> td(kCapacity);
  for (std::size_t i = 0; i < kCapacity; ++i) {
    sampler.on_add(i);
    slots[i] = i;
    td[i] = static_cast<float>(0.5 + static_cast<double>(i % 5));
  }
  sampler.update_priorities(0, slots, td);
  std::vector<double> probabilities(kCapacity);
  double sum = 0.0;
  for (std::size_t i = 0; i < kCapacity; ++i) sum += std::pow(td[i], alpha);
  for (std::size_t i = 0; i < kCapacity; ++i) probabilities[i] = std::pow(td[i], alpha) / sum;

  Rng rng(2024);
  SampledIndices out;
  std::vector<double> counts(kCapacity, 0.0);
  for (int round = 0; round < 2000; ++round) {
    sampler.sample(kCapacity, 32, rng, 0.5, out);
    for (const std::size_t slot : out.slots) counts[slot] += 1.0;
  }
  EXPECT_LT(chi_square(counts, probabilities), 31.26);  // 11 dof, p = 0.001
}

TEST(PrioritizedSampler, StratificationCoversEqualPrioritiesOncePerSegment) {
  PrioritizedSampler sampler(8, 1);
  for (std::size_t i = 0; i < 8; ++i) sampler.on_add(i);
  Rng rng(5);
  SampledIndices out;
  sampler.sample(8, 8, rng, 1.0, out);
  EXPECT_EQ(out.slots, (std::vector<std::size_t>{0, 1, 2, 3, 4, 5, 6, 7}));
}

// Per agent, each group's weights are normalised by that group's own smallest priority
// (w_i = (p_i^alpha / min_k p_k^alpha)^-beta within the group). The two agents' minima differ
// (1 and 0.25), so a weight normalised by another group's minimum shows. alpha 0.5, beta 0.5:
// w_i = (p_i / p_min)^-0.25, worked by hand:
//   agent 0, p = {1, 16, 81}:  ratios {1, 16, 81}  -> w = {1, 1/2, 1/3}
//   agent 1, p = {4, 1, 0.25}: ratios {16, 4, 1}   -> w = {1/2, 1/sqrt(2), 1}
// and P(i) = sqrt(p_i) / sum: agent 0 {1, 4, 9} / 14, agent 1 {2, 1, 0.5} / 3.5.
TEST(PrioritizedSampler, PerAgentWeightsAreNormalisedByEachAgentsOwnMinimum) {
  PrioritizedSampler sampler(3, 2, config_with(PriorityMode::kPerAgent, 0.5, 0.0));
  for (std::size_t slot = 0; slot < 3; ++slot) sampler.on_add(slot);
  const std::vector<std::size_t> slots = {0, 1, 2};
  const std::vector<float> agent0_td = {1.0f, -16.0f, 81.0f};
  const std::vector<float> agent1_td = {-4.0f, 1.0f, 0.25f};
  sampler.update_priorities(0, slots, agent0_td);
  sampler.update_priorities(1, slots, agent1_td);

  const double expected_probability[2][3] = {{1.0 / 14, 4.0 / 14, 9.0 / 14}, {2.0 / 3.5, 1.0 / 3.5, 0.5 / 3.5}};
  const double expected_weight[2][3] = {{1.0, 0.5, 1.0 / 3.0}, {0.5, 1.0 / std::sqrt(2.0), 1.0}};
  for (std::size_t g = 0; g < 2; ++g)
    for (std::size_t slot = 0; slot < 3; ++slot)
      EXPECT_NEAR(sampler.probability(g, slot), expected_probability[g][slot], 1e-12) << g << " " << slot;

  Rng rng(21);
  SampledIndices out;
  sampler.sample(3, 300, rng, 0.5, out);
  ASSERT_EQ(out.groups, 2u);
  for (std::size_t g = 0; g < 2; ++g) {
    std::vector<int> seen(3, 0);
    const auto group_slots = out.group_slots(g);
    const auto group_weights = out.group_weights(g);
    for (std::size_t i = 0; i < group_slots.size(); ++i) {
      ++seen[group_slots[i]];
      EXPECT_NEAR(group_weights[i], expected_weight[g][group_slots[i]], 1e-6) << "agent " << g << " slot " << group_slots[i];
    }
    for (std::size_t slot = 0; slot < 3; ++slot) EXPECT_GT(seen[slot], 0) << "agent " << g << " never drew slot " << slot;
  }
}

// initial_max_priority is what the first transitions get, and stays the floor of the maximum
// until a larger |TD error| + epsilon is seen (alpha 1, epsilon 0: P(i) = p_i / sum p).
TEST(PrioritizedSampler, TheFirstTransitionsGetTheInitialMaximumPriority) {
  PrioritizedConfig config = config_with(PriorityMode::kSharedMax, 1.0, 0.0);
  config.initial_max_priority = 2.5;
  PrioritizedSampler sampler(4, 1, config);
  sampler.on_add(0);
  sampler.on_add(1);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 0), 2.5);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 1), 2.5);
  EXPECT_DOUBLE_EQ(sampler.max_priority(0), 2.5);
  // A smaller TD error lowers the slot's priority but not the maximum.
  sampler.update_priorities(0, std::vector<std::size_t>{0}, std::vector<float>{1.0f});
  sampler.on_add(2);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 2), 2.5);
  EXPECT_DOUBLE_EQ(sampler.probability(0, 2), 2.5 / (1.0 + 2.5 + 2.5));
  // A larger one raises it: the next transition gets 4.
  sampler.update_priorities(0, std::vector<std::size_t>{1}, std::vector<float>{-4.0f});
  sampler.on_add(3);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 3), 4.0);
  EXPECT_DOUBLE_EQ(sampler.sum_tree(0).total(), 1.0 + 4.0 + 2.5 + 4.0);
}

TEST(PrioritizedSampler, NewTransitionsGetMaximumPriority) {
  PrioritizedSampler sampler(4, 1, config_with(PriorityMode::kSharedMax, 0.6, 0.01));
  sampler.on_add(0);
  sampler.on_add(1);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 0), 1.0);  // initial maximum
  const std::vector<std::size_t> slots = {0, 1};
  const std::vector<float> td = {5.0f, 0.5f};
  sampler.update_priorities(0, slots, td);
  EXPECT_DOUBLE_EQ(sampler.max_priority(0), 5.01);
  sampler.on_add(2);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 2), 5.01);
  // Lowering the priorities later does not lower the maximum new transitions get.
  const std::vector<float> small = {0.1f, 0.1f};
  sampler.update_priorities(0, slots, small);
  sampler.on_add(3);
  EXPECT_DOUBLE_EQ(sampler.priority(0, 3), 5.01);
  EXPECT_NEAR(sampler.min_tree(0).min(), std::pow(0.1 + 0.01, 0.6), 1e-7);
}

TEST(PrioritizedSampler, OverwrittenSlotGetsMaximumPriorityThroughBuffer) {
  PrioritizedReplayBuffer buffer(make_storage(2), PrioritizedSampler(2, kAgents, config_with(PriorityMode::kSharedMax, 1.0, 0.0)));
  buffer.add(OwnedTransition(0).view());
  buffer.add(OwnedTransition(1).view());
  const std::vector<std::size_t> slots = {0, 1};
  const std::vector<float> td = {0.25f, 3.0f};
  buffer.update_priorities(0, slots, td);
  EXPECT_DOUBLE_EQ(buffer.sampler().priority(0, 0), 0.25);
  // The ring wraps onto slot 0: its old low priority is replaced by the maximum, 3.
  EXPECT_EQ(buffer.add(OwnedTransition(2).view()), 0u);
  EXPECT_DOUBLE_EQ(buffer.sampler().priority(0, 0), 3.0);
  EXPECT_DOUBLE_EQ(buffer.sampler().sum_tree(0).total(), 6.0);
}

TEST(PrioritizedSampler, PerAgentMaxAndMeanPriorities) {
  // Two transitions, three agents; TD errors agent-major [agent, slot].
  const std::vector<std::size_t> slots = {0, 1};
  const std::vector<float> td = {1.0f, -6.0f,   // agent 0
                                 -3.0f, 2.0f,   // agent 1
                                 2.0f, 1.0f};   // agent 2
  const double eps = 1e-6;

  PrioritizedSampler max_sampler(4, kAgents, config_with(PriorityMode::kSharedMax, 0.6, eps));
  PrioritizedSampler mean_sampler(4, kAgents, config_with(PriorityMode::kSharedMean, 0.6, eps));
  PrioritizedSampler agent_sampler(4, kAgents, config_with(PriorityMode::kPerAgent, 0.6, eps));
  for (auto* sampler : {&max_sampler, &mean_sampler, &agent_sampler}) {
    sampler->on_add(0);
    sampler->on_add(1);
  }
  max_sampler.update_priorities(0, slots, td);
  EXPECT_NEAR(max_sampler.priority(0, 0), 3.0 + eps, 1e-12);
  EXPECT_NEAR(max_sampler.priority(0, 1), 6.0 + eps, 1e-12);

  mean_sampler.update_priorities(0, slots, td);
  EXPECT_NEAR(mean_sampler.priority(0, 0), 2.0 + eps, 1e-12);
  EXPECT_NEAR(mean_sampler.priority(0, 1), 3.0 + eps, 1e-12);
  // An already joint TD error (one per slot) is used as it is.
  const std::vector<float> joint = {0.5f, -0.75f};
  mean_sampler.update_priorities(0, slots, joint);
  EXPECT_NEAR(mean_sampler.priority(0, 1), 0.75 + eps, 1e-12);
  EXPECT_THROW(mean_sampler.update_priorities(1, slots, joint), Error);  // only group 0 when shared

  ASSERT_EQ(agent_sampler.groups(), static_cast<std::size_t>(kAgents));
  for (int a = 0; a < kAgents; ++a) {
    const std::span<const float> agent_td(td.data() + a * 2, 2);
    agent_sampler.update_priorities(a, slots, agent_td);
  }
  for (int a = 0; a < kAgents; ++a)
    for (std::size_t s = 0; s < 2; ++s)
      EXPECT_NEAR(agent_sampler.priority(a, s), std::abs(td[a * 2 + s]) + eps, 1e-12);
  // Per agent, a TD error list of the wrong length is refused.
  EXPECT_THROW(agent_sampler.update_priorities(0, slots, td), Error);

  // Each agent draws its own batch from its own tree: agent 0's mass is mostly on slot 1 and
  // agent 1's mostly on slot 0.
  Rng rng(11);
  SampledIndices out;
  agent_sampler.sample(2, 1000, rng, 1.0, out);
  ASSERT_EQ(out.groups, static_cast<std::size_t>(kAgents));
  ASSERT_EQ(out.slots.size(), 1000u * kAgents);
  const auto share_of_slot1 = [&](std::size_t agent) {
    const auto group = out.group_slots(agent);
    return static_cast<double>(std::count(group.begin(), group.end(), 1u)) / 1000.0;
  };
  const auto expected_share = [](double p0, double p1) {
    return std::pow(p1, 0.6) / (std::pow(p0, 0.6) + std::pow(p1, 0.6));
  };
  EXPECT_NEAR(share_of_slot1(0), expected_share(1.0, 6.0), 0.01);
  EXPECT_NEAR(share_of_slot1(1), expected_share(3.0, 2.0), 0.01);
  EXPECT_NEAR(share_of_slot1(2), expected_share(2.0, 1.0), 0.01);
}

TEST(PrioritizedSampler, RejectsInvalidUse) {
  EXPECT_THROW(PrioritizedSampler(0, 1), Error);
  EXPECT_THROW(PrioritizedSampler(4, 0), Error);
  EXPECT_THROW(PrioritizedSampler(4, 1, config_with(PriorityMode::kSharedMax, -1.0)), Error);
  PrioritizedSampler sampler(4, 1);
  Rng rng(1);
  SampledIndices out;
  EXPECT_THROW(sampler.sample(0, 4, rng, 1.0, out), Error);
  sampler.on_add(0);
  EXPECT_THROW(sampler.sample(2, 4, rng, 1.0, out), Error);  // storage and sampler disagree
  const std::vector<std::size_t> unfilled = {1};
  const std::vector<float> td = {1.0f};
  EXPECT_THROW(sampler.update_priorities(0, unfilled, td), Error);
  const std::vector<std::size_t> filled = {0};
  const std::vector<float> nan_td = {std::nanf("")};
  EXPECT_THROW(sampler.update_priorities(0, filled, nan_td), Error);
  EXPECT_EQ(parse_priority_mode("per_agent"), PriorityMode::kPerAgent);
  EXPECT_EQ(parse_priority_mode("mean"), PriorityMode::kSharedMean);
  EXPECT_THROW(parse_priority_mode("median"), Error);
}

// ---------------------------------------------------------------------------------------------
// Buffers, save and load

TEST(ReplayBuffer, UniformSampleAndGather) {
  UniformReplayBuffer buffer(make_storage(16));
  for (int id = 0; id < 10; ++id) buffer.add(OwnedTransition(id).view());
  Rng rng(8);
  SampledIndices indices;
  ReplayBatch batch;
  buffer.sample(32, rng, BatchLayout::kAgentMajor, indices, batch);
  ASSERT_EQ(indices.slots.size(), 32u);
  for (std::size_t b = 0; b < 32; ++b) {
    ASSERT_LT(indices.slots[b], 10u);
    EXPECT_EQ(batch.rewards[b], OwnedTransition(static_cast<int>(indices.slots[b])).rewards[0]);
  }
  EXPECT_THROW(PrioritizedReplayBuffer(make_storage(8), PrioritizedSampler(4, kAgents)), Error);
  EXPECT_THROW(PrioritizedReplayBuffer(make_storage(8), PrioritizedSampler(8, kAgents + 1)), Error);
}

template <typename Buffer>
std::vector<std::uint8_t> saved(const Buffer& buffer) {
  BinaryWriter writer;
  buffer.save(writer);
  return writer.take();
}

TEST(ReplayBuffer, PrioritizedSaveLoadRoundTrip) {
  const PrioritizedConfig config = config_with(PriorityMode::kPerAgent, 0.6, 1e-3);
  PrioritizedReplayBuffer original(make_storage(5), PrioritizedSampler(5, kAgents, config));
  for (int id = 0; id < 7; ++id) original.add(OwnedTransition(id).view());  // wraps
  const std::vector<std::size_t> slots = {1, 3, 4};
  const std::vector<float> td = {0.5f, 2.0f, 7.0f};
  original.update_priorities(2, slots, td);
  const std::vector<std::uint8_t> bytes = saved(original);

  PrioritizedReplayBuffer restored(make_storage(5), PrioritizedSampler(5, kAgents, config));
  BinaryReader reader(bytes, "test");
  restored.load(reader);
  reader.expect_end();
  EXPECT_EQ(restored.size(), original.size());
  EXPECT_EQ(restored.storage().next_slot(), original.storage().next_slot());
  EXPECT_EQ(restored.storage().total_added(), 7u);
  for (std::size_t slot = 0; slot < 5; ++slot) {
    EXPECT_EQ(restored.storage().at(slot).observations[5], original.storage().at(slot).observations[5]);
    EXPECT_EQ(restored.storage().at(slot).terminated, original.storage().at(slot).terminated);
    for (std::size_t g = 0; g < kAgents; ++g)
      EXPECT_DOUBLE_EQ(restored.sampler().priority(g, slot), original.sampler().priority(g, slot));
  }
  for (std::size_t g = 0; g < kAgents; ++g) {
    EXPECT_DOUBLE_EQ(restored.sampler().max_priority(g), original.sampler().max_priority(g));
    EXPECT_DOUBLE_EQ(restored.sampler().sum_tree(g).total(), original.sampler().sum_tree(g).total());
    EXPECT_DOUBLE_EQ(restored.sampler().min_tree(g).min(), original.sampler().min_tree(g).min());
  }
  // The same generator state draws the same batch from both.
  Rng rng_a(77), rng_b(77);
  SampledIndices a, b;
  original.sample(64, rng_a, a, 0.4);
  restored.sample(64, rng_b, b, 0.4);
  EXPECT_EQ(a.slots, b.slots);
  EXPECT_EQ(a.weights, b.weights);
  // Saving the restored buffer gives the same bytes.
  EXPECT_EQ(saved(restored), bytes);
}

TEST(ReplayBuffer, UniformSaveLoadRoundTripOfPartlyFilledStorage) {
  UniformReplayBuffer original(make_storage(8));
  for (int id = 0; id < 3; ++id) original.add(OwnedTransition(id).view());
  const std::vector<std::uint8_t> bytes = saved(original);
  UniformReplayBuffer restored(make_storage(8));
  BinaryReader reader(bytes, "test");
  restored.load(reader);
  EXPECT_EQ(restored.size(), 3u);
  EXPECT_EQ(restored.storage().next_slot(), 3u);
  // Adding continues where the original left off.
  EXPECT_EQ(restored.add(OwnedTransition(3).view()), 3u);
}

TEST(ReplayBuffer, LoadRefusesTruncatedArchives) {
  PrioritizedReplayBuffer original(make_storage(4), PrioritizedSampler(4, kAgents));
  for (int id = 0; id < 3; ++id) original.add(OwnedTransition(id).view());
  const std::vector<std::uint8_t> bytes = saved(original);
  // Every proper prefix is refused with marl::Error (never a crash or a silent partial load).
  for (std::size_t length = 0; length < bytes.size(); ++length) {
    PrioritizedReplayBuffer target(make_storage(4), PrioritizedSampler(4, kAgents));
    BinaryReader reader(std::span<const std::uint8_t>(bytes.data(), length), "truncated");
    EXPECT_THROW(target.load(reader), Error) << "prefix of " << length << " bytes";
  }
}

// A learner that never reads the global state (DQN, VDN) drops it: nothing of it is stored,
// gathered or saved, every other field is, and a checkpoint that kept it still loads.
TEST(ReplayStorage, ADroppedStateIsNeitherStoredNorSavedAndACheckpointThatKeptItLoads) {
  EnvSpec spec;
  spec.num_agents = kAgents;
  spec.obs_dim = kObs;
  spec.num_actions = kActions;
  spec.state_dim = kState;
  ReplayStorage kept(4, spec), dropped(4, spec, GlobalState::kDropped);
  EXPECT_EQ(kept.state_dim(), kState);
  EXPECT_EQ(dropped.state_dim(), 0);
  for (int id = 0; id < 3; ++id) {
    kept.add(OwnedTransition(id).view());
    dropped.add(OwnedTransition(id).view());  // the transition's state is there, and ignored
  }
  const std::vector<std::size_t> slots = {2, 0};
  ReplayBatch from_kept, from_dropped;
  kept.gather(slots, BatchLayout::kAgentMajor, from_kept);
  dropped.gather(slots, BatchLayout::kAgentMajor, from_dropped);
  EXPECT_TRUE(from_dropped.state.empty());
  EXPECT_TRUE(from_dropped.next_state.empty());
  EXPECT_EQ(from_kept.state.size(), slots.size() * kState);
  EXPECT_EQ(from_dropped.observations, from_kept.observations);
  EXPECT_EQ(from_dropped.next_observations, from_kept.next_observations);
  EXPECT_EQ(from_dropped.masks, from_kept.masks);
  EXPECT_EQ(from_dropped.actions, from_kept.actions);
  EXPECT_EQ(from_dropped.rewards, from_kept.rewards);
  // The dropped state's checkpoint is smaller by exactly the two state arrays.
  const std::vector<std::uint8_t> kept_bytes = saved(UniformReplayBuffer(ReplayStorage(kept)));
  const std::vector<std::uint8_t> dropped_bytes = saved(UniformReplayBuffer(ReplayStorage(dropped)));
  EXPECT_EQ(kept_bytes.size() - dropped_bytes.size(), 2 * 3 * kState * sizeof(float));
  // A storage that drops the state reads the kept one's checkpoint (skipping the state) and then
  // saves what it would have saved itself; one that keeps it refuses a checkpoint without it.
  UniformReplayBuffer reader_of_kept(ReplayStorage(4, spec, GlobalState::kDropped));
  BinaryReader reader(kept_bytes, "kept");
  reader_of_kept.load(reader);
  EXPECT_EQ(saved(reader_of_kept), dropped_bytes);
  UniformReplayBuffer keeper(ReplayStorage(4, spec));
  BinaryReader dropped_reader(dropped_bytes, "dropped");
  EXPECT_THROW(keeper.load(dropped_reader), Error);
}

TEST(ReplayBuffer, LoadRefusesMismatchedDimensions) {
  UniformReplayBuffer original(make_storage(4));
  original.add(OwnedTransition(0).view());
  const std::vector<std::uint8_t> bytes = saved(original);
  const auto try_load = [&](ReplayStorage storage) {
    UniformReplayBuffer target(std::move(storage));
    BinaryReader reader(bytes, "mismatch");
    target.load(reader);
  };
  EXPECT_THROW(try_load(ReplayStorage(5, kAgents, kObs, kActions, kState)), Error);
  EXPECT_THROW(try_load(ReplayStorage(4, kAgents + 1, kObs, kActions, kState)), Error);
  EXPECT_THROW(try_load(ReplayStorage(4, kAgents, kObs + 1, kActions, kState)), Error);
  EXPECT_THROW(try_load(ReplayStorage(4, kAgents, kObs, kActions - 1, kState)), Error);
  EXPECT_THROW(try_load(ReplayStorage(4, kAgents, kObs, kActions, 0)), Error);
  try {
    try_load(ReplayStorage(4, kAgents, kObs + 1, kActions, kState));
  } catch (const Error& error) {
    EXPECT_NE(std::string(error.what()).find("obs_dim"), std::string::npos) << error.what();
  }
  // A prioritised sampler refuses a checkpoint with another mode.
  PrioritizedSampler max_sampler(4, kAgents, config_with(PriorityMode::kSharedMax));
  max_sampler.on_add(0);
  BinaryWriter writer;
  max_sampler.save(writer);
  PrioritizedSampler agent_sampler(4, kAgents, config_with(PriorityMode::kPerAgent));
  BinaryReader reader(writer.bytes(), "mode");
  EXPECT_THROW(agent_sampler.load(reader), Error);
}

TEST(ReplayBuffer, SamplerLoadRebuildsTreesWithCurrentAlpha) {
  PrioritizedSampler original(3, 1, config_with(PriorityMode::kSharedMax, 0.6, 0.0));
  for (std::size_t i = 0; i < 3; ++i) original.on_add(i);
  const std::vector<std::size_t> slots = {0, 1, 2};
  const std::vector<float> td = {1.0f, 4.0f, 9.0f};
  original.update_priorities(0, slots, td);
  BinaryWriter writer;
  original.save(writer);
  PrioritizedSampler restored(3, 1, config_with(PriorityMode::kSharedMax, 0.5, 0.0));
  BinaryReader reader(writer.bytes(), "alpha");
  restored.load(reader);
  EXPECT_NEAR(restored.sum_tree(0).total(), 1.0 + 2.0 + 3.0, 1e-12);
  EXPECT_NEAR(restored.min_tree(0).min(), 1.0, 1e-12);
}

}  // namespace
}  // namespace marl
