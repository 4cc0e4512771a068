// The task_allocation scenario: the environment contract, diminishing marginal gains, the
// collision rule. (The cbba and planner learners on it: tests/cbba/, tests/planner/.)

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "framework/cli/check_env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"
#include "scenarios/task_allocation/task_allocation.h"

namespace marl {
namespace {

using scenarios::TaskAllocationConfig;
using scenarios::TaskAllocationEnv;
using scenarios::TaskAllocationInstance;

const char* kCbbaPreset = "configs/task_allocation/cbba.toml";

TEST(TaskAllocation, PassesTheEnvironmentContract) {
  const Experiment e = load_experiment(kCbbaPreset, {});
  const auto checks = check_environment([&] { return e.scenario->make(e.scenario_params, e.seed); }, 20, 3);
  ASSERT_FALSE(checks.empty());
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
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
