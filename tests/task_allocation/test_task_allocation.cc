// The task_allocation scenario: the environment contract, diminishing marginal gains, the
// collision rule. (The cbba and planner learners on it: tests/cbba/, tests/planner/.)

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "framework/cli/check_env.h"
#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"
#include "scenarios/task_allocation/task_allocation.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using scenarios::TaskAllocationConfig;
using scenarios::TaskAllocationEnv;
using scenarios::TaskAllocationInstance;

const char* kCbbaPreset = "configs/task_allocation/cbba.toml";

// value_min above value_max is refused at the bound the user set: value_min raised past the
// default value_max names value_min (its --set), value_max lowered below value_min names
// value_max; each message gives both values.
TEST(TaskAllocation, CrossedValueBoundsAreRefusedAtTheKeyTheUserSet) {
  const ScenarioInfo& info = registries().scenarios.get("task_allocation");
  const auto make = [&](const std::vector<std::string>& sets) {
    config::Table table;
    config::apply_overrides(table, sets);
    return info.make(validate_scenario_table(info, table), 1);
  };
  const auto refusal = [&](const std::vector<std::string>& sets) {
    return marl::testing::error_of([&] { make(sets); });
  };
  const std::string raised_min = refusal({"value_min=20"});
  EXPECT_THAT(raised_min, ::testing::HasSubstr("--set value_min=20"));
  EXPECT_THAT(raised_min, ::testing::HasSubstr("scenario.value_min: must be at most value_max (10), got 20"));
  const std::string lowered_max = refusal({"value_min=3", "value_max=2"});
  EXPECT_THAT(lowered_max, ::testing::HasSubstr("--set value_max=2"));
  EXPECT_THAT(lowered_max, ::testing::HasSubstr("scenario.value_max: must be at least value_min (3), got 2"));
  EXPECT_NO_THROW(make({"value_min=4", "value_max=4"}));
}

TEST(TaskAllocation, PassesTheEnvironmentContract) {
  const Experiment e = load_experiment(kCbbaPreset, {});
  const auto checks = check_environment([&] { return e.scenario->make(e.scenario_params, e.seed); }, 20, 3);
  ASSERT_FALSE(checks.empty());
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

// The scores by their formulas (task_allocation.h): c_ij = v_j exp(-d_ij / length_scale),
// recomputed here from the instance's own positions and values; then S_i(p) = sum_n discount^n
// c_{i,p_n} on base scores set by hand.
TEST(TaskAllocation, BaseAndPathScoresFollowTheirFormulasByHand) {
  TaskAllocationConfig config;
  config.agents = 2;
  config.tasks = 3;
  config.length_scale = 0.4;
  config.value_min = 2.0;
  config.value_max = 5.0;
  TaskAllocationInstance instance = TaskAllocationInstance::generate(config, 17);
  for (int j = 0; j < 3; ++j) {
    EXPECT_GE(instance.values[j], 2.0);
    EXPECT_LE(instance.values[j], 5.0);
    for (int i = 0; i < 2; ++i) {
      const double distance = std::hypot(instance.agent_xy[2 * i] - instance.task_xy[2 * j],
                                         instance.agent_xy[2 * i + 1] - instance.task_xy[2 * j + 1]);
      EXPECT_NEAR(instance.base_score(i, j), instance.values[j] * std::exp(-distance / 0.4), 1e-12) << i << " " << j;
    }
  }
  // Hand-set base scores: agent 0 {4, 2, 1}, agent 1 {3, 6, 0.5}; discount 0.5.
  instance.base = {4.0, 2.0, 1.0, 3.0, 6.0, 0.5};
  instance.discount = 0.5;
  // The path in its given order: 1 + 0.5 * 4 = 3.
  EXPECT_DOUBLE_EQ(instance.path_score(0, std::vector<int>{2, 0}), 3.0);
  // The bundle in its best order (decreasing c): 4 + 0.5 * 1 = 4.5, and 4 + 0.5 * 2 + 0.25 * 1 = 5.25.
  EXPECT_DOUBLE_EQ(instance.bundle_score(0, std::vector<int>{2, 0}), 4.5);
  EXPECT_DOUBLE_EQ(instance.bundle_score(0, std::vector<int>{2, 0, 1}), 5.25);
  EXPECT_DOUBLE_EQ(instance.path_score(0, std::vector<int>{2, 1, 0}), 1.0 + 0.5 * 2.0 + 0.25 * 4.0);
  // Tasks 0 and 2 to agent 0 (4.5), task 1 to agent 1 (6): 10.5; an unowned task counts nothing.
  EXPECT_DOUBLE_EQ(instance.assignment_score(std::vector<int>{0, 1, 0}), 10.5);
  EXPECT_DOUBLE_EQ(instance.assignment_score(std::vector<int>{-1, 1, -1}), 6.0);
  EXPECT_DOUBLE_EQ(instance.assignment_score(std::vector<int>{1, 1, 1}), 6.0 + 0.5 * 3.0 + 0.25 * 0.5);
}

TEST(TaskAllocation, ScoresHaveDiminishingMarginalGains) {
  TaskAllocationConfig config;
  config.agents = 3;
  config.tasks = 10;
  config.bundle_size = 10;
  Rng rng(8);
  for (int trial = 0; trial < 200; ++trial) {
    config.discount = rng.uniform(0.2, 1.0);
    const auto instance = TaskAllocationInstance::generate(config, 300 + trial);
    const int agent = static_cast<int>(rng.uniform_int(std::uint64_t{3}));
    // A random set A, a larger set A + {k}, and a task j outside both.
    std::vector<int> tasks(10);
    for (int j = 0; j < 10; ++j) tasks[j] = j;
    for (int j = 9; j > 0; --j) std::swap(tasks[j], tasks[rng.uniform_int(std::uint64_t(j + 1))]);
    const int size = static_cast<int>(rng.uniform_int(0, 7));
    std::vector<int> a(tasks.begin(), tasks.begin() + size), b = a;
    b.push_back(tasks[size]);
    const int j = tasks[size + 1];
    auto gain = [&](std::vector<int> set) {
      const double without = instance.bundle_score(agent, set);
      set.push_back(j);
      return instance.bundle_score(agent, set) - without;
    };
    EXPECT_GE(gain(a) + 1e-12, gain(b)) << trial;
    EXPECT_GT(gain(b), 0.0);
  }
  // The best order is by decreasing base score.
  const auto instance = TaskAllocationInstance::generate(config, 1);
  std::vector<int> path{0, 1, 2, 3};
  std::sort(path.begin(), path.end(), [&](int x, int y) { return instance.base_score(0, x) > instance.base_score(0, y); });
  EXPECT_DOUBLE_EQ(instance.path_score(0, path), instance.bundle_score(0, std::vector<int>{3, 1, 0, 2}));
  std::reverse(path.begin(), path.end());
  EXPECT_LE(instance.path_score(0, path), instance.bundle_score(0, path));
}

TEST(TaskAllocation, TheBestClaimWinsACollisionAndRewardsSumToTheScore) {
  TaskAllocationConfig config;
  config.agents = 3;
  config.tasks = 5;
  config.bundle_size = 2;
  TaskAllocationEnv env(config);
  env.reset(9);
  const auto& instance = env.instance();
  const int better = instance.base_score(0, 2) >= instance.base_score(1, 2) ? 0 : 1;
  const std::vector<int> first{2, 2, env.none_action()};
  const StepView after = env.step(first);
  EXPECT_EQ(env.task_owner()[2], better);
  EXPECT_EQ(env.metrics().scalars.at("collisions"), 1.0);
  double returned = after.rewards[0];
  EXPECT_EQ(after.rewards[0], after.rewards[2]) << "a team reward";
  // Task 2 is taken now: masked for everyone.
  for (int agent = 0; agent < 3; ++agent) EXPECT_EQ(after.action_masks[agent * 6 + 2], 0);
  EXPECT_THROW(env.step(first), IllegalActionError);
  const StepView last = env.step(std::vector<int>{0, 1, 3});
  returned += last.rewards[1];
  EXPECT_TRUE(last.terminated);
  const auto metrics = env.metrics();
  EXPECT_NEAR(returned, metrics.scalars.at("total_score"), 1e-4);
  EXPECT_NEAR(metrics.scalars.at("total_score"), instance.assignment_score(env.task_owner()), 1e-12);
  EXPECT_EQ(metrics.scalars.at("tasks_assigned"), 4.0);
}

}  // namespace
}  // namespace marl
