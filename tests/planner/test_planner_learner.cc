// The planner learner on the task_allocation scenario, through the Trainer, against the random
// learner.

#include <gtest/gtest.h>

#include <cstdio>
#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using marl::testing::TempDir;

const char* kCbbaPreset = "configs/task_allocation/cbba.toml";
const char* kPlannerPreset = "configs/task_allocation/planner.toml";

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

}  // namespace
}  // namespace marl
