// The registry and run-time plugins.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/config/loader.h"
#include "framework/core/plugin.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;
using marl::testing::error_of;

TEST(Registry, BuiltinsAreRegistered) {
  EXPECT_TRUE(registries().scenarios.contains("matrix_game"));
  EXPECT_TRUE(registries().algorithms.contains("random"));
  EXPECT_EQ(registries().scenarios.get("matrix_game").origin, "built-in");
}

TEST(Registry, UnknownNameListsRegisteredOnesAndSuggests) {
  const std::string message = error_of([] { registries().scenarios.get("matrix_gme"); });
  EXPECT_THAT(message, HasSubstr("unknown scenario 'matrix_gme' (did you mean 'matrix_game'?)"));
  EXPECT_THAT(message, HasSubstr("registered: "));
}

TEST(Registry, DuplicateAndIncompleteRegistrationsAreRefused) {
  Registries local;
  ScenarioInfo info = registries().scenarios.get("matrix_game");
  local.scenarios.add(info);
  EXPECT_THAT(error_of([&] { local.scenarios.add(info); }), HasSubstr("already registered"));
  info.name = "no_factory";
  info.make = nullptr;
  EXPECT_THAT(error_of([&] { local.scenarios.add(info); }), HasSubstr("without a factory"));
}

TEST(Plugin, ExamplePluginLoadsRegistersAndRuns) {
  Registries local;
  load_plugin(MARL_EXAMPLE_PLUGIN_PATH, local);
  ASSERT_TRUE(local.scenarios.contains("corridor"));
  const ScenarioInfo& info = local.scenarios.get("corridor");
  EXPECT_EQ(info.origin, MARL_EXAMPLE_PLUGIN_PATH);

  config::Table table;
  config::apply_override(table, "agents=2");
  const config::Params params = validate_scenario_table(info, table);
  auto env = info.make(params, 1);
  Rng rng(1);
  auto learner = registries().algorithms.get("random").make(env->spec(), config::Params(), LearnerContext{});
  const EpisodeResult result = run_episode(*env, *learner, ActMode::Explore, rng, 5, true);
  EXPECT_GT(result.steps, 0);
  EXPECT_LE(result.steps, env->spec().horizon);
  EXPECT_TRUE(env->metrics().scalars.count("arrived_fraction"));
  // Loading it again into the same registries, from its path or from a copy elsewhere, registers
  // nothing twice: a plugin is known by its contents.
  const LoadedPlugin again = load_plugin(MARL_EXAMPLE_PLUGIN_PATH, local);
  EXPECT_EQ(again.path, MARL_EXAMPLE_PLUGIN_PATH);
  EXPECT_EQ(again.scenarios, std::vector<std::string>{"corridor"});
  testing::TempDir dir;
  const auto copy = dir.path() / "libcopy.so";
  std::filesystem::copy_file(MARL_EXAMPLE_PLUGIN_PATH, copy);
  EXPECT_EQ(load_plugin(copy.string(), local).path, MARL_EXAMPLE_PLUGIN_PATH);
  EXPECT_EQ(local.scenarios.get("corridor").origin, MARL_EXAMPLE_PLUGIN_PATH);
  // Other contents that register the same names are refused.
  std::filesystem::copy_file(MARL_EXAMPLE_PLUGIN_PATH, dir.path() / "libother.so");
  std::ofstream(dir.path() / "libother.so", std::ios::binary | std::ios::app) << "another build";
  EXPECT_THAT(error_of([&] { load_plugin((dir.path() / "libother.so").string(), local); }),
              HasSubstr("scenario 'corridor' is already registered (from " MARL_EXAMPLE_PLUGIN_PATH ")"));
  // A fresh Registries (even at the same address) gets it again.
  Registries fresh;
  load_plugin(MARL_EXAMPLE_PLUGIN_PATH, fresh);
  EXPECT_TRUE(fresh.scenarios.contains("corridor"));
}

TEST(Plugin, BadPluginsAreRefusedClearly) {
  Registries local;
  EXPECT_THAT(error_of([&] { load_plugin("/nonexistent/plugin.so", local); }), HasSubstr("file not found"));
  EXPECT_THAT(error_of([&] { load_plugin(MARL_LIBRARY_PATH, local); }), HasSubstr("not a marl plugin"));
  // A file that exists but is no shared library (an absolute path: __FILE__ may be relative).
  testing::TempDir dir;
  const auto not_a_library = dir.write("plugin.so", "this is text, not an ELF file\n");
  EXPECT_THAT(error_of([&] { load_plugin(not_a_library.string(), local); }), HasSubstr("cannot load the shared library"));
  EXPECT_TRUE(local.scenarios.names().empty());
}

// An adapter fits an algorithm to one scenario: make_learner prefers it on that scenario only,
// and it is registered once, under "<algorithm>@<scenario>", with both names given.
TEST(Registry, MakeLearnerPrefersTheAdapterForItsScenarioOnly) {
  Registries local;
  const AlgorithmInfo& random = registries().algorithms.get("random");
  local.algorithms.add(random);
  int adapted = 0;
  AdapterInfo adapter;
  adapter.algorithm = "random";
  adapter.scenario = "matrix_game";
  adapter.description = "counts its uses";
  adapter.make = [&adapted, &random](const EnvSpec& spec, const config::Params& params, const LearnerContext& context) {
    ++adapted;
    return random.make(spec, params, context);
  };
  local.add_adapter(adapter);
  ASSERT_NE(local.find_adapter("random", "matrix_game"), nullptr);
  EXPECT_EQ(local.find_adapter("random", "matrix_game")->name, "random@matrix_game");
  EXPECT_EQ(local.find_adapter("random", "spread"), nullptr);

  EnvSpec spec;
  spec.name = "matrix_game";
  EXPECT_NE(make_learner(random, spec, config::Params(), LearnerContext{}, local), nullptr);
  EXPECT_EQ(adapted, 1);
  spec.name = "spread";
  EXPECT_NE(make_learner(random, spec, config::Params(), LearnerContext{}, local), nullptr);
  EXPECT_EQ(adapted, 1);  // the algorithm's own factory

  EXPECT_THAT(error_of([&] { local.add_adapter(adapter); }), HasSubstr("adapter 'random@matrix_game'"));
  AdapterInfo nameless = adapter;
  nameless.scenario.clear();
  EXPECT_THAT(error_of([&] { local.add_adapter(nameless); }), HasSubstr("without both its algorithm and its scenario"));
  EXPECT_THAT(unsupported_scenario_message("random", "spread", "TaskUtilityView", local),
              HasSubstr("scenarios with an adapter: matrix_game"));
}

}  // namespace
}  // namespace marl
