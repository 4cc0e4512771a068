#pragma once
// What `marl report` renders for a sweep: its tables and the grid axes whose values are the
// columns. A scenario declares one (ScenarioInfo::report: uavbs declares the paper's Tables VI
// and VII and Figs. 11 and 12 over the SINR thresholds), and a sweep file's [report] table
// replaces it (framework/experiments/sweep.h). The renderer (framework/experiments/report.h)
// knows no scenario and no metric.

#include <cstdint>
#include <string>
#include <vector>

namespace marl {

// One table: a row per method (base config and grid values other than the seed and the column
// axes), a column per value of the column axis; a cell is the mean over the row's runs of each
// run's final greedy-evaluation mean of the first of `metrics` the results hold, times `scale`.
struct ReportTable {
  std::string title;
  std::vector<std::string> metrics;  // candidates, the first one present is shown
  double scale = 1.0;                // 100 turns a ratio into a percentage
  int decimals = 2;
};

// A normalised score for `marl report --aggregate` (framework/experiments/aggregate_report.h):
// each run's final greedy-evaluation mean of `metric`, mapped so that the zero reference scores
// 0 and the one reference 1: (x - zero) / (one - zero). A reference is a method of the sweep
// (its mean on the same task, and with pair_by_seed on the same run.seed, as where the layout
// follows the seed) or, where its method is "", a fixed value. uavbs: slots to full association
// with random = 0 and the planner = 1.
struct NormalisedScore {
  std::string name;         // the score's title ("slots to full association")
  std::string metric;       // the per-run final-evaluation mean it is computed from
  std::string zero_method;  // the method scoring 0; "" -> zero_value
  double zero_value = 0.0;
  std::string one_method;   // the method scoring 1; "" -> one_value
  double one_value = 1.0;
  bool pair_by_seed = false;
};

// The bootstrap behind every interval of `marl report --aggregate`.
struct AggregateSettings {
  int resamples = 50000;         // interval estimates and probabilities of improvement (rliable's default)
  int curve_resamples = 2000;    // performance profiles and sample-efficiency curves (rliable's default)
  double confidence = 0.95;
  std::int64_t seed = 0;         // each estimate's stream derives from it and the estimate's name
  int profile_points = 101;      // taus of the performance profile, evenly spaced over the scores' range
};

struct ReportSpec {
  std::vector<ReportTable> tables = {{"Final greedy return", {"return"}, 1.0, 2}};
  // Grid keys whose value names a run's column (the first one its grid holds); runs holding
  // none share one column, headed by the metric's name.
  std::vector<std::string> column_axes;
  std::string column_unit;  // written after each column value in the header ("dB")
  // The title of the inference-cost table (FLOPs, parameters, act() latency), rendered when the
  // results hold inference costs.
  std::string inference_title = "Inference cost per joint greedy act";
  // What --aggregate computes: the scores (the return as it is unless the scenario or the sweep
  // declares others) and the bootstrap's settings.
  std::vector<NormalisedScore> scores = {{"return", "return", "", 0.0, "", 1.0, false}};
  AggregateSettings aggregate;
};

}  // namespace marl
