#pragma once
// Statistics of a set of evaluation episodes: each scalar metric's mean, spread and 95%
// bootstrap interval, and each per-step series summarised slot by slot (summary.json
// "final_eval" and "final_eval_series", eval_series.csv).

#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include "framework/train/episode.h"

namespace marl {

// A per-step series over episodes, slot by slot: index k is the value after step k + 1.
struct SeriesSummary {
  int episodes = 0;  // episodes with a non-empty series
  std::vector<double> mean, std, ci95_low, ci95_high;  // 95% percentile bootstrap CI of the mean
};

// A series stretched to `length` steps: an episode that ended earlier keeps its final value
// (a cumulative count stays where the episode left it); a longer one is cut. Empty stays empty.
std::vector<double> aligned_series(const std::vector<double>& series, std::size_t length);

// Every EpisodeMetrics::series over episodes, each aligned to `length` steps (aligned_series) and
// summarised per slot; NaN values are left out of a slot's statistics.
std::map<std::string, SeriesSummary> summarize_series(const std::vector<EpisodeResult>& results, std::size_t length);

// Mean, standard deviation, min and max of every scalar metric (and "return", "steps") over
// episodes; NaN values (a metric undefined in that episode) are left out of the statistics, and
// "<metric>_defined" gives the fraction of episodes where it was defined.
std::map<std::string, std::map<std::string, double>> summarize(const std::vector<EpisodeResult>& results);

// An episode's numbers as one row of train.csv or eval.csv: steps, return, each agent's
// return (return_agent_<k>) and the scenario's scalar metrics.
std::map<std::string, double> result_numbers(const EpisodeResult& result);

}  // namespace marl
