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
#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/plugin.h"
#include "framework/core/registry.h"
#include "framework/train/episode.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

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

// The learner contract: every registered algorithm builds for every registered scenario with its
// declared defaults (networks shrunk where it declares their widths, replay warm-up shortened so
// that updates run), trains one episode (act, observe, the updates due, end_episode, then one
// more update), acts greedily, and round-trips a checkpoint. The one refusal allowed is the
// full-information baselines' (cbba, planner) on a scenario that offers neither their view nor
// an adapter (or, for the planner on uavbs, not the action space it needs), and it must be the
// error that says so. A new scenario or algorithm is covered
// without writing a test; every scenario here has the discrete, masked action space all the
// registered learners support.
TEST(Conformance, EveryLearnerTrainsOneEpisodeOnEveryScenario) {
  int trained = 0, refused = 0;
  for (const auto& [scenario_name, scenario] : registries().scenarios.entries()) {
    const config::Params scenario_params = validate_scenario_table(scenario, {});
    for (const auto& [algorithm_name, algorithm] : registries().algorithms.entries()) {
      SCOPED_TRACE(algorithm_name + " on " + scenario_name);
      config::Table overrides;
      const std::vector<std::string> sets = marl::testing::small_learner_overrides(algorithm.params);
      config::apply_overrides(overrides, sets);
      const config::Params params = config::validate_section("algo", algorithm.params, overrides);
      const auto env = scenario.make(scenario_params, 1);
      LearnerContext context;
      context.seed = 1;
      context.total_episodes = 2;
      try {
        auto learner = make_learner(algorithm, env->spec(), params, context);
        Rng rng(2);
        const EpisodeResult result = run_episode(*env, *learner, ActMode::Explore, rng, 3, /*learning=*/true);
        EXPECT_GT(result.steps, 0);
        learner->end_episode();
        learner->update();
        const EpisodeResult greedy = run_episode(*env, *learner, ActMode::Greedy, rng, 4, /*learning=*/false);
        EXPECT_GT(greedy.steps, 0);
        BinaryWriter writer;
        learner->save(writer);
        auto reloaded = make_learner(algorithm, env->spec(), params, context);
        BinaryReader reader(writer.bytes(), "checkpoint");
        reloaded->load(reader);
        ++trained;
      } catch (const Error& error) {
        // The generic baselines plan on a TaskUtilityView; the planner's uavbs adapter needs an
        // action space in which a UAV can be kept from requesting.
        const std::string message = error.what();
        const bool allowed =
            message.find("offers no TaskUtilityView and no " + algorithm_name + " adapter") != std::string::npos ||
            (algorithm_name == "planner" && scenario_name == "uavbs" && message.find("needs action_space") != std::string::npos);
        EXPECT_TRUE(allowed) << message;
        EXPECT_TRUE(algorithm_name == "cbba" || algorithm_name == "planner") << message;
        ++refused;
      }
    }
  }
  std::printf("learner contract: %d (algorithm, scenario) pairs trained, %d refused as unsupported\n", trained, refused);
  EXPECT_GE(trained, static_cast<int>(registries().scenarios.entries().size() * (registries().algorithms.entries().size() - 2)));
}

}  // namespace
}  // namespace marl
