// The main job's preset learns: proposed_cpu (configs/uavbs/proposed_cpu.toml) trained on a fixed
// seed at N = 20 and -4.4 dB serves every user in its final greedy evaluation, within the
// paper's 9 slots (Fig. 10, N = 20).

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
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

}  // namespace
}  // namespace marl
