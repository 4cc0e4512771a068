// The task_allocation scenario (environment contract, diminishing marginal gains, the collision
// rule) and the cbba and planner algorithms running through run_episode and the Trainer.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>

#include "algorithms/cbba/cbba.h"
#include "framework/cli/check_env.h"
#include "framework/core/io.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "scenarios/task_allocation/task_allocation.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using scenarios::TaskAllocationConfig;
using scenarios::TaskAllocationEnv;
using scenarios::TaskAllocationInstance;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

const char* kCbbaPreset = "configs/task_allocation/cbba.toml";
const char* kPlannerPreset = "configs/task_allocation/planner.toml";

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

TEST(PlannerLearner, RunsThroughTheTrainerAndBeatsRandom) {
  TempDir dir;
  // The random learner on the same scenario: the cbba preset with its [algo] table replaced.
  const std::string preset = read_text_file(kCbbaPreset);
  const auto random_config = dir.write("random.toml", preset.substr(0, preset.find("[algo]")) + "[algo]\nname = \"random\"\n");
  const std::vector<std::string> overrides{"trainer.episodes=3", "trainer.eval_episodes=30", "trainer.progress=\"none\""};
  auto final_eval = [&](const std::string& config, const std::string& name) {
    TrainOptions options;
    options.run_dir = dir.path() / name;
    Trainer(load_experiment(config, overrides), options).run();
    return nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"))["final_eval"];
  };
  const auto planner = final_eval(kPlannerPreset, "planner");
  const auto random = final_eval(random_config.string(), "random");
  const double planner_score = planner["total_score"]["mean"].get<double>();
  const double random_score = random["total_score"]["mean"].get<double>();
  std::printf("[planner] task_allocation preset, 30 evaluation episodes: planner %.3f vs random %.3f mean total score\n",
              planner_score, random_score);
  EXPECT_EQ(planner["collisions"]["max"].get<double>(), 0.0);
  EXPECT_GT(planner_score, random_score);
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
