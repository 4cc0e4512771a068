#include "framework/experiments/results_store.h"

#include <sqlite3.h>
#include <unistd.h>

#include <cmath>
#include <map>
#include <stdexcept>
#include <type_traits>
#include <nlohmann/json.hpp>

#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/core/registry.h"
#include "framework/experiments/report.h"
#include "framework/train/table_file.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

// An open SQLite database; the statements it prepares are finalized when it closes.
class Database {
 public:
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  Database(const fs::path& path, int flags) : path_(path) {
    if (sqlite3_open_v2(path.c_str(), &db_, flags, nullptr) != SQLITE_OK)
      throw Error(path.string() + ": cannot open the results store: " + sqlite3_errmsg(db_));
  }
  ~Database() {
    for (sqlite3_stmt* statement : statements_) sqlite3_finalize(statement);
    sqlite3_close(db_);
  }
  void exec(const std::string& sql) {
    char* message = nullptr;
    if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &message) != SQLITE_OK) {
      const std::string text = message ? message : "?";
      sqlite3_free(message);
      throw Error(path_.string() + ": " + text);
    }
  }
  sqlite3_stmt* prepare(const std::string& sql) {
    sqlite3_stmt* statement = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK)
      throw Error(path_.string() + ": " + sqlite3_errmsg(db_));
    statements_.push_back(statement);  // finalized with the database
    return statement;
  }
  void step_and_reset(sqlite3_stmt* statement) {
    if (sqlite3_step(statement) != SQLITE_DONE) throw Error(path_.string() + ": " + sqlite3_errmsg(db_));
    sqlite3_reset(statement);
    sqlite3_clear_bindings(statement);
  }

 private:
  fs::path path_;
  sqlite3* db_ = nullptr;
  std::vector<sqlite3_stmt*> statements_;
};

// A results store that must exist, opened for reading (C++17 elides the copy of the return).
Database open_store_for_reading(const fs::path& path) {
  if (!fs::exists(path)) throw Error(path.string() + ": no results store (run marl sweep first)");
  return Database(path, SQLITE_OPEN_READONLY);
}

void bind_value(sqlite3_stmt* s, int i, const std::string& v) { sqlite3_bind_text(s, i, v.c_str(), -1, SQLITE_TRANSIENT); }
void bind_value(sqlite3_stmt* s, int i, double v) {
  if (std::isnan(v)) sqlite3_bind_null(s, i);
  else sqlite3_bind_double(s, i, v);
}
void bind_value(sqlite3_stmt* s, int i, std::int64_t v) { sqlite3_bind_int64(s, i, v); }

double json_number(const nlohmann::json& value) { return value.is_number() ? value.get<double>() : NAN; }

// A number of a run's eval.csv, or an Error naming the file, the column and the text.
template <typename Number>
Number csv_number(const fs::path& file, const std::string& column, const std::string& text) {
  try {
    std::size_t used = 0;
    const Number value = std::is_integral_v<Number> ? static_cast<Number>(std::stoll(text, &used))
                                                    : static_cast<Number>(std::stod(text, &used));
    if (used == text.size()) return value;
  } catch (const std::logic_error&) {  // std::invalid_argument, std::out_of_range
  }
  throw Error(file.string() + ": column " + column + ": expected a number, got '" + text + "'");
}

// Fills a new results store at `path` with the sweep's finished runs; returns how many.
int fill_results_store(const fs::path& path, const Sweep& sweep) {
  int stored = 0;
  {
    Database db(path, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
    db.exec(
        "CREATE TABLE runs(run TEXT PRIMARY KEY, config TEXT, algorithm TEXT, scenario TEXT, seed INTEGER,"
        " episodes INTEGER, total_steps INTEGER, wall_s REAL);"
        "CREATE TABLE grid(run TEXT, key TEXT, value TEXT);"
        "CREATE TABLE final_metrics(run TEXT, metric TEXT, mean REAL, std REAL, ci95_low REAL, ci95_high REAL,"
        " count INTEGER);"
        "CREATE TABLE eval_episodes(run TEXT, train_episode INTEGER, eval_episode INTEGER, seed INTEGER,"
        " metric TEXT, value REAL);"
        "CREATE TABLE inference(run TEXT PRIMARY KEY, flops_per_step INTEGER, parameters INTEGER, networks TEXT,"
        " latency_us_median REAL, latency_us_p90 REAL, acts_timed INTEGER, threads INTEGER);"
        "CREATE TABLE report(spec TEXT);"
        "BEGIN;");
    sqlite3_stmt* report_row = db.prepare("INSERT INTO report VALUES(?)");
    bind_value(report_row, 1, report_spec_json(sweep.report).dump());
    db.step_and_reset(report_row);
    sqlite3_stmt* run_row = db.prepare("INSERT INTO runs VALUES(?,?,?,?,?,?,?,?)");
    sqlite3_stmt* grid_row = db.prepare("INSERT INTO grid VALUES(?,?,?)");
    sqlite3_stmt* metric_row = db.prepare("INSERT INTO final_metrics VALUES(?,?,?,?,?,?,?)");
    sqlite3_stmt* episode_row = db.prepare("INSERT INTO eval_episodes VALUES(?,?,?,?,?,?)");
    sqlite3_stmt* inference_row = db.prepare("INSERT INTO inference VALUES(?,?,?,?,?,?,?,?)");
    for (const auto& run : sweep.runs) {
      if (run_status(run.run_dir) != RunStatus::Finished) continue;
      const auto summary = nlohmann::json::parse(read_text_file(run.run_dir / "summary.json"));
      bind_value(run_row, 1, run.name);
      bind_value(run_row, 2, fs::path(run.config).stem().string());
      bind_value(run_row, 3, summary.value("algorithm", std::string()));
      bind_value(run_row, 4, summary.value("scenario", std::string()));
      bind_value(run_row, 5, summary.value("seed", std::int64_t{0}));
      bind_value(run_row, 6, summary.value("episodes", std::int64_t{0}));
      bind_value(run_row, 7, summary.value("total_steps", std::int64_t{0}));
      bind_value(run_row, 8, summary.value("wall_s", 0.0));
      db.step_and_reset(run_row);
      for (std::size_t a = 0; a < sweep.axes.size(); ++a) {
        const std::string& assignment = run.overrides[run.overrides.size() - sweep.axes.size() + a];
        bind_value(grid_row, 1, run.name);
        bind_value(grid_row, 2, sweep.axes[a]);
        std::string value = assignment.substr(assignment.find('=') + 1);
        if (value.size() >= 2 && value.front() == '"' && value.back() == '"') value = value.substr(1, value.size() - 2);
        bind_value(grid_row, 3, value);
        db.step_and_reset(grid_row);
      }
      for (const auto& [metric, stats] : summary["final_eval"].items()) {
        bind_value(metric_row, 1, run.name);
        bind_value(metric_row, 2, metric);
        bind_value(metric_row, 3, json_number(stats.value("mean", nlohmann::json())));
        bind_value(metric_row, 4, json_number(stats.value("std", nlohmann::json())));
        bind_value(metric_row, 5, json_number(stats.value("ci95_low", nlohmann::json())));
        bind_value(metric_row, 6, json_number(stats.value("ci95_high", nlohmann::json())));
        bind_value(metric_row, 7, static_cast<std::int64_t>(json_number(stats.value("count", nlohmann::json()))));
        db.step_and_reset(metric_row);
      }
      // Runs from before summary.json had an "inference" block have no row here.
      if (const auto inference = summary.find("inference"); inference != summary.end() && inference->is_object()) {
        // Integers as integers, other numbers as reals, anything else (null) as NULL.
        const auto bind_number = [&](int i, const char* key) {
          const nlohmann::json value = inference->value(key, nlohmann::json());
          if (value.is_number_integer()) bind_value(inference_row, i, value.get<std::int64_t>());
          else bind_value(inference_row, i, json_number(value));
        };
        bind_value(inference_row, 1, run.name);
        bind_number(2, "flops_per_step");
        bind_number(3, "parameters");
        bind_value(inference_row, 4, inference->value("networks", std::string()));
        bind_number(5, "latency_us_median");
        bind_number(6, "latency_us_p90");
        bind_number(7, "acts_timed");
        bind_number(8, "threads");
        db.step_and_reset(inference_row);
      }
      const fs::path eval_csv = run.run_dir / "eval.csv";
      const TableFile all = TableFile::read_all(eval_csv);
      for (const auto& row : all.rows()) {
        for (const auto& [column, value] : row) {
          if (column == "train_episode" || column == "eval_episode" || column == "seed") continue;
          bind_value(episode_row, 1, run.name);
          for (const auto& [index, key] : {std::pair{2, "train_episode"}, {3, "eval_episode"}, {4, "seed"}})
            bind_value(episode_row, index, csv_number<std::int64_t>(eval_csv, key, row.at(key)));
          bind_value(episode_row, 5, column);
          bind_value(episode_row, 6, value.empty() ? NAN : csv_number<double>(eval_csv, column, value));
          db.step_and_reset(episode_row);
        }
      }
      ++stored;
    }
    db.exec("COMMIT;");
  }
  return stored;
}

}  // namespace

int write_results_store(const Sweep& sweep) {
  // Built under a temporary name and renamed: a reader (or a failure midway, such as a run's
  // unreadable eval.csv) never sees a half-written store, and the previous one stays whole.
  const fs::path final_path = sweep.folder / "results.sqlite";
  const fs::path temporary = final_path.string() + ".tmp." + std::to_string(::getpid());
  fs::remove(temporary);
  int stored = 0;
  try {
    stored = fill_results_store(temporary, sweep);
  } catch (...) {
    fs::remove(temporary);
    throw;
  }
  fs::rename(temporary, final_path);
  return stored;
}

namespace {

using Grids = std::map<std::string, std::vector<std::pair<std::string, std::string>>>;

Grids read_grids(Database& db) {
  Grids grids;
  sqlite3_stmt* s = db.prepare("SELECT run, key, value FROM grid ORDER BY run, key");
  while (sqlite3_step(s) == SQLITE_ROW)
    grids[reinterpret_cast<const char*>(sqlite3_column_text(s, 0))].emplace_back(
        reinterpret_cast<const char*>(sqlite3_column_text(s, 1)), reinterpret_cast<const char*>(sqlite3_column_text(s, 2)));
  return grids;
}

std::string text_column(sqlite3_stmt* s, int i) {
  const unsigned char* text = sqlite3_column_text(s, i);
  return text ? reinterpret_cast<const char*>(text) : "";
}

}  // namespace

std::vector<StoredResult> read_results_store(const fs::path& path) {
  Database db = open_store_for_reading(path);
  Grids grids = read_grids(db);
  std::vector<StoredResult> results;
  sqlite3_stmt* s = db.prepare(
      "SELECT r.run, r.config, r.algorithm, m.metric, m.mean, m.ci95_low, m.ci95_high, r.seed FROM final_metrics m "
      "JOIN runs r ON r.run = m.run ORDER BY r.run, m.metric");
  while (sqlite3_step(s) == SQLITE_ROW) {
    StoredResult result;
    result.run = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    result.config = reinterpret_cast<const char*>(sqlite3_column_text(s, 1));
    result.algorithm = reinterpret_cast<const char*>(sqlite3_column_text(s, 2));
    result.metric = reinterpret_cast<const char*>(sqlite3_column_text(s, 3));
    auto column = [&](int i) { return sqlite3_column_type(s, i) == SQLITE_NULL ? NAN : sqlite3_column_double(s, i); };
    result.mean = column(4);
    result.ci95_low = column(5);
    result.ci95_high = column(6);
    result.seed = sqlite3_column_int64(s, 7);
    result.grid = grids[result.run];
    results.push_back(std::move(result));
  }
  return results;
}

std::vector<StoredCurve> read_evaluation_curves(const fs::path& path, const std::string& metric) {
  Database db = open_store_for_reading(path);
  Grids grids = read_grids(db);
  std::vector<StoredCurve> curves;
  sqlite3_stmt* s = db.prepare(
      "SELECT r.run, r.config, r.algorithm, r.seed, e.train_episode, AVG(e.value) FROM eval_episodes e "
      "JOIN runs r ON r.run = e.run WHERE e.metric = ? GROUP BY e.run, e.train_episode ORDER BY e.run, e.train_episode");
  bind_value(s, 1, metric);
  while (sqlite3_step(s) == SQLITE_ROW) {
    const std::string run = text_column(s, 0);
    if (curves.empty() || curves.back().run != run) {
      StoredCurve curve;
      curve.run = run;
      curve.config = text_column(s, 1);
      curve.algorithm = text_column(s, 2);
      curve.seed = sqlite3_column_int64(s, 3);
      curve.grid = grids[run];
      curves.push_back(std::move(curve));
    }
    if (sqlite3_column_type(s, 5) != SQLITE_NULL)
      curves.back().points.emplace_back(sqlite3_column_int64(s, 4), sqlite3_column_double(s, 5));
  }
  return curves;
}

ReportSpec read_report_spec(const fs::path& path) {
  Database db = open_store_for_reading(path);
  // The declaration of the scenario the runs share (registered), else the default report.
  const ReportSpec declared = [&] {
    std::vector<std::string> scenarios;
    sqlite3_stmt* s = db.prepare("SELECT DISTINCT scenario FROM runs");
    while (sqlite3_step(s) == SQLITE_ROW) scenarios.push_back(text_column(s, 0));
    if (scenarios.size() == 1 && registries().scenarios.contains(scenarios.front()))
      return registries().scenarios.get(scenarios.front()).report;
    return ReportSpec{};
  }();
  sqlite3_stmt* present = db.prepare("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'report'");
  if (sqlite3_step(present) == SQLITE_ROW && sqlite3_column_int64(present, 0) > 0) {
    sqlite3_stmt* s = db.prepare("SELECT spec FROM report");
    if (sqlite3_step(s) == SQLITE_ROW) {
      try {
        const nlohmann::json stored = nlohmann::json::parse(text_column(s, 0));
        ReportSpec spec = report_spec_from_json(stored);
        // A store written before --aggregate existed: the scenario's scores.
        if (!stored.contains("scores")) spec.scores = declared.scores;
        return spec;
      } catch (const nlohmann::json::exception& error) {
        throw Error(path.string() + ": the report table holds no report declaration: " + error.what());
      }
    }
  }
  // A store from before the report table.
  return declared;
}

std::vector<StoredInference> read_inference_costs(const fs::path& path) {
  Database db = open_store_for_reading(path);
  std::vector<StoredInference> costs;
  {
    sqlite3_stmt* s = db.prepare("SELECT COUNT(*) FROM sqlite_master WHERE type = 'table' AND name = 'inference'");
    const bool present = sqlite3_step(s) == SQLITE_ROW && sqlite3_column_int64(s, 0) > 0;
    if (!present) return costs;  // a store from before Table VIII
  }
  Grids grids = read_grids(db);
  sqlite3_stmt* s = db.prepare(
      "SELECT r.run, r.config, r.algorithm, i.networks, i.flops_per_step, i.parameters, i.latency_us_median,"
      " i.latency_us_p90, i.threads FROM inference i JOIN runs r ON r.run = i.run ORDER BY r.run");
  while (sqlite3_step(s) == SQLITE_ROW) {
    auto column = [&](int i) { return sqlite3_column_type(s, i) == SQLITE_NULL ? NAN : sqlite3_column_double(s, i); };
    StoredInference cost;
    cost.run = text_column(s, 0);
    cost.config = text_column(s, 1);
    cost.algorithm = text_column(s, 2);
    cost.networks = text_column(s, 3);
    cost.flops_per_step = column(4);
    cost.parameters = column(5);
    cost.latency_us_median = column(6);
    cost.latency_us_p90 = column(7);
    cost.threads = sqlite3_column_int(s, 8);
    cost.grid = grids[cost.run];
    costs.push_back(std::move(cost));
  }
  return costs;
}

}  // namespace marl
