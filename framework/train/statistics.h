#pragma once
// Confidence intervals for reported metrics: the percentile bootstrap of the mean (Efron &
// Tibshirani, 1993), with a seeded generator so a report is reproducible.

#include <cstdint>
#include <span>

namespace marl {

struct ConfidenceInterval {
  double mean = 0.0;
  double low = 0.0;
  double high = 0.0;
  int count = 0;
};

// Resamples `values` with replacement `resamples` times; the interval is the (1-c)/2 and
// (1+c)/2 quantiles of the resampled means (lower empirical quantiles: the smallest mean whose
// cumulative share reaches the level). NaN values are left out. Empty input: all NaN, count 0.
ConfidenceInterval bootstrap_mean_ci(std::span<const double> values, double confidence = 0.95,
                                     int resamples = 10000, std::uint64_t seed = 0x5EED);

}  // namespace marl
