#pragma once
// What `marl report` renders for a sweep: its tables and the grid axes whose values are the
// columns. A scenario declares one (ScenarioInfo::report: uavbs declares the paper's Tables VI
// and VII and Figs. 11 and 12 over the SINR thresholds), and a sweep file's [report] table
// replaces it (framework/experiments/sweep.h). The renderer (framework/experiments/report.h)
// knows no scenario and no metric.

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

struct ReportSpec {
  std::vector<ReportTable> tables = {{"Final greedy return", {"return"}, 1.0, 2}};
  // Grid keys whose value names a run's column (the first one its grid holds); runs holding
  // none share one column, headed by the metric's name.
  std::vector<std::string> column_axes;
  std::string column_unit;  // written after each column value in the header ("dB")
  // The title of the inference-cost table (FLOPs, parameters, act() latency), rendered when the
  // results hold inference costs.
  std::string inference_title = "Inference cost per joint greedy act";
};

}  // namespace marl
