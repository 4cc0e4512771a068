// The cbba learner on the task_allocation scenario, through run_episode and the Trainer, and
// its refusal of scenarios it cannot plan on (with the planner's).

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "algorithms/cbba/cbba.h"
#include "framework/core/io.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "scenarios/task_allocation/task_allocation.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using scenarios::TaskAllocationEnv;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

const char* kCbbaPreset = "configs/task_allocation/cbba.toml";
const char* kPlannerPreset = "configs/task_allocation/planner.toml";

std::unique_ptr<Learner> make_task_learner(const Experiment& e, const MultiAgentEnv& env) {
  return make_learner(*e.algorithm, env.spec(), e.algo_params, LearnerContext{});
}

TEST(CbbaLearner, RunsEpisodesWithTheCbbaAssignmentOnEveryGraph) {
  for (const char* graph : {"full", "ring", "line"}) {
    const Experiment e = load_experiment(kCbbaPreset, {std::string("algo.graph=\"") + graph + "\""});
    auto env = e.scenario->make(e.scenario_params, e.seed);
    auto learner = make_task_learner(e, *env);
    Rng rng(1);
    for (std::uint64_t seed = 0; seed < 10; ++seed) {
      const EpisodeResult result = run_episode(*env, *learner, ActMode::Greedy, rng, seed, false);
      const auto& task_env = dynamic_cast<const TaskAllocationEnv&>(*env);
      const auto& instance = task_env.instance();
      const cbba::Result expected = cbba::solve(
          instance.agents, instance.tasks, [&](int a, std::span<const int> p) { return instance.path_score(a, p); },
          cbba::CommGraph::make(cbba::parse_graph_kind(graph), instance.agents),
          cbba::Options{.bundle_size = instance.bundle_size});
      EXPECT_EQ(result.steps, instance.bundle_size);
      EXPECT_EQ(result.metrics.scalars.at("collisions"), 0.0) << graph;
      EXPECT_NEAR(result.metrics.scalars.at("total_score"), expected.total_score, 1e-9) << graph;
      EXPECT_NEAR(result.return_mean, expected.total_score, 1e-3) << graph;
      EXPECT_EQ(task_env.task_owner(), expected.winners) << graph;
      const Stats stats = learner->diagnostics();
      EXPECT_EQ(stats.at("cbba_converged"), 1.0);
      EXPECT_EQ(stats.at("cbba_consensus"), 1.0);
    }
  }
}

// Through the Trainer, each final evaluation episode scores exactly what cbba::solve finds for
// that episode's instance (rebuilt from the seed eval.csv records) on the preset's ring.
TEST(CbbaLearner, TrainsAndEvaluatesThroughTheTrainer) {
  TempDir dir;
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  const Experiment e = load_experiment(kCbbaPreset, {"trainer.episodes=5", "trainer.eval_episodes=8",
                                                      "trainer.progress=\"none\""});
  const TrainOutcome outcome = Trainer(e, options).run();
  EXPECT_TRUE(outcome.finished);
  const TableFile eval = TableFile::read_all(options.run_dir / "eval.csv");
  ASSERT_EQ(eval.rows().size(), 8u);
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto& task_env = dynamic_cast<TaskAllocationEnv&>(*env);
  double expected_mean = 0.0;
  for (const auto& row : eval.rows()) {
    task_env.reset(std::stoull(row.at("seed")));
    const auto& instance = task_env.instance();
    const cbba::Result expected = cbba::solve(
        instance.agents, instance.tasks, [&](int a, std::span<const int> p) { return instance.path_score(a, p); },
        cbba::CommGraph::make(cbba::GraphKind::Ring, instance.agents), cbba::Options{.bundle_size = instance.bundle_size});
    EXPECT_NEAR(std::stod(row.at("total_score")), expected.total_score, 1e-4) << "seed " << row.at("seed");
    EXPECT_EQ(std::stod(row.at("collisions")), 0.0);
    expected_mean += expected.total_score / 8.0;
  }
  const auto summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
  const double score = summary["final_eval"]["total_score"]["mean"].get<double>();
  EXPECT_NEAR(score, expected_mean, 1e-4);
  EXPECT_NEAR(summary["final_eval"]["return"]["mean"].get<double>(), score, 1e-3);
}

// On a scenario without a TaskUtilityView or an adapter, the generic baselines refuse to run at
// attach (before the first episode) and say what is missing.
TEST(CbbaLearner, RefusesScenariosWithoutAnAdapter) {
  const ScenarioInfo& matrix_game = registries().scenarios.get("matrix_game");
  const auto env = matrix_game.make(validate_scenario_table(matrix_game, {}), 1);
  for (const auto& [name, preset] : {std::pair{"cbba", kCbbaPreset}, std::pair{"planner", kPlannerPreset}}) {
    const Experiment e = load_experiment(preset, {});
    const auto learner = make_learner(*e.algorithm, env->spec(), e.algo_params, LearnerContext{});
    EXPECT_THAT(error_of([&] { learner->attach(*env); }),
                HasSubstr(std::string(name) + ": scenario 'matrix_game' offers no TaskUtilityView and no " + name +
                          " adapter is registered for it (scenarios with an adapter: uavbs)"));
  }
}

}  // namespace
}  // namespace marl
