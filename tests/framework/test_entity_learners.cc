// The entity network through every registered algorithm that declares network.kind: built on a
// scenario that declares entities, its greedy choice follows the entities when their slots are
// reordered, an empty slot never changes what it does, it updates, and a scenario without
// entities is refused with a message naming the key. Algorithms added later are checked by
// declaring the key, as the conformance tests check every scenario.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numeric>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

std::vector<std::string> entity_algorithms() {
  std::vector<std::string> names;
  for (const auto& [name, info] : registries().algorithms.entries())
    for (const auto& spec : info.params)
      if (spec.key == "network.kind") names.push_back(name);
  return names;
}

config::Params algo_params(const AlgorithmInfo& info, const std::vector<std::string>& sets) {
  config::Table table;
  config::apply_overrides(table, sets);
  return config::validate_section("algo", info.params, table);
}

// `sets` entries whose key the algorithm does not declare are left out (small replays for the
// replay learners, one environment copy for PPO).
std::unique_ptr<Learner> make_entity_learner(const std::string& name, const EnvSpec& spec,
                                             const std::vector<std::string>& wanted = {}) {
  const AlgorithmInfo& info = registries().algorithms.get(name);
  std::vector<std::string> sets{"network.kind=\"entity\""};
  for (const std::string& set : wanted)
    for (const auto& param : info.params)
      if (set.substr(0, set.find('=')) == param.key) sets.push_back(set);
  LearnerContext context;
  context.seed = 3;
  context.total_episodes = 10;
  return info.make(spec, algo_params(info, sets), context);
}

// task_allocation: 2 agents, 5 tasks, every task an entity and action j claims task j.
std::unique_ptr<MultiAgentEnv> task_env() {
  const ScenarioInfo& info = registries().scenarios.get("task_allocation");
  config::Table table;
  config::apply_overrides(table, {"agents=2", "tasks=5", "bundle_size=3"});
  return info.make(validate_scenario_table(info, table), 1);
}

TEST(EntityLearners, EveryQLearnerAndActorDeclaresTheKey) {
  const auto names = entity_algorithms();
  for (const char* expected : {"dqn", "vdn", "qmix", "iac", "ippo", "mappo", "maddpg"})
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
}

TEST(EntityLearners, GreedyActionsFollowTheEntitiesWhenTheirSlotsAreReordered) {
  auto env = task_env();
  const EnvSpec& spec = env->spec();
  const EntitySet& tasks = *spec.entities;
  const std::vector<int> order{2, 4, 0, 1, 3};  // new slot i holds old slot order[i]
  for (const std::string& name : entity_algorithms()) {
    SCOPED_TRACE(name);
    auto learner = make_entity_learner(name, spec);
    for (std::uint64_t seed = 0; seed < 5; ++seed) {
      const StepView view = env->reset(seed);
      std::vector<float> observations(view.observations.begin(), view.observations.end());
      std::vector<std::uint8_t> masks(view.action_masks.begin(), view.action_masks.end());
      std::vector<float> permuted = observations;
      std::vector<std::uint8_t> permuted_masks = masks;
      for (int agent = 0; agent < spec.num_agents; ++agent) {
        float* row = permuted.data() + agent * spec.obs_dim;
        const float* original = observations.data() + agent * spec.obs_dim;
        for (int slot = 0; slot < tasks.max_count; ++slot) {
          for (int f = 0; f < tasks.feature_count(); ++f)
            row[tasks.observation_index(slot, f)] = original[tasks.observation_index(order[slot], f)];
          permuted_masks[agent * spec.num_actions + tasks.first_action + slot] =
              masks[agent * spec.num_actions + tasks.first_action + order[slot]];
        }
      }
      StepView reordered = view;
      reordered.observations = permuted;
      reordered.action_masks = permuted_masks;
      reordered.state = {};
      StepView original = view;
      original.state = {};
      std::vector<int> actions(spec.num_agents), actions_reordered(spec.num_agents);
      Rng rng(1), rng_reordered(1);
      learner->act(original, ActMode::Greedy, rng, actions);
      learner->act(reordered, ActMode::Greedy, rng_reordered, actions_reordered);
      for (int agent = 0; agent < spec.num_agents; ++agent) {
        const int a = actions[agent], b = actions_reordered[agent];
        if (a < tasks.first_action || a >= tasks.first_action + tasks.max_count) {
          EXPECT_EQ(b, a) << "agent " << agent << ", a fixed action";
        } else {
          ASSERT_GE(b, tasks.first_action);
          EXPECT_EQ(order[b - tasks.first_action], a - tasks.first_action) << "agent " << agent;
        }
      }
    }
  }
}

TEST(EntityLearners, UpdateAndCheckpointWithTheEntityNetwork) {
  auto env = task_env();
  const EnvSpec& spec = env->spec();
  for (const std::string& name : entity_algorithms()) {
    SCOPED_TRACE(name);
    const std::vector<std::string> small{"replay.warmup=8", "batch_size=4", "num_envs=1", "update_every=3"};
    auto learner = make_entity_learner(name, spec, small);
    Rng rng(2);
    std::vector<int> actions(spec.num_agents);
    int updates = 0;
    for (std::uint64_t episode = 0; episode < 6; ++episode) {
      StepView view = env->reset(episode);
      while (true) {
        const std::vector<float> observations(view.observations.begin(), view.observations.end());
        const std::vector<std::uint8_t> masks(view.action_masks.begin(), view.action_masks.end());
        const std::vector<float> state(view.state.begin(), view.state.end());
        learner->act(view, ActMode::Explore, rng, actions);
        const StepView next = env->step(actions);
        TransitionView transition;
        transition.observations = observations;
        transition.masks = masks;
        transition.state = state;
        transition.actions = actions;
        transition.rewards = next.rewards;
        transition.next_observations = next.observations;
        transition.next_masks = next.action_masks;
        transition.next_state = next.state;
        transition.terminated = next.terminated;
        transition.truncated = next.truncated;
        learner->observe(transition);
        for (int due = learner->updates_due(); due > 0; --due) {
          const Stats stats = learner->update();
          EXPECT_FALSE(stats.empty());
          for (const auto& [key, value] : stats) EXPECT_TRUE(std::isfinite(value)) << key;
          ++updates;
        }
        view = next;
        if (next.terminated || next.truncated) break;
      }
      // On-policy learners (ppo) update when their episodes end.
      const Stats at_end = learner->end_episode();
      for (const auto& [key, value] : at_end) EXPECT_TRUE(std::isfinite(value)) << key;
      updates += at_end.empty() ? 0 : 1;
    }
    EXPECT_GT(updates, 0);
    // The checkpoint restores the same acting.
    BinaryWriter out;
    learner->save(out);
    auto restored = make_entity_learner(name, spec, small);
    BinaryReader in(out.bytes(), "checkpoint");
    restored->load(in);
    const StepView view = env->reset(99);
    std::vector<int> a(spec.num_agents), b(spec.num_agents);
    Rng r1(4), r2(4);
    learner->act(view, ActMode::Greedy, r1, a);
    restored->act(view, ActMode::Greedy, r2, b);
    EXPECT_EQ(a, b);
    EXPECT_GT(learner->inference_cost().flops_per_step, 0);
    EXPECT_THAT(learner->inference_cost().networks, HasSubstr("entity(E="));
    const auto exported = learner->export_acting_network();
    ASSERT_TRUE(exported.has_value()) << "marl export writes entity networks too";
    EXPECT_EQ(exported->kind(), "entity");
  }
}

TEST(EntityLearners, AnActingCopyForMoreEntitiesActsAsTheTrainedLearnerOnPaddedObservations) {
  // Learner::acting_copy (marl eval --set on another number of entities): the copy for 8 task
  // slots acts on a 5-task observation padded with 3 empty slots as the learner does on the
  // 5-task one. qmix's mixer reads the global state, whose size changes, so it refuses; iac and
  // maddpg hand over no copy (marl eval then loads their checkpoint into a learner for the new
  // sizes, which an MLP-sized critic refuses).
  auto env = task_env();
  const EnvSpec& spec = env->spec();
  const ScenarioInfo& info = registries().scenarios.get("task_allocation");
  config::Table table;
  config::apply_overrides(table, {"agents=2", "tasks=8", "bundle_size=3"});
  const EnvSpec larger = info.make(validate_scenario_table(info, table), 1)->spec();
  const std::vector<int> own = own_feature_indices(spec), own_larger = own_feature_indices(larger);
  ASSERT_EQ(own.size(), own_larger.size());
  std::vector<std::string> copied;
  for (const std::string& name : entity_algorithms()) {
    SCOPED_TRACE(name);
    auto learner = make_entity_learner(name, spec, {"num_envs=1"});
    std::unique_ptr<Learner> copy;
    try {
      copy = learner->acting_copy(larger);
    } catch (const Error& error) {
      EXPECT_EQ(name, "qmix");
      EXPECT_THAT(error.what(), HasSubstr("global state"));
      continue;
    }
    if (!copy) continue;
    copied.push_back(name);
    // Entity actions keep their slot; the fixed actions after them move up by the new slots.
    const auto moved = [&](int a) {
      return a < spec.entities->first_action + spec.entities->max_count ? a
                                                                         : a + larger.entities->max_count - spec.entities->max_count;
    };
    for (std::uint64_t seed = 0; seed < 5; ++seed) {
      const StepView view = env->reset(seed);
      std::vector<float> padded(static_cast<std::size_t>(spec.num_agents * larger.obs_dim), 0.0f);
      std::vector<std::uint8_t> padded_masks(static_cast<std::size_t>(spec.num_agents * larger.num_actions), 0);
      for (int agent = 0; agent < spec.num_agents; ++agent) {
        const float* row = view.observations.data() + agent * spec.obs_dim;
        float* out = padded.data() + agent * larger.obs_dim;
        for (std::size_t i = 0; i < own.size(); ++i) out[own_larger[i]] = row[own[i]];
        for (int slot = 0; slot < spec.entities->max_count; ++slot)
          for (int f = 0; f < spec.entities->feature_count(); ++f)
            out[larger.entities->observation_index(slot, f)] = row[spec.entities->observation_index(slot, f)];
        for (int a = 0; a < spec.num_actions; ++a)
          padded_masks[agent * larger.num_actions + moved(a)] = view.action_masks[agent * spec.num_actions + a];
      }
      StepView original = view, widened = view;
      original.state = {};
      widened.observations = padded;
      widened.action_masks = padded_masks;
      widened.state = {};
      std::vector<int> actions(spec.num_agents), copy_actions(spec.num_agents);
      Rng rng(1), copy_rng(1);
      learner->act(original, ActMode::Greedy, rng, actions);
      copy->act(widened, ActMode::Greedy, copy_rng, copy_actions);
      for (int& action : actions) action = moved(action);
      EXPECT_EQ(copy_actions, actions) << "seed " << seed;
    }
  }
  EXPECT_EQ(copied, (std::vector<std::string>{"dqn", "ippo", "mappo", "vdn"}));
}

TEST(EntityLearners, AScenarioWithoutEntitiesIsRefusedNamingTheKey) {
  const ScenarioInfo& info = registries().scenarios.get("matrix_game");
  const auto env = info.make(validate_scenario_table(info, {}), 1);
  for (const std::string& name : entity_algorithms()) {
    SCOPED_TRACE(name);
    EXPECT_THAT(marl::testing::error_of([&] { make_entity_learner(name, env->spec()); }),
                AllOf(HasSubstr("network.kind = \"entity\""), HasSubstr("declares no entities")));
  }
}

}  // namespace
}  // namespace marl
