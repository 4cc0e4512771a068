#include "framework/train/report.h"

#include <cmath>
#include <cstdlib>
#include <fmt/format.h>
#include <map>
#include <set>
#include <vector>

#include "framework/train/statistics.h"

namespace marl {
namespace {

struct TableSpec {
  std::string title;
  std::vector<std::string> metrics;  // the first one present is used
  double scale = 1.0;
  int decimals = 2;
};

// A row is a base config plus the run's grid values other than the seed and the threshold
// (user counts, learning rates, ...), so runs that differ only by seed share a row.
std::string row_key(const std::string& config, const std::vector<std::pair<std::string, std::string>>& grid) {
  std::string key = config;
  for (const auto& [axis, value] : grid) {
    if (axis == "run.seed" || axis.find("sinr_threshold") != std::string::npos) continue;
    // Appended piece by piece: `" " + std::string&&` trips g++ 12's -Wrestrict false positive.
    key += ' ';
    key += axis.substr(axis.rfind('.') + 1);
    key += '=';
    key += value;
  }
  return key;
}

std::string column_key(const StoredResult& result) {
  for (const auto& [key, value] : result.grid)
    if (key.find("sinr_threshold") != std::string::npos) return value;
  return "all";
}

// One table as CSV ("# title" then rows), Markdown or aligned text.
std::string render_table(const std::string& title, const std::vector<std::string>& header,
                         const std::vector<std::vector<std::string>>& rows, ReportFormat format) {
  std::string out;
  if (format == ReportFormat::Csv) {
    // Cells such as "0.93 [0.88, 0.97] (n=5)" hold commas: quote them (RFC 4180).
    auto csv_cell = [](const std::string& cell) {
      if (cell.find_first_of(",\"") == std::string::npos) return cell;
      std::string quoted = "\"";
      for (char c : cell) quoted += c == '"' ? std::string("\"\"") : std::string(1, c);
      return quoted + "\"";
    };
    out += "# " + title + "\n";
    for (std::size_t i = 0; i < header.size(); ++i) out += (i ? "," : "") + csv_cell(header[i]);
    out += "\n";
    for (const auto& row : rows) {
      for (std::size_t i = 0; i < row.size(); ++i) out += (i ? "," : "") + csv_cell(row[i]);
      out += "\n";
    }
    return out + "\n";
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

// Table VIII: per row (as row_key), the means over its runs of FLOPs, parameters and each
// run's median and 90th-percentile act() latency.
std::string render_inference_table(const std::vector<StoredInference>& costs, ReportFormat format) {
  struct Cell {
    std::string networks;
    double flops = 0, parameters = 0, median = 0, p90 = 0;
    int runs = 0, timed = 0;
    std::set<int> threads;
  };
  std::map<std::string, Cell> cells;
  for (const auto& cost : costs) {
    Cell& cell = cells[row_key(cost.config, cost.grid)];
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
  return render_table("Inference cost per joint greedy act (Table VIII)", header, rows, format);
}

}  // namespace

std::string render_report(const std::vector<StoredResult>& results, ReportFormat format,
                          const std::vector<StoredInference>& inference) {
  const std::vector<TableSpec> tables = {
      {"Converged average total reward (Table VI)", {"total_reward", "return"}, 1.0, 2},
      {"Connection percentage (Table VII)", {"connection_ratio"}, 100.0, 1},
      {"Steps to full association (Fig. 11)", {"steps_to_full"}, 1.0, 1},
      {"Episodes reaching full association, % (Fig. 11)", {"full_association"}, 100.0, 1},
      {"Average power, W (Fig. 12)", {"avg_power_w"}, 1.0, 1},
  };
  std::set<std::string> metrics_present;
  for (const auto& r : results) metrics_present.insert(r.metric);
  std::string out;
  for (const auto& table : tables) {
    std::string metric;
    for (const auto& candidate : table.metrics)
      if (metrics_present.count(candidate)) {
        metric = candidate;
        break;
      }
    if (metric.empty()) continue;
    // config -> column -> each run's mean (scaled)
    std::map<std::string, std::map<std::string, std::vector<double>>> cells;
    // Threshold columns in numeric order (-4.4, 4.2, 10), anything else alphabetically.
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
      const std::string column = column_key(r);
      columns.insert(column);
      auto& cell = cells[row_key(r.config, r.grid)][column];
      if (!std::isnan(r.mean)) cell.push_back(r.mean * table.scale);
    }
    std::vector<std::string> header = {"algorithm"};
    for (const auto& c : columns) header.push_back(c == "all" ? metric : c + " dB");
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
  if (!inference.empty()) out += render_inference_table(inference, format);
  if (out.empty()) out = "no finished runs with reportable metrics\n";
  return out;
}

}  // namespace marl
