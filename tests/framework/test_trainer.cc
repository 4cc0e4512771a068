// The trainer: run folder contents, evaluation, resume equivalence.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <nlohmann/json.hpp>
#include <sstream>

#include "framework/core/io.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

// A noisy repeated climbing game: rewards depend on the environment seed and the actions on the
// exploration stream, so any slip in seeding or resume shows up in the numbers.
std::string noisy_config(int episodes) {
  return "[run]\nseed = 3\n[trainer]\nepisodes = " + std::to_string(episodes) +
         "\neval_every = 50\neval_episodes = 4\ncheckpoint_every = 50\nprogress = \"none\"\n"
         "[scenario]\nname = \"matrix_game\"\nsteps = 5\nnoise_std = 1.0\n[algo]\nname = \"random\"\n";
}

// A CSV without its wall-clock column, which differs between runs by nature.
std::string without_wall_clock(const fs::path& path) {
  const TableFile table = TableFile::read(path, 0);
  std::istringstream in(read_text_file(path));
  std::string line, out;
  std::getline(in, line);
  std::vector<std::string> header;
  {
    std::stringstream fields(line);
    std::string field;
    while (std::getline(fields, field, ',')) header.push_back(field);
  }
  const auto wall = std::find(header.begin(), header.end(), "wall_s") - header.begin();
  in.clear();
  in.str(read_text_file(path));
  while (std::getline(in, line)) {
    std::stringstream fields(line);
    std::string field;
    for (long i = 0; std::getline(fields, field, ','); ++i)
      if (i != wall) out += field + ",";
    out += "\n";
  }
  return out;
}

TEST(Trainer, WritesCompleteRunFolder) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(120));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer trainer(load_experiment(config.string(), {}), options);
  const TrainOutcome outcome = trainer.run();
  EXPECT_TRUE(outcome.finished);
  EXPECT_EQ(outcome.episodes_done, 120);
  for (const char* file : {"config.toml", "train.csv", "eval.csv", "summary.json", "eval_history.json"})
    EXPECT_TRUE(fs::exists(options.run_dir / file)) << file;
  EXPECT_EQ(TableFile::read(options.run_dir / "train.csv", 120).size(), 120u);
  // Evaluations after episodes 50, 100 and the last one, 4 episodes each.
  EXPECT_EQ(TableFile::read(options.run_dir / "eval.csv", 12).size(), 12u);
  const auto summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
  EXPECT_EQ(summary["episodes"], 120);
  EXPECT_TRUE(summary["finished"].get<bool>());
  EXPECT_EQ(summary["final_eval"]["steps"]["mean"], 5.0);
  EXPECT_TRUE(fs::exists(options.run_dir / "checkpoints" / "episode_000000120.ckpt"));
  // The resolved config reloads to the same experiment.
  const Experiment reloaded = load_run_experiment(options.run_dir);
  EXPECT_EQ(reloaded.trainer.episodes, 120);
  EXPECT_EQ(reloaded.run_name, "noisy");
}

TEST(Trainer, RefusesToOverwriteARun) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(10));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {}), options).run();
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {}), options); }), HasSubstr("already holds a run"));
}

TEST(Trainer, ResumeAfterAKillMatchesAnUninterruptedRun) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(230));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}), straight).run();

  // A run that stops after 130 episodes, whose last checkpoint (130) is then lost, as if it had
  // been killed after episode 130 with the newest complete checkpoint at episode 100.
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 130;
  EXPECT_FALSE(Trainer(load_experiment(config.string(), {}), interrupted).run().finished);
  fs::remove(interrupted.run_dir / "checkpoints" / "episode_000000130.ckpt");
  ASSERT_TRUE(fs::exists(interrupted.run_dir / "checkpoints" / "episode_000000100.ckpt"));

  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  const TrainOutcome outcome = Trainer(load_experiment(config.string(), {}), interrupted).run();
  EXPECT_TRUE(outcome.finished);
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
  EXPECT_EQ(read_text_file(straight.run_dir / "eval.csv"), read_text_file(interrupted.run_dir / "eval.csv"));
  const auto a = nlohmann::json::parse(read_text_file(straight.run_dir / "summary.json"));
  const auto b = nlohmann::json::parse(read_text_file(interrupted.run_dir / "summary.json"));
  EXPECT_EQ(a["final_eval"], b["final_eval"]);
  EXPECT_EQ(a["train_return_last_tenth"], b["train_return_last_tenth"]);
}

TEST(Trainer, ResumeSkipsACorruptedNewestCheckpoint) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(150));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}), straight).run();
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 100;
  Trainer(load_experiment(config.string(), {}), interrupted).run();
  write_file_atomically(interrupted.run_dir / "checkpoints" / "episode_000000100.ckpt", std::string("garbage"));
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  Trainer(load_experiment(config.string(), {}), interrupted).run();
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
}

TEST(Trainer, ResumeRefusesAChangedExperimentButAllowsMoreEpisodes) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(60));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {}), options).run();
  options.resume = true;
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {"scenario.noise_std=2.0"}), options); }),
              HasSubstr("the config differs"));
  const TrainOutcome outcome = Trainer(load_experiment(config.string(), {"trainer.episodes=80"}), options).run();
  EXPECT_EQ(outcome.episodes_done, 80);
  EXPECT_EQ(TableFile::read(options.run_dir / "train.csv", 80).size(), 80u);
}

TEST(Trainer, EvaluationIsReproducibleAndIndependentOfTraining) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(10));
  const Experiment e = load_experiment(config.string(), {});
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto learner = e.algorithm->make(env->spec(), e.algo_params, LearnerContext{});
  const auto first = evaluate(*env, *learner, 100, 5);
  Rng rng(1);
  run_episode(*env, *learner, ActMode::Explore, rng, 77, true);
  const auto second = evaluate(*env, *learner, 100, 5);
  ASSERT_EQ(first.size(), 5u);
  for (std::size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(first[i].agent_returns, second[i].agent_returns);
    EXPECT_EQ(first[i].seed, 100 + i);
  }
}

TEST(Trainer, SummarizeSkipsUndefinedValues) {
  std::vector<EpisodeResult> results(3);
  results[0].metrics.scalars["steps_to_full"] = 4;
  results[1].metrics.scalars["steps_to_full"] = NAN;
  results[2].metrics.scalars["steps_to_full"] = 6;
  const auto summary = summarize(results);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("mean"), 5.0);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("defined"), 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("std"), std::sqrt(2.0));
}

TEST(TableFile, AddsLateColumnsAndRoundTrips) {
  TempDir dir;
  TableFile table({"episode"});
  table.add_row({{"episode", 1}, {"return", 0.1}});
  table.add_row({{"episode", 2}, {"return", 1.0 / 3.0}, {"loss", 2.5}});
  table.add_row({{"episode", 3}, {"return", NAN}});
  EXPECT_EQ(table.to_csv(), "episode,return,loss\n1,0.1,\n2,0.3333333333333333,2.5\n3,,\n");
  table.write(dir.path() / "t.csv");
  const TableFile back = TableFile::read(dir.path() / "t.csv", 2);
  EXPECT_EQ(back.size(), 2u);
  EXPECT_EQ(back.rows()[1].at("return"), "0.3333333333333333");
  EXPECT_THAT(error_of([&] { TableFile::read(dir.path() / "t.csv", 4); }), HasSubstr("has 3 rows, the checkpoint expects 4"));
}

}  // namespace
}  // namespace marl
