// Learning tests of the value-based learners: each trains with fixed seeds in bounded time and
// asserts that the learner learns what it should.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using marl::testing::TempDir;

TrainOutcome train(const std::string& config, const std::vector<std::string>& sets, const std::filesystem::path& dir) {
  TrainOptions options;
  options.run_dir = dir;
  return Trainer(load_experiment(config, sets), options).run();
}

nlohmann::json eval_history(const std::filesystem::path& run) {
  return nlohmann::json::parse(read_text_file(run / "eval_history.json"));
}

// Mean of a train.csv column over rows [first, last).
double column_mean(const std::filesystem::path& csv, std::size_t rows, const std::string& column, std::size_t first,
                   std::size_t last) {
  const TableFile table = TableFile::read(csv, rows);
  double sum = 0;
  for (std::size_t i = first; i < last; ++i) sum += std::stod(table.rows()[i].at(column));
  return sum / static_cast<double>(last - first);
}

// The final greedy evaluation (20 episodes) after 400 training episodes, against the 9 steps
// of greedy episodes before learning (configs/tests/cartpole_dqn.toml says why the preset
// favours keeping a policy over reaching 500).
TEST(DqnLearning, CartPoleFinalGreedyReturnExceeds100) {
  TempDir dir;
  train("configs/tests/cartpole_dqn.toml", {}, dir.path() / "run");
  const auto history = eval_history(dir.path() / "run");
  double best = 0;
  for (const auto& entry : history) best = std::max(best, entry["return"].get<double>());
  const double final_return = history.back()["return"].get<double>();
  std::printf("cartpole: final mean greedy return over 20 episodes %.1f after %lld episodes (best %.1f)\n", final_return,
              static_cast<long long>(history.back()["train_episode"].get<std::int64_t>()), best);
  EXPECT_EQ(history.back()["train_episode"].get<std::int64_t>(), 400);
  EXPECT_GE(final_return, 100.0);
}

// The penalty game with its optima at (0, 1) and (2, 2) (configs/tests/penalty_dqn.toml), so
// that tied Q-values (argmax 0 for both) miss them. Seeds 2-6: on each, the untrained greedy
// policy (the evaluation at episode 0) is suboptimal, which the test checks first, so only
// learning can make the final evaluation optimal. (On seed 1 the untrained policy happens to
// play (2, 2).)
TEST(DqnLearning, IndependentDqnFindsTheOptimumOfThePenaltyGame) {
  TempDir dir;
  for (int seed = 2; seed <= 6; ++seed) {
    const auto run = dir.path() / std::to_string(seed);
    train("configs/tests/penalty_dqn.toml", {"run.seed=" + std::to_string(seed)}, run);
    const auto history = eval_history(run);
    ASSERT_GE(history.size(), 2u);
    ASSERT_EQ(history.front()["train_episode"].get<int>(), 0);
    const double untrained = history.front()["optimal_rate"].get<double>();
    const double trained = history.back()["optimal_rate"].get<double>();
    std::printf("penalty game, seed %d: greedy optimal rate %.2f untrained, %.2f after %d episodes (payoff %.1f)\n",
                seed, untrained, trained, history.back()["train_episode"].get<int>(),
                history.back()["payoff_mean"].get<double>());
    ASSERT_LT(untrained, 1.0) << "seed " << seed << ": the untrained policy is already optimal, nothing to learn";
    EXPECT_EQ(trained, 1.0) << "seed " << seed;
  }
}

TEST(DqnLearning, DoubleDqnGoesLeftLessOftenThanDqnEarlyOn) {
  TempDir dir;
  const int seeds = 5;
  const std::size_t episodes = 300;
  double dqn = 0, double_dqn = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const std::string s = "run.seed=" + std::to_string(seed);
    const auto a = dir.path() / ("dqn" + std::to_string(seed));
    const auto b = dir.path() / ("double" + std::to_string(seed));
    train("configs/tests/chain_maxbias_dqn.toml", {s}, a);
    train("configs/tests/chain_maxbias_double.toml", {s}, b);
    dqn += column_mean(a / "train.csv", episodes, "left_rate", 0, episodes) / seeds;
    double_dqn += column_mean(b / "train.csv", episodes, "left_rate", 0, episodes) / seeds;
  }
  std::printf("maximisation bias: left rate over the first %zu episodes, DQN %.3f, Double DQN %.3f\n", episodes, dqn,
              double_dqn);
  EXPECT_GT(dqn - double_dqn, 0.2);
}

}  // namespace
}  // namespace marl

namespace marl {
namespace {

// The paper's learner (Double DQN + per-agent PER): a run stopped after 70 episodes and resumed
// from its checkpoint at 60 (the one at 70 is lost, as if killed) ends with exactly the
// results of a run that was never stopped.
TEST(DqnResume, PerLearnerResumesToTheSameResults) {
  TempDir dir;
  const std::vector<std::string> sets = {
      "trainer.episodes=120", "trainer.eval_every=30", "trainer.checkpoint_every=30", "scenario.steps=5",
      "scenario.noise_std=1.0", "algo.target=double", "algo.replay.kind=prioritized", "algo.replay.priority=per_agent",
      "algo.gamma=0.9", "algo.replay.warmup=50", "algo.replay.capacity=400"};
  const std::string config = "configs/tests/penalty_dqn.toml";
  train(config, sets, dir.path() / "straight");
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 70;
  Trainer(load_experiment(config, sets), interrupted).run();
  std::filesystem::remove(interrupted.run_dir / "checkpoints" / "episode_000000070.ckpt");
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  Trainer(load_experiment(config, sets), interrupted).run();
  const auto a = TableFile::read(dir.path() / "straight" / "train.csv", 120);
  const auto b = TableFile::read(interrupted.run_dir / "train.csv", 120);
  for (std::size_t row = 0; row < 120; ++row)
    for (const char* column : {"return", "loss", "td_abs_mean", "epsilon", "beta", "replay_size"}) {
      const auto& ra = a.rows()[row];
      const auto& rb = b.rows()[row];
      ASSERT_EQ(ra.count(column), rb.count(column)) << column << " row " << row;
      if (ra.count(column)) {
        EXPECT_EQ(ra.at(column), rb.at(column)) << column << " row " << row;
      }
    }
  EXPECT_EQ(read_text_file(dir.path() / "straight" / "eval.csv"), read_text_file(interrupted.run_dir / "eval.csv"));
}

}  // namespace
}  // namespace marl
