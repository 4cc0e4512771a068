#include "framework/train/statistics.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "framework/core/rng.h"

namespace marl {

ConfidenceInterval bootstrap_mean_ci(std::span<const double> values, double confidence, int resamples,
                                     std::uint64_t seed) {
  std::vector<double> defined;
  for (double v : values)
    if (!std::isnan(v)) defined.push_back(v);
  ConfidenceInterval interval;
  interval.count = static_cast<int>(defined.size());
  if (defined.empty()) {
    interval.mean = interval.low = interval.high = NAN;
    return interval;
  }
  double sum = 0.0;
  for (double v : defined) sum += v;
  interval.mean = sum / static_cast<double>(defined.size());
  Rng rng(seed);
  std::vector<double> means(static_cast<std::size_t>(std::max(resamples, 1)));
  for (auto& mean : means) {
    double resampled = 0.0;
    for (std::size_t i = 0; i < defined.size(); ++i) resampled += defined[rng.uniform_int(defined.size())];
    mean = resampled / static_cast<double>(defined.size());
  }
  std::sort(means.begin(), means.end());
  auto quantile = [&](double level) {
    const auto rank = static_cast<std::size_t>(std::ceil(level * static_cast<double>(means.size())));
    return means[std::clamp<std::size_t>(rank, 1, means.size()) - 1];
  };
  interval.low = quantile((1.0 - confidence) / 2.0);
  interval.high = quantile((1.0 + confidence) / 2.0);
  return interval;
}

}  // namespace marl
