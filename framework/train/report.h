#pragma once
// `marl report DIR`: the paper-style tables of a sweep from its results store. Rows are the
// base configs (algorithm presets) with any grid values other than the seed and the threshold
// (e.g. "count=20"), columns the values of the SINR-threshold axis when the sweep has one; a cell is the mean over the runs in it (seeds, user counts) of each run's final
// greedy-evaluation mean, with the number of runs.
//   Table VI   converged average total reward   (metric "total_reward", else "return")
//   Table VII  connection percentage            (100 x "connection_ratio")
//   Fig. 11    steps to full association        ("steps_to_full", over the runs that reached it)
//   Fig. 12    average power                    ("avg_power_w")
//   Table VIII inference cost per joint greedy act, from `inference` (read_inference_costs):
//              FLOPs and parameters of the acting networks, median and p90 act() latency
//              (means over the row's runs), rows as above; left out when `inference` is empty

#include <string>
#include <vector>

#include "framework/train/results_store.h"

namespace marl {

enum class ReportFormat { Text, Markdown, Csv };

std::string render_report(const std::vector<StoredResult>& results, ReportFormat format,
                          const std::vector<StoredInference>& inference = {});

}  // namespace marl
