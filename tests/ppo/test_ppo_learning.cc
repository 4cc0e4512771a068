// Learning test of IPPO and MAPPO: simple spread (3 agents, configs/tests/spread_{ippo,mappo}.toml,
// 2,000 episodes collected 8 at a time), the mean greedy return over 20 evaluation episodes
// averaged over seeds 1-3 beats the random learner's on the same episodes by at least 10 (the
// random policy scores about -53, the trained ones about -36).

#include <gtest/gtest.h>

#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using marl::testing::final_greedy_return;
using marl::testing::TempDir;

TEST(PpoLearning, IppoAndMappoBeatRandomOnSpreadAcrossThreeSeeds) {
  TempDir dir;
  const int seeds = 3;
  double random = 0, ippo = 0, mappo = 0;
  for (int seed = 1; seed <= seeds; ++seed) {
    const std::string s = std::to_string(seed);
    const double r = final_greedy_return("configs/tests/spread_random.toml", {"run.seed=" + s}, dir.path() / ("random" + s));
    const double i = final_greedy_return("configs/tests/spread_ippo.toml", {"run.seed=" + s}, dir.path() / ("ippo" + s));
    const double m = final_greedy_return("configs/tests/spread_mappo.toml", {"run.seed=" + s}, dir.path() / ("mappo" + s));
    std::printf("spread (3 agents), seed %d: mean greedy return, random %.2f, IPPO %.2f, MAPPO %.2f\n", seed, r, i, m);
    random += r / seeds;
    ippo += i / seeds;
    mappo += m / seeds;
  }
  std::printf("spread (3 agents), mean over %d seeds: random %.2f, IPPO %.2f (+%.2f), MAPPO %.2f (+%.2f)\n", seeds, random,
              ippo, ippo - random, mappo, mappo - random);
  EXPECT_GT(ippo - random, 10.0);
  EXPECT_GT(mappo - random, 10.0);
}

}  // namespace
}  // namespace marl
