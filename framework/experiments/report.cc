#include "framework/experiments/report.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <map>
#include <set>
#include <vector>

#include "framework/train/statistics.h"

#include <nlohmann/json.hpp>

namespace marl {
namespace {

bool is_column_axis(const ReportSpec& spec, const std::string& axis) {
  return std::find(spec.column_axes.begin(), spec.column_axes.end(), axis) != spec.column_axes.end();
}

// A row is a base config plus the run's grid values other than the seed and the column axes
// (user counts, learning rates, ...), so runs that differ only by seed share a row.
std::string row_key(const ReportSpec& spec, const std::string& config,
                    const std::vector<std::pair<std::string, std::string>>& grid) {
  std::string key = config;
  for (const auto& [axis, value] : grid) {
    if (axis == "run.seed" || is_column_axis(spec, axis)) continue;
    // Appended piece by piece: `" " + std::string&&` trips g++ 12's -Wrestrict false positive.
    key += ' ';
    key += axis.substr(axis.rfind('.') + 1);
    key += '=';
    key += value;
  }
  return key;
}

// The value of the first column axis the run's grid holds; "all" when it holds none.
std::string column_key(const ReportSpec& spec, const StoredResult& result) {
  for (const auto& axis : spec.column_axes)
    for (const auto& [key, value] : result.grid)
      if (key == axis) return value;
  return "all";
}

// The inference-cost table: per row (as row_key), the means over its runs of FLOPs, parameters and each
// run's median and 90th-percentile act() latency.
std::string render_inference_table(const ReportSpec& spec, const std::vector<StoredInference>& costs,
                                   ReportFormat format) {
  struct Cell {
    std::string networks;
    double flops = 0, parameters = 0, median = 0, p90 = 0;
    int runs = 0, timed = 0;
    std::set<int> threads;
  };
  std::map<std::string, Cell> cells;
  for (const auto& cost : costs) {
    Cell& cell = cells[row_key(spec, cost.config, cost.grid)];
    if (cell.networks.empty()) cell.networks = cost.networks;
    cell.flops += cost.flops_per_step;
    cell.parameters += cost.parameters;
    cell.runs += 1;
    if (!std::isnan(cost.latency_us_median) && !std::isnan(cost.latency_us_p90)) {
      cell.median += cost.latency_us_median;
      cell.p90 += cost.latency_us_p90;
      cell.timed += 1;
    }
    cell.threads.insert(cost.threads);
  }
  const std::vector<std::string> header = {"algorithm", "acting networks", "FLOPs/step", "parameters",
                                           "latency median (us)", "latency p90 (us)", "threads", "runs"};
  std::vector<std::vector<std::string>> rows;
  for (const auto& [config, cell] : cells) {
    std::string threads;
    for (int t : cell.threads) {
      if (!threads.empty()) threads += '/';
      threads += std::to_string(t);
    }
    rows.push_back({config, cell.networks.empty() ? "none" : cell.networks, fmt::format("{:.0f}", cell.flops / cell.runs),
                    fmt::format("{:.0f}", cell.parameters / cell.runs),
                    cell.timed ? fmt::format("{:.1f}", cell.median / cell.timed) : "-",
                    cell.timed ? fmt::format("{:.1f}", cell.p90 / cell.timed) : "-", threads,
                    std::to_string(cell.runs)});
  }
  return render_table(spec.inference_title, header, rows, format);
}

}  // namespace

std::string csv_field(const std::string& text) {
  if (text.find_first_of(",\"\n") == std::string::npos) return text;
  std::string quoted = "\"";
  for (char c : text) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

std::string render_table(const std::string& title, const std::vector<std::string>& header,
                         const std::vector<std::vector<std::string>>& rows, ReportFormat format) {
  std::string out;
  if (format == ReportFormat::Csv) {
    // Cells such as "0.93 [0.88, 0.97] (n=5)" hold commas: quoted.
    const auto& csv_cell = csv_field;
    out += "# " + title + "\n";
    for (std::size_t i = 0; i < header.size(); ++i) out += (i ? "," : "") + csv_cell(header[i]);
    out += "\n";
    for (const auto& row : rows) {
      for (std::size_t i = 0; i < row.size(); ++i) out += (i ? "," : "") + csv_cell(row[i]);
      out += "\n";
    }
    return out + "\n";
  }
  if (format == ReportFormat::Latex) {
    // A booktabs tabular; TeX's special characters in cells escaped.
    auto tex = [](const std::string& text) {
      std::string escaped;
      for (char c : text) {
        if (c == '_' || c == '&' || c == '%' || c == '#' || c == '$' || c == '{' || c == '}') escaped += '\\';
        if (c == '>') { escaped += "$>$"; continue; }
        escaped += c;
      }
      return escaped;
    };
    out += "% " + title + "\n\\begin{tabular}{l" + std::string(header.size() - 1, 'r') + "}\n\\toprule\n";
    auto line = [&](const std::vector<std::string>& cells_of_row) {
      std::string text;
      for (std::size_t i = 0; i < cells_of_row.size(); ++i) text += (i ? " & " : "") + tex(cells_of_row[i]);
      return text + " \\\\\n";
    };
    out += line(header) + "\\midrule\n";
    for (const auto& row : rows) out += line(row);
    return out + "\\bottomrule\n\\end{tabular}\n\n";
  }
  std::vector<std::size_t> widths(header.size());
  for (std::size_t i = 0; i < header.size(); ++i) widths[i] = header[i].size();
  for (const auto& row : rows)
    for (std::size_t i = 0; i < row.size(); ++i) widths[i] = std::max(widths[i], row[i].size());
  auto line = [&](const std::vector<std::string>& cells_of_row) {
    std::string text = format == ReportFormat::Markdown ? "|" : "";
    for (std::size_t i = 0; i < cells_of_row.size(); ++i)
      text += format == ReportFormat::Markdown ? fmt::format(" {:<{}} |", cells_of_row[i], widths[i])
                                               : fmt::format("{:<{}}  ", cells_of_row[i], widths[i]);
    return text + "\n";
  };
  out += (format == ReportFormat::Markdown ? "### " : "") + title + "\n\n";
  out += line(header);
  if (format == ReportFormat::Markdown) {
    std::string rule = "|";
    for (auto w : widths) rule += std::string(w + 2, '-') + "|";
    out += rule + "\n";
  }
  for (const auto& row : rows) out += line(row);
  return out + "\n";
}

const config::BoundSchema<ReportSpec>& report_parameters() {
  static const config::BoundSchema<ReportSpec> bound = [] {
    config::BoundSchema<ReportTable> table;
    table.bind("title", &ReportTable::title, "the table's title");
    table.bind("metrics", &ReportTable::metrics, "metric names, the first one the results hold is shown");
    table.bind("scale", &ReportTable::scale, "each run's mean is multiplied by it (100: a ratio as a percentage)");
    table.bind("decimals", &ReportTable::decimals, "decimals of each cell").range(0, 12);
    config::BoundSchema<NormalisedScore> score;
    score.bind("name", &NormalisedScore::name, "the score's title");
    score.bind("metric", &NormalisedScore::metric, "the per-run final-evaluation mean the score is computed from");
    score.bind("zero_method", &NormalisedScore::zero_method, "the method whose mean scores 0; \"\": zero_value");
    score.bind("zero_value", &NormalisedScore::zero_value, "the value scoring 0 where zero_method is \"\"");
    score.bind("one_method", &NormalisedScore::one_method, "the method whose mean scores 1; \"\": one_value");
    score.bind("one_value", &NormalisedScore::one_value, "the value scoring 1 where one_method is \"\"");
    score.bind("pair_by_seed", &NormalisedScore::pair_by_seed,
               "references from their run with the same run.seed (where the layout follows the seed)");
    config::BoundSchema<ReportSpec> s;
    s.bind_table_list("tables", &ReportSpec::tables, table, "the tables ([[report.tables]]), in order");
    s.bind_table_list("scores", &ReportSpec::scores, score,
                      "the normalised scores of marl report --aggregate ([[report.scores]]), in order");
    s.bind("aggregate.resamples", [](ReportSpec& r) -> auto& { return r.aggregate.resamples; },
           "bootstrap resamples of the aggregate intervals and probabilities of improvement")
        .range(1, 10000000);
    s.bind("aggregate.curve_resamples", [](ReportSpec& r) -> auto& { return r.aggregate.curve_resamples; },
           "bootstrap resamples of the performance profiles and sample-efficiency curves")
        .range(1, 10000000);
    s.bind("aggregate.confidence", [](ReportSpec& r) -> auto& { return r.aggregate.confidence; },
           "coverage of every aggregate interval")
        .range(0.5, 0.999);
    s.bind("aggregate.seed", [](ReportSpec& r) -> auto& { return r.aggregate.seed; },
           "seed of the bootstrap (each estimate's stream derives from it and the estimate's name)");
    s.bind("aggregate.profile_points", [](ReportSpec& r) -> auto& { return r.aggregate.profile_points; },
           "taus of the performance profile, evenly spaced over the scores' range")
        .range(2, 10001);
    s.bind("columns", &ReportSpec::column_axes,
           "grid keys whose value names a run's column (the first one its grid holds); []: one column");
    s.bind("column_unit", &ReportSpec::column_unit, "written after each column value in the header");
    s.bind("inference_title", &ReportSpec::inference_title, "title of the inference-cost table");
    return s;
  }();
  return bound;
}

nlohmann::json report_spec_json(const ReportSpec& spec) {
  nlohmann::json out;
  out["tables"] = nlohmann::json::array();
  for (const auto& table : spec.tables)
    out["tables"].push_back(
        {{"title", table.title}, {"metrics", table.metrics}, {"scale", table.scale}, {"decimals", table.decimals}});
  out["columns"] = spec.column_axes;
  out["column_unit"] = spec.column_unit;
  out["inference_title"] = spec.inference_title;
  out["scores"] = nlohmann::json::array();
  for (const auto& score : spec.scores)
    out["scores"].push_back({{"name", score.name}, {"metric", score.metric}, {"zero_method", score.zero_method},
                             {"zero_value", score.zero_value}, {"one_method", score.one_method},
                             {"one_value", score.one_value}, {"pair_by_seed", score.pair_by_seed}});
  out["aggregate"] = {{"resamples", spec.aggregate.resamples}, {"curve_resamples", spec.aggregate.curve_resamples},
                      {"confidence", spec.aggregate.confidence}, {"seed", spec.aggregate.seed},
                      {"profile_points", spec.aggregate.profile_points}};
  return out;
}

ReportSpec report_spec_from_json(const nlohmann::json& json) {
  ReportSpec spec;
  spec.tables.clear();
  for (const auto& table : json.at("tables"))
    spec.tables.push_back({table.at("title").get<std::string>(), table.at("metrics").get<std::vector<std::string>>(),
                           table.at("scale").get<double>(), table.at("decimals").get<int>()});
  spec.column_axes = json.at("columns").get<std::vector<std::string>>();
  spec.column_unit = json.at("column_unit").get<std::string>();
  spec.inference_title = json.at("inference_title").get<std::string>();
  // A store written before --aggregate existed holds neither: the defaults stand.
  if (json.contains("scores")) {
    spec.scores.clear();
    for (const auto& score : json.at("scores"))
      spec.scores.push_back({score.at("name").get<std::string>(), score.at("metric").get<std::string>(),
                             score.at("zero_method").get<std::string>(), score.at("zero_value").get<double>(),
                             score.at("one_method").get<std::string>(), score.at("one_value").get<double>(),
                             score.at("pair_by_seed").get<bool>()});
  }
  if (json.contains("aggregate")) {
    const auto& a = json.at("aggregate");
    spec.aggregate = {a.at("resamples").get<int>(), a.at("curve_resamples").get<int>(), a.at("confidence").get<double>(),
                      a.at("seed").get<std::int64_t>(), a.at("profile_points").get<int>()};
  }
  return spec;
}

std::string render_report(const std::vector<StoredResult>& results, ReportFormat format, const ReportSpec& spec,
                          const std::vector<StoredInference>& inference) {
  std::set<std::string> metrics_present;
  for (const auto& r : results) metrics_present.insert(r.metric);
  std::string out;
  for (const auto& table : spec.tables) {
    std::string metric;
    for (const auto& candidate : table.metrics)
      if (metrics_present.count(candidate)) {
        metric = candidate;
        break;
      }
    if (metric.empty()) continue;
    // config -> column -> each run's mean (scaled)
    std::map<std::string, std::map<std::string, std::vector<double>>> cells;
    // Numeric columns in numeric order (-4.4, 4.2, 10), anything else alphabetically.
    auto numeric_order = [](const std::string& a, const std::string& b) {
      char* end_a = nullptr;
      char* end_b = nullptr;
      const double x = std::strtod(a.c_str(), &end_a), y = std::strtod(b.c_str(), &end_b);
      const bool numbers = end_a && *end_a == '\0' && end_b && *end_b == '\0' && !a.empty() && !b.empty();
      return numbers ? x < y : a < b;
    };
    std::set<std::string, decltype(numeric_order)> columns(numeric_order);
    for (const auto& r : results) {
      if (r.metric != metric) continue;
      const std::string column = column_key(spec, r);
      columns.insert(column);
      auto& cell = cells[row_key(spec, r.config, r.grid)][column];
      if (!std::isnan(r.mean)) cell.push_back(r.mean * table.scale);
    }
    std::vector<std::string> header = {"algorithm"};
    for (const auto& c : columns)
      header.push_back(c == "all" ? metric : spec.column_unit.empty() ? c : c + " " + spec.column_unit);
    std::vector<std::vector<std::string>> rows;
    for (const auto& [config, by_column] : cells) {
      std::vector<std::string> row = {config};
      for (const auto& c : columns) {
        auto found = by_column.find(c);
        if (found == by_column.end() || found->second.empty()) {
          row.push_back("-");
          continue;
        }
        // The mean over runs (training seeds) with its 95% bootstrap interval once there are two.
        const std::vector<double>& values = found->second;
        const ConfidenceInterval ci = bootstrap_mean_ci(values, 0.95, 2000);
        if (values.size() < 2)
          row.push_back(fmt::format("{:.{}f} (n=1)", ci.mean, table.decimals));
        else
          row.push_back(fmt::format("{:.{}f} [{:.{}f}, {:.{}f}] (n={})", ci.mean, table.decimals, ci.low,
                                    table.decimals, ci.high, table.decimals, values.size()));
      }
      rows.push_back(row);
    }
    out += render_table(table.title, header, rows, format);
  }
  if (!inference.empty()) out += render_inference_table(spec, inference, format);
  if (out.empty()) out = "no finished runs with reportable metrics\n";
  return out;
}

}  // namespace marl
