// Learning tests of value decomposition: the two-step game of the QMIX paper (Rashid et al.,
// 2018, Section 6.1), trained on uniformly random play and then acted greedily. The optimum is
// game 1's joint action (1, 1), a return of 8. VDN's additive values fit game 1's table
// [[0, 1], [1, 8]] as 2.5 + row + column effects, valuing (1, 1) at about 6.5 < 7, so it picks the
// safe game 0 (return 7); QMIX's monotonic mixer represents the 8 and takes it.

#include <gtest/gtest.h>

#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using marl::testing::final_greedy_return;
using marl::testing::TempDir;

TEST(ValueDecompositionLearning, QmixFindsTheOptimumOfTheTwoStepGameWhereVdnSettlesForSeven) {
  TempDir dir;
  for (int seed = 1; seed <= 3; ++seed) {
    const std::string s = std::to_string(seed);
    const double vdn = final_greedy_return("configs/tests/two_step_vdn.toml", {"run.seed=" + s}, dir.path() / ("vdn" + s));
    const double qmix = final_greedy_return("configs/tests/two_step_qmix.toml", {"run.seed=" + s}, dir.path() / ("qmix" + s));
    std::printf("two-step game, seed %d: greedy return VDN %.1f, QMIX %.1f\n", seed, vdn, qmix);
    EXPECT_EQ(vdn, 7.0) << "seed " << seed;
    EXPECT_EQ(qmix, 8.0) << "seed " << seed;
  }
}

}  // namespace
}  // namespace marl
