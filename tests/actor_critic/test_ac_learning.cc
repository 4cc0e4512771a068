// Learning tests of the actor-critic learners: fixed seeds, bounded time (each well under a
// minute on a 2-core machine), the measured numbers printed.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using marl::testing::TempDir;

nlohmann::json train(const std::string& config, const std::vector<std::string>& sets, const std::filesystem::path& dir) {
  TrainOptions options;
  options.run_dir = dir;
  Trainer(load_experiment(config, sets), options).run();
  return nlohmann::json::parse(read_text_file(dir / "eval_history.json"));
}

// The mean greedy return of the last evaluation of a run.
double final_return(const nlohmann::json& history) { return history.back()["return"].get<double>(); }

// The climbing game is not the IAC learning test: independent policy-gradient learners that
// start uniform climb to the payoff-7 equilibrium (1, 1) (action 2 is best against a uniform
// partner, then (1, 2), then (1, 1)), as Claus & Boutilier (1998) describe for independent
// learners, and never reach the optimum (0, 0) = 11 with 3 seeds x 3000 episodes. This test
// records that behaviour (a pure equilibrium, payoff >= 7); the learning test of IAC is the
// return on spread below.
TEST(ActorCriticLearning, IacSettlesOnAPureEquilibriumOfTheClimbingGame) {
  TempDir dir;
  const int seeds = 3;
  for (int seed = 1; seed <= seeds; ++seed) {
    const auto history = train("configs/tests/climbing_iac.toml", {"run.seed=" + std::to_string(seed)},
                               dir.path() / std::to_string(seed));
    const double rate = history.back()["optimal_rate"].get<double>();
    const double payoff = history.back()["payoff_mean"].get<double>();
    std::printf("climbing game, IAC seed %d: greedy optimal rate %.2f, payoff %.1f (optimum 11)\n", seed, rate, payoff);
    EXPECT_GE(payoff, 7.0);
  }
}

// IAC on spread (3 agents, 2000 episodes): the greedy return on the 20 evaluation episodes must
// beat the random learner's on the same episodes by at least 8.
TEST(ActorCriticLearning, IacReachesAReturnOnSpread) {
  TempDir dir;
  const double random = final_return(train("configs/tests/spread_random.toml", {}, dir.path() / "random"));
  const auto history = train("configs/tests/spread_iac.toml", {}, dir.path() / "iac");
  const double iac = final_return(history);
  std::printf("spread (3 agents): mean greedy return over 20 evaluation episodes, random %.2f, IAC %.2f\n", random, iac);
  EXPECT_GT(iac - random, 8.0);
}

// MADDPG on spread (3 agents, 300 episodes per seed): the greedy return on the 20 evaluation
// episodes, averaged over seeds 1-3, must beat the random learner's by at least 8.
TEST(ActorCriticLearning, MaddpgImprovesSpreadOverRandomAcrossThreeSeeds) {
  TempDir dir;
  const int seeds = 3;
  double random = 0, maddpg = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const std::string s = "run.seed=" + std::to_string(seed);
    const double r = final_return(train("configs/tests/spread_random.toml", {s}, dir.path() / ("random" + s)));
    const double m = final_return(train("configs/tests/spread_maddpg.toml", {s}, dir.path() / ("maddpg" + s)));
    std::printf("spread (3 agents), seed %d: mean greedy return, random %.2f, MADDPG %.2f\n", seed, r, m);
    random += r / seeds;
    maddpg += m / seeds;
  }
  std::printf("spread (3 agents), mean over %d seeds: random %.2f, MADDPG %.2f, improvement %.2f\n", seeds, random,
              maddpg, maddpg - random);
  EXPECT_GT(maddpg - random, 8.0);
}

}  // namespace
}  // namespace marl
