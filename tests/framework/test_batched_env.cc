// BatchedEnv (framework/core/batched_env.h), the core of the Python VectorEnv: K copies stepped
// on a thread pool give, for any thread count, exactly what K environments stepped one after the
// other give under the EpisodeSeedStream rule, auto-reset included.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "framework/core/batched_env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"

namespace marl {
namespace {

struct Recorded {
  std::vector<float> observations, rewards, states;
  std::vector<std::uint8_t> masks, done;
  std::vector<double> ended_scalars;  // every scalar metric of every ended episode, in order (NaN as -1e300)
};

// Metrics may be NaN (uavbs: slots to full association of an episode that never got there).
double comparable(double value) { return std::isnan(value) ? -1e300 : value; }

// Legal actions drawn from `rng` under each copy's current masks.
std::vector<int> random_legal_actions(const EnvSpec& spec, std::span<const std::uint8_t> masks, int copies, Rng& rng) {
  std::vector<int> actions;
  for (int k = 0; k < copies; ++k)
    for (int agent = 0; agent < spec.num_agents; ++agent) {
      std::vector<int> legal;
      for (int a = 0; a < spec.num_actions; ++a)
        if (masks[(static_cast<std::size_t>(k) * spec.num_agents + agent) * spec.num_actions + a]) legal.push_back(a);
      actions.push_back(legal[rng.uniform_int(static_cast<std::uint64_t>(legal.size()))]);
    }
  return actions;
}

Recorded run_batched(const ScenarioInfo& info, const config::Params& params, int copies, int threads, int steps) {
  BatchedEnv batch([&] { return info.make(params, 7); }, copies, threads);
  EXPECT_EQ(batch.threads(), std::min(threads, (copies + BatchedEnv::kMinCopiesPerThread - 1) / BatchedEnv::kMinCopiesPerThread));
  std::vector<std::uint64_t> seeds;
  for (int k = 0; k < copies; ++k) seeds.push_back(100 + static_cast<std::uint64_t>(k));
  batch.reset(seeds);
  Rng rng(3);
  Recorded out;
  for (int t = 0; t < steps; ++t) {
    batch.step(random_legal_actions(batch.spec(), batch.masks(), copies, rng));
    out.observations.insert(out.observations.end(), batch.observations().begin(), batch.observations().end());
    out.masks.insert(out.masks.end(), batch.masks().begin(), batch.masks().end());
    out.rewards.insert(out.rewards.end(), batch.rewards().begin(), batch.rewards().end());
    out.states.insert(out.states.end(), batch.states().begin(), batch.states().end());
    for (int k = 0; k < copies; ++k) {
      const bool ended = batch.terminated()[k] || batch.truncated()[k];
      out.done.push_back(ended);
      if (ended)
        for (const auto& [name, value] : batch.ended_metrics()[static_cast<std::size_t>(k)].scalars) out.ended_scalars.push_back(comparable(value));
    }
  }
  return out;
}

// The same copies as separate environments, stepped one after the other.
Recorded run_sequential(const ScenarioInfo& info, const config::Params& params, int copies, int steps) {
  std::vector<std::unique_ptr<MultiAgentEnv>> envs;
  std::vector<EpisodeSeedStream> streams(static_cast<std::size_t>(copies));
  std::vector<StepView> views;
  for (int k = 0; k < copies; ++k) {
    envs.push_back(info.make(params, 7));
    views.push_back(envs.back()->reset(streams[static_cast<std::size_t>(k)].restart(100 + static_cast<std::uint64_t>(k))));
  }
  const EnvSpec& spec = envs[0]->spec();
  Rng rng(3);
  Recorded out;
  for (int t = 0; t < steps; ++t) {
    std::vector<std::uint8_t> masks;
    for (const auto& view : views) masks.insert(masks.end(), view.action_masks.begin(), view.action_masks.end());
    const std::vector<int> actions = random_legal_actions(spec, masks, copies, rng);
    std::vector<float> observations, rewards, states;
    std::vector<std::uint8_t> next_masks;
    for (int k = 0; k < copies; ++k) {
      const auto index = static_cast<std::size_t>(k);
      StepView view = envs[index]->step(std::span(actions).subspan(index * spec.num_agents, spec.num_agents));
      const std::vector<float> step_rewards(view.rewards.begin(), view.rewards.end());
      const bool ended = view.terminated || view.truncated;
      out.done.push_back(ended);
      if (ended) {
        for (const auto& [name, value] : envs[index]->metrics().scalars) out.ended_scalars.push_back(comparable(value));
        view = envs[index]->reset(streams[index].next());
      }
      views[index] = view;
      observations.insert(observations.end(), view.observations.begin(), view.observations.end());
      next_masks.insert(next_masks.end(), view.action_masks.begin(), view.action_masks.end());
      rewards.insert(rewards.end(), step_rewards.begin(), step_rewards.end());
      const std::span<const float> state = global_state(spec, view);
      states.insert(states.end(), state.begin(), state.end());
    }
    out.observations.insert(out.observations.end(), observations.begin(), observations.end());
    out.masks.insert(out.masks.end(), next_masks.begin(), next_masks.end());
    out.rewards.insert(out.rewards.end(), rewards.begin(), rewards.end());
    out.states.insert(out.states.end(), states.begin(), states.end());
  }
  return out;
}

TEST(BatchedEnv, EveryScenarioStepsAsSeparateEnvironmentsForAnyThreadCount) {
  for (const auto& [name, info] : registries().scenarios.entries()) {
    SCOPED_TRACE(name);
    const config::Params params = validate_scenario_table(info, {});
    const int horizon = info.make(params, 7)->spec().horizon;
    const int steps = std::min(2 * horizon + 2, 150);  // auto-resets in every copy
    // 40 copies: up to 3 threads of at least kMinCopiesPerThread copies each.
    const Recorded sequential = run_sequential(info, params, 40, steps);
    ASSERT_GT(std::count(sequential.done.begin(), sequential.done.end(), 1), 40) << "the episodes must end and restart";
    for (int threads : {1, 2, 3, 8}) {
      SCOPED_TRACE(threads);
      const Recorded batched = run_batched(info, params, 40, threads, steps);
      EXPECT_EQ(batched.observations, sequential.observations);
      EXPECT_EQ(batched.masks, sequential.masks);
      EXPECT_EQ(batched.rewards, sequential.rewards);
      EXPECT_EQ(batched.states, sequential.states);
      EXPECT_EQ(batched.done, sequential.done);
      EXPECT_EQ(batched.ended_scalars, sequential.ended_scalars);
    }
  }
}

TEST(BatchedEnv, AnIllegalActionNamesItsCopyAndStepsNoCopy) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  const config::Params params = validate_scenario_table(info, {});
  BatchedEnv batch([&] { return info.make(params, 1); }, 3, 2);
  EXPECT_THROW(batch.step(std::vector<int>(3 * static_cast<std::size_t>(batch.spec().num_agents), 0)), Error);  // before reset
  batch.reset(std::vector<std::uint64_t>{1, 2, 3});
  const EnvSpec& spec = batch.spec();
  std::vector<int> actions(3 * static_cast<std::size_t>(spec.num_agents), -1);
  Rng rng(1);
  const std::vector<int> legal = random_legal_actions(spec, batch.masks(), 3, rng);
  std::copy(legal.begin(), legal.end(), actions.begin());
  // Copy 2, agent 1: the first action its mask forbids.
  const auto mask = batch.masks().subspan((2 * static_cast<std::size_t>(spec.num_agents) + 1) * spec.num_actions, spec.num_actions);
  const auto forbidden = std::find(mask.begin(), mask.end(), 0);
  ASSERT_NE(forbidden, mask.end()) << "uavbs forbids some action at reset";
  actions[2 * static_cast<std::size_t>(spec.num_agents) + 1] = static_cast<int>(forbidden - mask.begin());
  const std::vector<float> before(batch.observations().begin(), batch.observations().end());
  try {
    batch.step(actions);
    FAIL() << "an illegal action was accepted";
  } catch (const IllegalActionError& error) {
    EXPECT_NE(std::string(error.what()).find("copy 2: uavbs: step 0, agent 1: action"), std::string::npos) << error.what();
  }
  EXPECT_EQ(std::vector<float>(batch.observations().begin(), batch.observations().end()), before);
  EXPECT_EQ(batch.episode_steps()[0], 0) << "no copy was stepped";
  EXPECT_THROW(batch.reset(std::vector<std::uint64_t>{1, 2}), Error);
  EXPECT_THROW(BatchedEnv([&] { return info.make(params, 1); }, 0, 1), Error);
  EXPECT_THROW(BatchedEnv([&] { return info.make(params, 1); }, 2, 0), Error);
}

// The Python bindings hand over int64 arrays: they are checked under the same rule before they
// are narrowed, so 2^32 (0 as an int32, a legal index) is refused as itself, and legal wide
// actions step the copies as their int twins do.
TEST(BatchedEnv, WideActionsAreCheckedBeforeTheyAreNarrowed) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  const config::Params params = validate_scenario_table(info, {});
  BatchedEnv wide([&] { return info.make(params, 1); }, 2, 1), narrow([&] { return info.make(params, 1); }, 2, 1);
  wide.reset(std::vector<std::uint64_t>{4, 5});
  narrow.reset(std::vector<std::uint64_t>{4, 5});
  const EnvSpec& spec = wide.spec();
  Rng rng(2);
  for (int t = 0; t < 3; ++t) {
    const std::vector<int> actions = random_legal_actions(spec, narrow.masks(), 2, rng);
    std::vector<std::int64_t> wide_actions(actions.begin(), actions.end());
    if (t == 0) {
      std::vector<std::int64_t> beyond = wide_actions;
      beyond[static_cast<std::size_t>(spec.num_agents)] = std::int64_t{1} << 32;  // copy 1, agent 0
      try {
        wide.step(std::span<const std::int64_t>(beyond));
        FAIL() << "2^32 was accepted";
      } catch (const IllegalActionError& error) {
        EXPECT_EQ(std::string(error.what()), "copy 1: uavbs: step 0, agent 0: action 4294967296 is outside [0, " +
                                                 std::to_string(spec.num_actions) + ")");
      }
      EXPECT_EQ(wide.episode_steps()[0], 0) << "no copy was stepped";
    }
    wide.step(std::span<const std::int64_t>(wide_actions));
    narrow.step(actions);
    EXPECT_EQ(std::vector<float>(wide.observations().begin(), wide.observations().end()),
              std::vector<float>(narrow.observations().begin(), narrow.observations().end()));
    EXPECT_EQ(std::vector<float>(wide.rewards().begin(), wide.rewards().end()),
              std::vector<float>(narrow.rewards().begin(), narrow.rewards().end()));
  }
  const std::vector<std::uint8_t> masks(wide.masks().begin(), wide.masks().begin() + spec.mask_size());
  const std::vector<std::int64_t> below(static_cast<std::size_t>(spec.num_agents), -(std::int64_t{1} << 40));
  EXPECT_THROW(check_joint_action(spec, masks, below, 0), IllegalActionError);
}

}  // namespace
}  // namespace marl
