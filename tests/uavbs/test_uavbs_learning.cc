// The main job's preset learns (and on the native backend, in a population): proposed_cpu (configs/uavbs/proposed_cpu.toml) trained on a fixed
// seed at N = 20 and -4.4 dB serves every user in its final greedy evaluation, within the
// paper's 9 slots (Fig. 10, N = 20).

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/population.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

TEST(UavbsLearning, ProposedCpuServesEveryUserAtN20) {
  testing::TempDir dir;
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment("configs/uavbs/proposed_cpu.toml", {"run.seed=7"}), options).run();
  const auto history = nlohmann::json::parse(read_text_file(options.run_dir / "eval_history.json"));
  const auto& final_evaluation = history.back();
  const double connection = final_evaluation["connection_ratio"].get<double>();
  std::printf("proposed_cpu, N = 20, -4.4 dB, seed 7: connection %.3f, slots to full %s\n", connection,
              final_evaluation["steps_to_full"].dump().c_str());
  EXPECT_EQ(connection, 1.0);
  ASSERT_TRUE(final_evaluation["steps_to_full"].is_number());
  EXPECT_LE(final_evaluation["steps_to_full"].get<double>(), 9.0);
}

// The same preset on the native backend (algo.network.backend, tests/dqn checks it computes what
// the torch backend computes), trained as a population of seeds 1-4 in one process: every run
// serves every user in its final greedy evaluation, within the paper's 9 slots on average.
TEST(UavbsLearning, ProposedCpuOnTheNativeBackendServesEveryUserAtN20OnEachOfFourSeeds) {
  testing::TempDir dir;
  PopulationOptions options;
  options.root = dir.path() / "population";
  const std::vector<PopulationRun> runs = train_population(
      "configs/uavbs/proposed_cpu.toml", {"algo.network.backend=\"native\"", "trainer.progress=\"none\""}, {1, 2, 3, 4},
      options);
  double slots = 0.0;
  for (const PopulationRun& run : runs) {
    ASSERT_EQ(run.error, "") << "seed " << run.seed;
    const auto history = nlohmann::json::parse(read_text_file(run.run_dir / "eval_history.json"));
    const auto& final_evaluation = history.back();
    const double connection = final_evaluation["connection_ratio"].get<double>();
    std::printf("proposed_cpu, native backend, N = 20, -4.4 dB, seed %llu: connection %.3f, slots to full %s\n",
                static_cast<unsigned long long>(run.seed), connection, final_evaluation["steps_to_full"].dump().c_str());
    EXPECT_EQ(connection, 1.0) << "seed " << run.seed;
    ASSERT_TRUE(final_evaluation["steps_to_full"].is_number()) << "seed " << run.seed;
    slots += final_evaluation["steps_to_full"].get<double>();
  }
  EXPECT_LE(slots / static_cast<double>(runs.size()), 9.0);
}

}  // namespace
}  // namespace marl
