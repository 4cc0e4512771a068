// Populations (marl train --seeds, framework/train/population.h): the seed lists, each run folder
// against the separate run of its seed, resume, and runs that fail alone.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/population.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;
using marl::testing::without_wall_clock;

TEST(Population, ParsesSeedListsAndRefusesBadOnes) {
  EXPECT_THAT(parse_seed_list("1-3,7"), ElementsAre(1, 2, 3, 7));
  EXPECT_THAT(parse_seed_list("5"), ElementsAre(5));
  EXPECT_THAT(parse_seed_list("9,2,0"), ElementsAre(9, 2, 0));
  for (const char* bad : {"", "a", "1-", "-2", "1,,2", "1.5", "2 3"})
    EXPECT_THAT(error_of([&] { parse_seed_list(bad); }), HasSubstr("is not a seed")) << bad;
  EXPECT_THAT(error_of([] { parse_seed_list("4-2"); }), HasSubstr("runs backwards"));
  EXPECT_THAT(error_of([] { parse_seed_list("1-3,2"); }), HasSubstr("seed 2 is given twice"));
  EXPECT_THAT(error_of([] { parse_seed_list("0-5000"); }), HasSubstr("over 4,096 seeds"));
}

// A short noisy climbing game with the DQN learner (the native backend unless told otherwise):
// the environment's rewards depend on the seed, so every run differs, and any mix-up of two
// runs' networks, buffers or streams shows in the numbers.
std::string dqn_config(const std::string& backend) {
  return "[run]\nseed = 1\nname = \"population\"\n"
         "[trainer]\nepisodes = 90\neval_every = 30\neval_episodes = 3\ncheckpoint_every = 30\nprogress = \"none\"\n"
         "threads = 1\n"
         "[scenario]\nname = \"matrix_game\"\nsteps = 5\nnoise_std = 1.0\n"
         "[algo]\nname = \"dqn\"\nnetwork.hidden = [16, 16]\nbatch_size = 16\nreplay.capacity = 400\n"
         "replay.warmup = 32\nlearning_rate = 0.01\nnetwork.backend = \"" +
         backend + "\"\n";
}

// `checkpoints`: also the same checkpoint files by name (not after a stop, which adds one).
void expect_same_run(const fs::path& separate, const fs::path& member, bool checkpoints = true) {
  SCOPED_TRACE(member.string());
  EXPECT_EQ(without_wall_clock(separate / "train.csv"), without_wall_clock(member / "train.csv"));
  EXPECT_EQ(read_text_file(separate / "eval.csv"), read_text_file(member / "eval.csv"));
  EXPECT_EQ(read_text_file(separate / "config.toml"), read_text_file(member / "config.toml"));
  const auto a = nlohmann::json::parse(read_text_file(separate / "summary.json"));
  const auto b = nlohmann::json::parse(read_text_file(member / "summary.json"));
  EXPECT_EQ(a["final_eval"], b["final_eval"]);
  EXPECT_EQ(a["seed"], b["seed"]);
  if (!checkpoints) return;
  std::vector<std::string> names_a, names_b;
  for (const auto& entry : fs::directory_iterator(separate / "checkpoints")) names_a.push_back(entry.path().filename());
  for (const auto& entry : fs::directory_iterator(member / "checkpoints")) names_b.push_back(entry.path().filename());
  std::sort(names_a.begin(), names_a.end());
  std::sort(names_b.begin(), names_b.end());
  EXPECT_EQ(names_a, names_b);
}

// Each run of a population writes, number for number, what the separate run of its seed writes,
// with either backend, although the three train at the same time in one process.
TEST(Population, EachRunFolderEqualsTheSeparateRunOfItsSeed) {
  for (const std::string backend : {"native", "torch"}) {
    SCOPED_TRACE(backend);
    TempDir dir;
    const fs::path config = dir.write("dqn.toml", dqn_config(backend));
    PopulationOptions options;
    options.root = dir.path() / "population";
    options.cores = 2;
    const std::vector<PopulationRun> runs = train_population(config.string(), {}, {4, 2, 9}, options);
    ASSERT_EQ(runs.size(), 3u);
    for (const PopulationRun& run : runs) {
      ASSERT_EQ(run.error, "");
      EXPECT_TRUE(run.outcome.finished);
      EXPECT_EQ(run.run_dir, options.root / ("seed_" + std::to_string(run.seed)));
      TrainOptions separate;
      separate.run_dir = dir.path() / ("separate_" + std::to_string(run.seed));
      Trainer(load_experiment(config.string(), {"run.seed=" + std::to_string(run.seed)}), separate).run();
      expect_same_run(separate.run_dir, run.run_dir);
    }
    // The seeds differ, so the runs do (the evaluations share their seeds and may agree).
    EXPECT_NE(without_wall_clock(runs[0].run_dir / "train.csv"), without_wall_clock(runs[1].run_dir / "train.csv"));
  }
}

// Stopped after 40 episodes and resumed, a population ends where an uninterrupted one does; a
// run that cannot start (its folder holds another run) fails alone.
TEST(Population, ResumesEveryRunAndARunThatFailsStopsNoOther) {
  TempDir dir;
  const fs::path config = dir.write("dqn.toml", dqn_config("native"));
  PopulationOptions straight;
  straight.root = dir.path() / "straight";
  train_population(config.string(), {}, {1, 2}, straight);

  PopulationOptions interrupted;
  interrupted.root = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 40;
  for (const PopulationRun& run : train_population(config.string(), {}, {1, 2}, interrupted))
    EXPECT_FALSE(run.outcome.finished);
  interrupted.stop_after_episodes = -1;
  interrupted.resume = true;
  for (const PopulationRun& run : train_population(config.string(), {}, {1, 2}, interrupted)) {
    EXPECT_TRUE(run.outcome.finished);
    expect_same_run(straight.root / ("seed_" + std::to_string(run.seed)), run.run_dir, /*checkpoints=*/false);
  }

  PopulationOptions blocked;
  blocked.root = dir.path() / "blocked";
  dir.write("blocked/seed_2/notes.txt", "someone else's files");
  const std::vector<PopulationRun> runs = train_population(config.string(), {}, {1, 2, 3}, blocked);
  EXPECT_EQ(runs[0].error, "");
  EXPECT_THAT(runs[1].error, HasSubstr("already holds a run"));
  EXPECT_EQ(runs[2].error, "");
  EXPECT_TRUE(runs[0].outcome.finished);
  EXPECT_TRUE(runs[2].outcome.finished);
  expect_same_run(straight.root / "seed_1", runs[0].run_dir);
}

TEST(Population, RefusesAnInvalidExperimentBeforeAnyRunStarts) {
  TempDir dir;
  const fs::path config = dir.write("dqn.toml", dqn_config("native"));
  PopulationOptions options;
  options.root = dir.path() / "population";
  EXPECT_THAT(error_of([&] { train_population(config.string(), {"algo.batch_size=0"}, {1, 2}, options); }),
              HasSubstr("batch_size"));
  EXPECT_FALSE(fs::exists(options.root));
}

}  // namespace
}  // namespace marl
