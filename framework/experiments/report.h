#pragma once
// `marl report DIR`: the tables a sweep declares (ReportSpec, framework/core/report_spec.h: the
// scenario's, or the sweep file's [report]) rendered from its results store. Rows are the base
// configs (method presets) with any grid values other than the seed and the column axes (e.g.
// "count=20"), columns the values of the first column axis a run's grid holds; a cell is the
// mean over the runs in it (seeds, other conditions) of each run's final greedy-evaluation mean,
// with its 95% bootstrap interval over runs and the number of runs. Then the inference cost per
// joint greedy act, from `inference` (read_inference_costs): FLOPs and parameters of the acting
// networks, median and p90 act() latency (means over the row's runs); left out when `inference`
// is empty. Nothing here names a scenario or a metric.

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "framework/config/bound_schema.h"
#include "framework/core/report_spec.h"
#include "framework/experiments/results_store.h"

namespace marl {

enum class ReportFormat { Text, Markdown, Csv, Latex };

// A CSV field as RFC 4180 writes it: quoted (inner quotes doubled) where it holds a comma, a quote
// or a newline.
std::string csv_field(const std::string& text);

// One table: aligned text, Markdown ("### title"), CSV ("# title" then RFC 4180 rows) or a
// LaTeX booktabs tabular ("% title" above it).
std::string render_table(const std::string& title, const std::vector<std::string>& header,
                         const std::vector<std::vector<std::string>>& rows, ReportFormat format);

std::string render_report(const std::vector<StoredResult>& results, ReportFormat format, const ReportSpec& spec,
                          const std::vector<StoredInference>& inference = {});

// The [report] table of a sweep file: every key of ReportSpec, bound to its member.
//   [report]
//   columns = ["scenario.channel.sinr_threshold_db"]
//   column_unit = "dB"
//   [[report.tables]]
//   title = "Connection percentage"
//   metrics = ["connection_ratio"]
//   scale = 100.0
//   decimals = 1
const config::BoundSchema<ReportSpec>& report_parameters();

// A ReportSpec as JSON (the sweep's results store keeps the one it was planned with) and back.
nlohmann::json report_spec_json(const ReportSpec& spec);
ReportSpec report_spec_from_json(const nlohmann::json& json);

}  // namespace marl
