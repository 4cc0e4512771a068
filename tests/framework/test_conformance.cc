// The environment contract over every registered scenario, as OpenSpiel runs its game checks
// over every registered game: a scenario added to the tree (or loaded from a plugin) is checked
// with its default parameters without writing a test of its own. The checks are
// check_environment's (framework/cli/check_env.h: shapes, legal actions, truncation at the
// horizon, determinism under a seed, illegal actions refused, metrics), plus what every
// scenario promises the framework besides: StepView's per-agent slices match the spec, the
// state has state_dim entries, a report is declared, and the declared defaults validate.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/cli/check_env.h"
#include "framework/core/plugin.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"

namespace marl {
namespace {

void expect_conformant(const ScenarioInfo& info) {
  SCOPED_TRACE("scenario " + info.name + " (" + info.origin + ")");
  const config::Params params = validate_scenario_table(info, {});
  const auto checks = check_environment([&] { return info.make(params, 1); }, 3, 7);
  ASSERT_FALSE(checks.empty());
  for (const auto& check : checks)
    EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;

  const auto env = info.make(params, 1);
  const EnvSpec& spec = env->spec();
  EXPECT_EQ(spec.name, info.name) << "EnvSpec::name must be the registered name (adapters are found by it)";
  const StepView view = env->reset(11);
  ASSERT_EQ(view.rewards.size(), static_cast<std::size_t>(spec.num_agents));
  for (int agent = 0; agent < spec.num_agents; ++agent) {
    EXPECT_EQ(view.observation(agent).size(), static_cast<std::size_t>(spec.obs_dim));
    EXPECT_EQ(view.mask(agent).size(), static_cast<std::size_t>(spec.num_actions));
    EXPECT_EQ(view.mask(agent).data(), view.action_masks.data() + static_cast<std::size_t>(agent) * spec.num_actions);
  }
  EXPECT_EQ(view.state.size(), static_cast<std::size_t>(spec.state_dim));
  EXPECT_FALSE(info.report.tables.empty()) << "marl report would render nothing for this scenario";
  EXPECT_FALSE(info.description.empty());
}

TEST(Conformance, EveryBuiltInScenarioKeepsTheEnvironmentContract) {
  const auto& scenarios = registries().scenarios.entries();
  ASSERT_GE(scenarios.size(), 6u);  // cartpole, chain_maxbias, matrix_game, spread, task_allocation, uavbs
  for (const auto& [name, info] : scenarios) expect_conformant(info);
}

TEST(Conformance, APluginScenarioIsCheckedTheSameWay) {
  Registries local;
  load_plugin(MARL_EXAMPLE_PLUGIN_PATH, local);
  ASSERT_FALSE(local.scenarios.entries().empty());
  for (const auto& [name, info] : local.scenarios.entries()) expect_conformant(info);
}

}  // namespace
}  // namespace marl
