// The marl binary end to end: list, train, eval, check-env, and bad input.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <sys/wait.h>

#include "framework/core/io.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::Not;
using marl::testing::TempDir;

using Result = marl::testing::CommandResult;

Result run_marl(const std::string& arguments) {
  return marl::testing::run_command(std::string(MARL_BINARY_PATH) + " " + arguments);
}

TEST(Cli, ListShowsBuiltinsAndPluginScenarios) {
  const Result plain = run_marl("list");
  EXPECT_EQ(plain.exit_code, 0) << plain.output;
  EXPECT_THAT(plain.output, HasSubstr("matrix_game"));
  EXPECT_THAT(plain.output, HasSubstr("random"));
  EXPECT_THAT(plain.output, HasSubstr("trainer.episodes"));
  EXPECT_THAT(plain.output, Not(HasSubstr("corridor —")));
  // Reals in their shortest exact form: no default prints as 0.10000000000000001.
  EXPECT_THAT(plain.output, Not(ContainsRegex("[0-9]\\.[0-9]{15,}")));
  const Result with_plugin = run_marl(std::string("--plugin ") + MARL_EXAMPLE_PLUGIN_PATH + " list scenarios");
  EXPECT_EQ(with_plugin.exit_code, 0) << with_plugin.output;
  EXPECT_THAT(with_plugin.output, HasSubstr("corridor"));
  EXPECT_THAT(with_plugin.output, HasSubstr("[plugin "));
}

TEST(Cli, TrainWritesARunFolderAndEvalReadsIt) {
  TempDir dir;
  const std::string run = (dir.path() / "climbing").string();
  const Result train = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=300 --set trainer.progress=none --out " + run);
  ASSERT_EQ(train.exit_code, 0) << train.output;
  EXPECT_THAT(train.output, HasSubstr("final greedy evaluation"));
  for (const char* file : {"config.toml", "train.csv", "eval.csv", "summary.json"})
    EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(run) / file)) << file;
  const Result eval = run_marl("eval " + run + " --episodes 3");
  EXPECT_EQ(eval.exit_code, 0) << eval.output;
  EXPECT_THAT(eval.output, HasSubstr("after 300 training episodes; 3 greedy episodes"));
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(run) / "evaluation.json"));
  const Result again = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=300 --out " + run);
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_THAT(again.output, HasSubstr("already holds a run"));
}

// `marl train --seeds`: one run folder per seed, a line per run, a failing run named with its
// seed and a non-zero exit; a bad seed list is refused before anything trains.
TEST(Cli, TrainWithSeedsWritesOneRunFolderPerSeed) {
  TempDir dir;
  const std::string root = (dir.path() / "population").string();
  const Result train = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=50 --seeds 2,5 --out " + root);
  ASSERT_EQ(train.exit_code, 0) << train.output;
  EXPECT_THAT(train.output, HasSubstr("seed 2: " + root + "/seed_2 (50 episodes"));
  EXPECT_THAT(train.output, HasSubstr("seed 5: " + root + "/seed_5 (50 episodes"));
  EXPECT_THAT(train.output, HasSubstr("2 runs in"));
  EXPECT_THAT(read_text_file(std::filesystem::path(root) / "seed_5" / "config.toml"), HasSubstr("seed = 5"));
  const Result again = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=50 --seeds 5-6 --out " + root);
  EXPECT_EQ(again.exit_code, 1);
  EXPECT_THAT(again.output, HasSubstr("seed 5: FAILED:"));
  EXPECT_THAT(again.output, HasSubstr("1 of 2 runs of the population failed"));
  EXPECT_TRUE(std::filesystem::exists(std::filesystem::path(root) / "seed_6" / "summary.json"));
  const Result bad = run_marl("train configs/matrix_game/climbing.toml --seeds 3-1 --out " + root + "_bad");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.output, HasSubstr("--seeds '3-1': the range '3-1' runs backwards"));
  EXPECT_FALSE(std::filesystem::exists(root + "_bad"));
}

// `marl compare` pools runs into an interval only when they differ in nothing but their seed:
// two seeds of one method share a column, a run with another payoff is not pooled with them.
TEST(Cli, CompareBandsOnlyRunsThatDifferInTheirSeed) {
  TempDir dir;
  const std::string base = "train configs/matrix_game/climbing.toml --set trainer.episodes=20 --set trainer.eval_every=0 "
                           "--set trainer.progress=none ";
  const std::string a = (dir.path() / "seed1").string(), b = (dir.path() / "seed2").string(),
                    c = (dir.path() / "other").string();
  ASSERT_EQ(run_marl(base + "--set run.seed=1 --out " + a).exit_code, 0);
  ASSERT_EQ(run_marl(base + "--set run.seed=2 --set trainer.threads=1 --out " + b).exit_code, 0);
  ASSERT_EQ(run_marl(base + "--set scenario.steps=2 --out " + c).exit_code, 0);
  const Result three = run_marl("compare " + a + " " + b + " " + c + " --metrics return");
  ASSERT_EQ(three.exit_code, 0) << three.output;
  EXPECT_THAT(three.output, HasSubstr("random x2: mean [95% CI] (n)"));
  EXPECT_THAT(three.output, Not(HasSubstr("x3")));
  EXPECT_THAT(three.output, ContainsRegex("return .* \\(2\\)"));
  const Result different = run_marl("compare " + a + " " + c + " --metrics return");
  ASSERT_EQ(different.exit_code, 0) << different.output;
  EXPECT_THAT(different.output, Not(HasSubstr("95% CI")));
  EXPECT_THAT(different.output, HasSubstr("differ in more than their seed"));
}

TEST(Cli, BadConfigsExitNonZeroWithOneMessage) {
  TempDir dir;
  const auto typo = dir.write("typo.toml", "extends = \"" + std::filesystem::absolute("configs/matrix_game/climbing.toml").string() +
                                               "\"\n[scenario]\nstep = 3\n");
  const Result result = run_marl("train " + typo.string());
  EXPECT_EQ(result.exit_code, 1);
  EXPECT_THAT(result.output, HasSubstr("typo.toml:3:1: unknown key 'scenario.step' (did you mean 'scenario.steps'?)"));
  EXPECT_EQ(std::count(result.output.begin(), result.output.end(), '\n'), 1) << result.output;

  const Result bad_set = run_marl("train configs/matrix_game/climbing.toml --set trainer.episodes=-3");
  EXPECT_EQ(bad_set.exit_code, 1);
  EXPECT_THAT(bad_set.output, HasSubstr("--set trainer.episodes=-3: trainer.episodes: expected an integer >= 1, got -3"));
  const Result missing = run_marl("train /nonexistent.toml");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.output, HasSubstr("config file not found"));
  const Result no_command = run_marl("frobnicate");
  EXPECT_NE(no_command.exit_code, 0);
  EXPECT_THAT(no_command.output, HasSubstr("unknown command 'frobnicate'"));
  const Result typo_command = run_marl("--plugin " + std::string(MARL_EXAMPLE_PLUGIN_PATH) + " trian configs/x.toml");
  EXPECT_NE(typo_command.exit_code, 0);
  EXPECT_THAT(typo_command.output, HasSubstr("unknown command 'trian', did you mean 'train'?"));
}

TEST(Cli, CheckEnvPassesForBuiltinAndPlugin) {
  const Result builtin = run_marl("check-env matrix_game");
  EXPECT_EQ(builtin.exit_code, 0) << builtin.output;
  EXPECT_THAT(builtin.output, HasSubstr("all checks passed"));
  const Result plugin = run_marl(std::string("--plugin ") + MARL_EXAMPLE_PLUGIN_PATH + " check-env corridor --set agents=3");
  EXPECT_EQ(plugin.exit_code, 0) << plugin.output;
  for (const char* preset : {"configs/uavbs/default.toml", "configs/uavbs/walls.toml"}) {
    const Result uavbs = run_marl(std::string("check-env uavbs --config ") + preset);
    EXPECT_EQ(uavbs.exit_code, 0) << preset << "\n" << uavbs.output;
    EXPECT_THAT(uavbs.output, HasSubstr("all checks passed")) << preset;
  }
  const Result mismatch = run_marl("check-env matrix_game --config configs/uavbs/default.toml");
  EXPECT_EQ(mismatch.exit_code, 1);
  EXPECT_THAT(mismatch.output, HasSubstr("its [scenario] is 'uavbs', not 'matrix_game'"));
  const Result bad = run_marl("check-env matrix_game --set steps=0");
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_THAT(bad.output, HasSubstr("scenario.steps"));
}

}  // namespace
}  // namespace marl
