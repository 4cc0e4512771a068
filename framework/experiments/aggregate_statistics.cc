#include "framework/experiments/aggregate_statistics.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include "framework/core/error.h"

namespace marl {

std::size_t TaskScores::score_count() const {
  std::size_t count = 0;
  for (const auto& runs : by_task) count += runs.size();
  return count;
}

std::vector<double> TaskScores::all() const {
  std::vector<double> values;
  values.reserve(score_count());
  for (const auto& runs : by_task) values.insert(values.end(), runs.begin(), runs.end());
  return values;
}

double interquartile_mean(std::vector<double> values) {
  if (values.empty()) return NAN;
  std::sort(values.begin(), values.end());
  const std::size_t cut = values.size() / 4;  // scipy: int(0.25 * n)
  const auto first = values.begin() + static_cast<std::ptrdiff_t>(cut);
  const auto last = values.end() - static_cast<std::ptrdiff_t>(cut);
  return std::accumulate(first, last, 0.0) / static_cast<double>(last - first);
}

namespace {

double mean_of(const std::vector<double>& values) {
  return values.empty() ? NAN : std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size());
}

std::vector<double> task_means(const TaskScores& scores) {
  std::vector<double> means;
  for (const auto& runs : scores.by_task) means.push_back(mean_of(runs));
  return means;
}

// The fraction of (x, y) pairs with x > y, a tie counting 1/2: the Mann-Whitney U statistic of x
// over y divided by n_x n_y. Both sorted, so one merge-like pass counts them.
double probability_x_above_y(std::vector<double> x, std::vector<double> y) {
  if (x.empty() || y.empty()) return NAN;
  std::sort(x.begin(), x.end());
  std::sort(y.begin(), y.end());
  double wins = 0.0;
  std::size_t below = 0, up_to = 0;  // y values < v and <= v for the current x value v
  for (double v : x) {
    while (below < y.size() && y[below] < v) ++below;
    up_to = std::max(up_to, below);
    while (up_to < y.size() && y[up_to] <= v) ++up_to;
    wins += static_cast<double>(below) + 0.5 * static_cast<double>(up_to - below);
  }
  return wins / (static_cast<double>(x.size()) * static_cast<double>(y.size()));
}

}  // namespace

double aggregate_iqm(const TaskScores& scores) { return interquartile_mean(scores.all()); }

double aggregate_mean(const TaskScores& scores) { return mean_of(task_means(scores)); }

double aggregate_median(const TaskScores& scores) {
  std::vector<double> means = task_means(scores);
  if (means.empty()) return NAN;
  std::sort(means.begin(), means.end());
  return percentile_of_sorted(means, 0.5);
}

double aggregate_optimality_gap(const TaskScores& scores, double gamma) {
  const std::vector<double> values = scores.all();
  if (values.empty()) return NAN;
  double clipped = 0.0;
  for (double v : values) clipped += std::min(v, gamma);
  return gamma - clipped / static_cast<double>(values.size());
}

double probability_of_improvement(const TaskScores& x, const TaskScores& y) {
  if (x.task_count() != y.task_count())
    throw Error("probability_of_improvement: the two methods hold " + std::to_string(x.task_count()) + " and " +
                std::to_string(y.task_count()) + " tasks (they must hold the same)");
  if (x.task_count() == 0) return NAN;
  double sum = 0.0;
  for (std::size_t m = 0; m < x.task_count(); ++m) sum += probability_x_above_y(x.by_task[m], y.by_task[m]);
  return sum / static_cast<double>(x.task_count());
}

double score_distribution(const TaskScores& scores, double tau) {
  const std::size_t count = scores.score_count();
  if (count == 0) return NAN;
  std::size_t above = 0;
  for (const auto& runs : scores.by_task)
    for (double v : runs) above += v > tau;
  return static_cast<double>(above) / static_cast<double>(count);
}

double percentile_of_sorted(const std::vector<double>& sorted, double q) {
  if (sorted.empty()) return NAN;
  const double position = std::clamp(q, 0.0, 1.0) * static_cast<double>(sorted.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, sorted.size() - 1);
  const double fraction = position - static_cast<double>(below);
  return sorted[below] + fraction * (sorted[above] - sorted[below]);
}

TaskScores stratified_resample(const TaskScores& scores, Rng& rng) {
  TaskScores resampled;
  resampled.by_task.resize(scores.task_count());
  for (std::size_t m = 0; m < scores.task_count(); ++m) {
    const auto& runs = scores.by_task[m];
    auto& drawn = resampled.by_task[m];
    drawn.resize(runs.size());
    for (auto& value : drawn) value = runs[rng.uniform_int(runs.size())];
  }
  return resampled;
}

namespace {

// Percentile intervals from the statistic's values over the resamples (one row per resample).
std::vector<IntervalEstimate> percentile_intervals(const std::vector<double>& estimates,
                                                   const std::vector<std::vector<double>>& resampled,
                                                   double confidence) {
  std::vector<IntervalEstimate> intervals(estimates.size());
  std::vector<double> column(resampled.size());
  const double tail = (1.0 - confidence) / 2.0;
  for (std::size_t k = 0; k < estimates.size(); ++k) {
    for (std::size_t r = 0; r < resampled.size(); ++r) column[r] = resampled[r][k];
    std::sort(column.begin(), column.end());
    intervals[k] = {estimates[k], percentile_of_sorted(column, tail), percentile_of_sorted(column, 1.0 - tail)};
  }
  return intervals;
}

void check_settings(const BootstrapSettings& settings) {
  if (settings.resamples < 1)
    throw Error("bootstrap: resamples is " + std::to_string(settings.resamples) + " (it must be at least 1)");
  if (!(settings.confidence > 0.0 && settings.confidence < 1.0))
    throw Error("bootstrap: confidence is " + std::to_string(settings.confidence) + " (it must lie in (0, 1))");
}

void check_resampleable(const TaskScores& scores) {
  for (std::size_t m = 0; m < scores.task_count(); ++m)
    if (scores.by_task[m].empty())
      throw Error("bootstrap: task " + std::to_string(m) + " holds no run (every task needs at least one)");
}

}  // namespace

std::vector<IntervalEstimate> stratified_bootstrap(const TaskScores& scores, const ScoreStatistic& statistic,
                                                   const BootstrapSettings& settings) {
  check_settings(settings);
  check_resampleable(scores);
  const std::vector<double> estimates = statistic(scores);
  Rng rng(settings.seed);
  std::vector<std::vector<double>> resampled(static_cast<std::size_t>(settings.resamples));
  for (auto& values : resampled) values = statistic(stratified_resample(scores, rng));
  return percentile_intervals(estimates, resampled, settings.confidence);
}

std::vector<IntervalEstimate> stratified_bootstrap(const TaskScores& x, const TaskScores& y,
                                                   const PairStatistic& statistic, const BootstrapSettings& settings) {
  check_settings(settings);
  check_resampleable(x);
  check_resampleable(y);
  const std::vector<double> estimates = statistic(x, y);
  Rng rng(settings.seed);
  std::vector<std::vector<double>> resampled(static_cast<std::size_t>(settings.resamples));
  for (auto& values : resampled) {
    const TaskScores x_drawn = stratified_resample(x, rng);
    values = statistic(x_drawn, stratified_resample(y, rng));
  }
  return percentile_intervals(estimates, resampled, settings.confidence);
}

std::uint64_t bootstrap_stream_seed(std::uint64_t seed, const std::string& name) {
  std::uint64_t hash = 0xCBF29CE484222325ULL;  // FNV-1a, 64 bits
  for (unsigned char c : name) {
    hash ^= c;
    hash *= 0x100000001B3ULL;
  }
  return derive_seed(seed, hash);
}

}  // namespace marl
