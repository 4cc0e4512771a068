// Bootstrap confidence intervals against hand-computed cases.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "framework/train/statistics.h"

namespace marl {
namespace {

TEST(Bootstrap, ThreeValuesMatchTheExactResamplingDistribution) {
  // For {0, 0, 1} the resampled mean is k/3 with k ~ Binomial(3, 1/3):
  // P = 8/27, 12/27, 6/27, 1/27; cumulative 0.296, 0.741, 0.963, 1.
  // 90% interval: the 5% quantile is 0 and the 95% quantile 2/3 (0.963 >= 0.95);
  // 95% interval: the 97.5% quantile is 1 (0.963 < 0.975).
  const std::vector<double> values = {0, 0, 1};
  const auto ci90 = bootstrap_mean_ci(values, 0.90, 200000, 1);
  EXPECT_DOUBLE_EQ(ci90.mean, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(ci90.low, 0.0);
  EXPECT_DOUBLE_EQ(ci90.high, 2.0 / 3.0);
  const auto ci95 = bootstrap_mean_ci(values, 0.95, 200000, 1);
  EXPECT_DOUBLE_EQ(ci95.low, 0.0);
  EXPECT_DOUBLE_EQ(ci95.high, 1.0);
  EXPECT_EQ(ci95.count, 3);
}

TEST(Bootstrap, ConstantSamplesGiveADegenerateInterval) {
  const std::vector<double> values = {2.5, 2.5, 2.5, 2.5};
  const auto ci = bootstrap_mean_ci(values);
  EXPECT_DOUBLE_EQ(ci.low, 2.5);
  EXPECT_DOUBLE_EQ(ci.high, 2.5);
}

TEST(Bootstrap, NanIsLeftOutAndEmptyIsNan) {
  const std::vector<double> values = {1.0, NAN, 3.0};
  EXPECT_EQ(bootstrap_mean_ci(values).count, 2);
  EXPECT_DOUBLE_EQ(bootstrap_mean_ci(values).mean, 2.0);
  const std::vector<double> none = {NAN};
  EXPECT_TRUE(std::isnan(bootstrap_mean_ci(none).mean));
}

TEST(Bootstrap, NormalSampleCoversTheMeanAtAboutTheNominalWidth) {
  // For n = 400 standard normal values the 95% interval is about +-1.96/sqrt(400) = +-0.098.
  std::vector<double> values;
  std::uint64_t state = 7;
  for (int i = 0; i < 400; ++i) {
    // Box-Muller from a small LCG so the test does not depend on Rng internals.
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    const double u1 = ((state >> 11) + 1.0) * 0x1.0p-53;
    state = state * 6364136223846793005ULL + 1442695040888963407ULL;
    const double u2 = (state >> 11) * 0x1.0p-53;
    values.push_back(std::sqrt(-2 * std::log(u1)) * std::cos(2 * M_PI * u2));
  }
  const auto ci = bootstrap_mean_ci(values);
  EXPECT_NEAR(ci.high - ci.low, 2 * 0.098, 0.03);
  EXPECT_LT(ci.low, ci.mean);
  EXPECT_GT(ci.high, ci.mean);
}

}  // namespace
}  // namespace marl
