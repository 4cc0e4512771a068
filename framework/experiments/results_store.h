#pragma once
// The results store of a sweep: one SQLite file, <sweep>/results.sqlite, that users can query.
//
//   runs(run, config, algorithm, scenario, seed, episodes, total_steps, wall_s)
//   grid(run, key, value)                         the sweep's grid point of each run
//   final_metrics(run, metric, mean, std, ci95_low, ci95_high, count)
//   eval_episodes(run, train_episode, eval_episode, seed, metric, value)
//   inference(run, flops_per_step, parameters, networks, latency_us_median, latency_us_p90,
//             acts_timed, threads)     summary.json "inference"; stores written before it
//                                      existed have no such table and still open
//   report(spec)                       the sweep's ReportSpec as JSON (what marl report renders)
//
// Rebuilt from the run folders (the source of truth) into a temporary file that replaces the
// old one atomically, so a reader never sees a half-written store.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "framework/core/report_spec.h"
#include "framework/experiments/sweep.h"

namespace marl {

// Writes the store for every finished run of the sweep; returns the number of runs stored.
int write_results_store(const Sweep& sweep);

// One row of final_metrics joined with its run's algorithm (config stem) and grid values.
struct StoredResult {
  std::string run, config, algorithm;
  std::vector<std::pair<std::string, std::string>> grid;
  std::int64_t seed = 0;  // the run's run.seed
  std::string metric;
  double mean = 0, ci95_low = 0, ci95_high = 0;
};
std::vector<StoredResult> read_results_store(const std::filesystem::path& path);

// One run's evaluation means of one metric over training (eval_episodes averaged per
// evaluation), with the run as read_results_store gives it; `points` in order of training episode.
struct StoredCurve {
  std::string run, config, algorithm;
  std::vector<std::pair<std::string, std::string>> grid;
  std::int64_t seed = 0;
  std::vector<std::pair<std::int64_t, double>> points;  // (train_episode, mean over its episodes)
};
std::vector<StoredCurve> read_evaluation_curves(const std::filesystem::path& path, const std::string& metric);

// One row of the inference table joined with its run's algorithm and grid values. NaN where
// the run measured no latency.
struct StoredInference {
  std::string run, config, algorithm;
  std::vector<std::pair<std::string, std::string>> grid;
  std::string networks;  // the acting networks ("" for the baselines)
  double flops_per_step = 0, parameters = 0;
  double latency_us_median = 0, latency_us_p90 = 0;
  int threads = 0;
};
// Empty for a store written before the inference table existed.
std::vector<StoredInference> read_inference_costs(const std::filesystem::path& path);

// The tables the sweep declared (its report table); for a store written before that table, the
// declaration of the scenario its runs share (registered), else the default report.
ReportSpec read_report_spec(const std::filesystem::path& path);

}  // namespace marl
