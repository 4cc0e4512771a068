#include "framework/train/evaluation_log.h"

#include <cmath>
#include <fmt/format.h>

#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/train/evaluation_summary.h"

namespace marl {
namespace fs = std::filesystem;
namespace {

nlohmann::json number_or_null(double value) { return std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value); }

nlohmann::json series_json(const std::map<std::string, SeriesSummary>& summary) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [name, series] : summary) {
    nlohmann::json& entry = out[name];
    entry["episodes"] = series.episodes;
    entry["slot"] = nlohmann::json::array();
    for (std::size_t slot = 1; slot <= series.mean.size(); ++slot) entry["slot"].push_back(slot);
    const std::pair<const char*, const std::vector<double>*> columns[] = {
        {"mean", &series.mean}, {"std", &series.std}, {"ci95_low", &series.ci95_low}, {"ci95_high", &series.ci95_high}};
    for (const auto& [key, values] : columns) {
      entry[key] = nlohmann::json::array();
      for (double v : *values) entry[key].push_back(number_or_null(v));
    }
  }
  return out;
}

}  // namespace

EvaluationLog::EvaluationLog(std::size_t horizon) : horizon_(horizon), eval_series_table_(make_series_table(horizon)) {}

TableFile EvaluationLog::make_series_table(std::size_t length) {
  std::vector<std::string> columns = {"train_episode", "eval_episode", "seed", "series"};
  for (std::size_t slot = 1; slot <= length; ++slot) columns.push_back(fmt::format("slot_{}", slot));
  return TableFile(columns);
}

std::map<std::string, std::map<std::string, double>> EvaluationLog::record(const std::vector<EpisodeResult>& results,
                                                                             std::int64_t train_episodes) {
  for (std::size_t i = 0; i < results.size(); ++i) {
    auto numbers = result_numbers(results[i]);
    numbers["train_episode"] = static_cast<double>(train_episodes);
    numbers["eval_episode"] = static_cast<double>(i);
    numbers["seed"] = static_cast<double>(results[i].seed);
    eval_table_.add_row(numbers);
    for (const auto& [name, series] : results[i].metrics.series) {
      const std::vector<double> aligned = aligned_series(series, horizon_);
      if (aligned.empty()) continue;
      std::map<std::string, double> row = {{"train_episode", numbers["train_episode"]},
                                           {"eval_episode", numbers["eval_episode"]}, {"seed", numbers["seed"]}};
      for (std::size_t slot = 0; slot < aligned.size(); ++slot) row[fmt::format("slot_{}", slot + 1)] = aligned[slot];
      eval_series_table_.add_row(row, {{"series", name}});
    }
  }
  const auto summary = summarize(results);
  nlohmann::json entry;
  entry["train_episode"] = train_episodes;
  for (const auto& [metric, stats] : summary) {
    const double mean = stats.at("mean");
    entry[metric] = std::isnan(mean) ? nlohmann::json(nullptr) : nlohmann::json(mean);
  }
  last_series_ = series_json(summarize_series(results, horizon_));
  if (!last_series_.empty()) entry["series"] = last_series_;
  history_.push_back(entry);
  last_summary_ = nlohmann::json::object();
  for (const auto& [metric, stats] : summary)
    for (const auto& [name, value] : stats)
      last_summary_[metric][name] = std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value);
  return summary;
}

void EvaluationLog::restore(const fs::path& run_dir, std::int64_t train_episodes, std::uint64_t eval_rows,
                            nlohmann::json last_summary) {
  last_summary_ = std::move(last_summary);
  eval_table_ = TableFile::read(run_dir / "eval.csv", eval_rows);
  if (fs::exists(run_dir / "eval_history.json")) {
    history_ = nlohmann::json::parse(read_text_file(run_dir / "eval_history.json"));
    while (!history_.empty() && history_.back()["train_episode"].get<std::int64_t>() > train_episodes)
      history_.erase(history_.size() - 1);
  }
  // eval_series.csv as it was at the checkpoint: the rows of evaluations up to train_episodes.
  eval_series_table_ = make_series_table(horizon_);
  if (const fs::path path = run_dir / "eval_series.csv"; fs::exists(path)) {
    const TableFile stored = TableFile::read_all(path);
    for (const auto& row : stored.rows()) {
      if (std::stoll(row.at("train_episode")) > train_episodes) continue;
      std::map<std::string, double> numbers;
      for (const auto& [column, value] : row)
        if (column != "series" && !value.empty()) numbers[column] = std::stod(value);
      eval_series_table_.add_row(numbers, {{"series", row.at("series")}});
    }
  }
  if (!history_.empty()) last_series_ = history_.back().value("series", nlohmann::json::object());
}

void EvaluationLog::write(const fs::path& run_dir) const {
  eval_table_.write(run_dir / "eval.csv");
  if (eval_series_table_.size() > 0) eval_series_table_.write(run_dir / "eval_series.csv");
  write_file_atomically(run_dir / "eval_history.json", history_.dump(1) + "\n");
}

nlohmann::json EvaluationLog::protocol(const EnvSpec& spec, const TrainerSettings& t) const {
  const bool held_out = spec.seed_dependent;
  nlohmann::json block;
  block["protocol"] = held_out ? "held_out_seeds" : "fixed";
  const std::string& declared = spec.evaluation_protocol;
  block["description"] =
      !declared.empty() ? declared
      : held_out ? "greedy episodes on evaluation seeds that no training episode uses: generalisation to unseen episodes"
                 : "the episodes do not depend on the seed: greedy episodes on the training environment; confidence "
                   "across training conditions comes from the training seeds";
  block["mode"] = "greedy";
  block["episodes"] = t.eval_episodes;
  block["first_seed"] = t.eval_seed;
  nlohmann::json seeds = nlohmann::json::array();
  for (std::int64_t i = 0; i < t.eval_episodes; ++i) seeds.push_back(t.eval_seed + static_cast<std::uint64_t>(i));
  block["seeds"] = seeds;
  block["episodes_depend_on_seed"] = held_out;
  block["seeds_disjoint_from_training"] = true;  // by construction: training_episode_seed()
  block["training_seeds"] =
      "training episode e uses derive_seed(run.seed, e), derived again while it falls in [first_seed, first_seed + "
      "episodes)";
  block["every"] = t.eval_every;
  block["at_start"] = t.eval_at_start;
  block["train_episode"] = history_.empty() ? nlohmann::json(nullptr) : history_.back().at("train_episode");
  block["confidence"] = "95% percentile bootstrap of the mean over the evaluation episodes (2000 resamples)";
  block["series_alignment"] =
      "slot k holds the value after step k; an episode that ended earlier keeps its final value up to the horizon";
  block["horizon"] = spec.horizon;
  return block;
}

void EvaluationLog::write_trace(const fs::path& file, const std::string& scenario, const std::string& run,
                                std::int64_t train_episodes, const EpisodeResult& episode,
                                const std::vector<std::string>& records) {
  nlohmann::ordered_json trace;
  trace["scenario"] = scenario;
  trace["run"] = run;
  trace["train_episode"] = train_episodes;
  trace["eval_episode"] = 0;
  trace["seed"] = episode.seed;
  trace["steps"] = episode.steps;
  trace["records"] = nlohmann::ordered_json::array();
  for (std::size_t i = 0; i < records.size(); ++i) {
    try {
      trace["records"].push_back(nlohmann::ordered_json::parse(records[i]));
    } catch (const nlohmann::json::parse_error& error) {
      throw Error(fmt::format("{}: trace record {} (trace_record_json) is not JSON: {}", scenario, i, error.what()));
    }
  }
  write_file_atomically(file, trace.dump(1) + "\n");
}

}  // namespace marl
