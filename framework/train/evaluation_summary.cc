#include "framework/train/evaluation_summary.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "framework/train/statistics.h"

namespace marl {

std::vector<double> aligned_series(const std::vector<double>& series, std::size_t length) {
  if (series.empty()) return {};
  std::vector<double> aligned(length, series.back());
  std::copy_n(series.begin(), std::min(series.size(), length), aligned.begin());
  return aligned;
}

std::map<std::string, SeriesSummary> summarize_series(const std::vector<EpisodeResult>& results, std::size_t length) {
  std::map<std::string, std::vector<std::vector<double>>> aligned;  // name -> episode -> slot
  for (const auto& result : results)
    for (const auto& [name, series] : result.metrics.series) {
      auto& episodes = aligned[name];
      if (!series.empty()) episodes.push_back(aligned_series(series, length));
    }
  std::map<std::string, SeriesSummary> summary;
  for (const auto& [name, episodes] : aligned) {
    SeriesSummary& out = summary[name];
    out.episodes = static_cast<int>(episodes.size());
    for (std::size_t slot = 0; slot < (episodes.empty() ? 0 : length); ++slot) {
      std::vector<double> values;
      for (const auto& episode : episodes)
        if (!std::isnan(episode[slot])) values.push_back(episode[slot]);
      double mean = NAN, deviation = NAN, low = NAN, high = NAN;
      if (!values.empty()) {
        const auto [smallest, largest] = std::minmax_element(values.begin(), values.end());
        double sum = 0.0, squares = 0.0;
        for (double v : values) sum += v;
        mean = sum / values.size();
        for (double v : values) squares += (v - mean) * (v - mean);
        deviation = values.size() > 1 ? std::sqrt(squares / (values.size() - 1)) : 0.0;
        if (*smallest == *largest) {
          low = high = *smallest;  // every resample has this mean
        } else {
          const ConfidenceInterval ci = bootstrap_mean_ci(values, 0.95, 2000);
          low = ci.low;
          high = ci.high;
        }
      }
      out.mean.push_back(mean);
      out.std.push_back(deviation);
      out.ci95_low.push_back(low);
      out.ci95_high.push_back(high);
    }
  }
  return summary;
}

std::map<std::string, std::map<std::string, double>> summarize(const std::vector<EpisodeResult>& results) {
  std::map<std::string, std::vector<double>> columns;
  for (const auto& result : results) {
    columns["return"].push_back(result.return_mean);
    columns["steps"].push_back(result.steps);
    for (const auto& [key, value] : result.metrics.scalars) columns[key].push_back(value);
  }
  std::map<std::string, std::map<std::string, double>> summary;
  for (const auto& [key, values] : columns) {
    std::vector<double> defined;
    for (double v : values)
      if (!std::isnan(v)) defined.push_back(v);
    auto& entry = summary[key];
    entry["count"] = static_cast<double>(defined.size());
    entry["defined"] = values.empty() ? 0.0 : static_cast<double>(defined.size()) / values.size();
    if (defined.empty()) {
      entry["mean"] = entry["std"] = entry["min"] = entry["max"] = entry["ci95_low"] = entry["ci95_high"] = NAN;
      continue;
    }
    double sum = 0.0;
    for (double v : defined) sum += v;
    const double mean = sum / defined.size();
    double squares = 0.0;
    for (double v : defined) squares += (v - mean) * (v - mean);
    entry["mean"] = mean;
    entry["std"] = defined.size() > 1 ? std::sqrt(squares / (defined.size() - 1)) : 0.0;
    entry["min"] = *std::min_element(defined.begin(), defined.end());
    entry["max"] = *std::max_element(defined.begin(), defined.end());
    const ConfidenceInterval ci = bootstrap_mean_ci(defined, 0.95, 2000);
    entry["ci95_low"] = ci.low;
    entry["ci95_high"] = ci.high;
  }
  return summary;
}

std::map<std::string, double> result_numbers(const EpisodeResult& result) {
  std::map<std::string, double> numbers;
  numbers["steps"] = result.steps;
  numbers["return"] = result.return_mean;
  for (std::size_t agent = 0; agent < result.agent_returns.size(); ++agent)
    numbers[fmt::format("return_agent_{}", agent)] = result.agent_returns[agent];
  for (const auto& [key, value] : result.metrics.scalars) numbers[key] = value;
  return numbers;
}

}  // namespace marl
