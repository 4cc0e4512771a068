#include "framework/experiments/marl_eval_export.h"

#include <map>
#include <set>
#include <nlohmann/json.hpp>

#include "framework/core/io.h"
#include "framework/train/table_file.h"

namespace marl {
namespace fs = std::filesystem;

int write_marl_eval_json(const Sweep& sweep) {
  nlohmann::json root = nlohmann::json::object();
  int exported = 0;
  for (const auto& run : sweep.runs) {
    if (run_status(run.run_dir) != RunStatus::Finished) continue;
    const auto summary = nlohmann::json::parse(read_text_file(run.run_dir / "summary.json"));
    std::string task, seed = std::to_string(summary.value("seed", 0));
    for (std::size_t a = 0; a < sweep.axes.size(); ++a) {
      const std::string& assignment = run.overrides[run.overrides.size() - sweep.axes.size() + a];
      if (sweep.axes[a] == "run.seed") continue;
      task += (task.empty() ? "" : ",") + assignment;
    }
    if (task.empty()) task = "default";
    // Evaluations in order of training episode; metric -> values over that evaluation's episodes.
    std::map<long long, std::map<std::string, std::vector<double>>> evaluations;
    const TableFile eval = TableFile::read_all(run.run_dir / "eval.csv");
    for (const auto& row : eval.rows()) {
      auto& metrics = evaluations[std::stoll(row.at("train_episode"))];
      for (const auto& [column, value] : row) {
        if (column == "train_episode" || column == "eval_episode" || column == "seed" || value.empty()) continue;
        metrics[column].push_back(std::stod(value));
      }
    }
    // Per-step series (eval_series.csv, aligned to the horizon) as one metric per slot, so that
    // every metric stays a list over evaluation episodes as the format requires.
    if (fs::exists(run.run_dir / "eval_series.csv")) {
      const TableFile series = TableFile::read_all(run.run_dir / "eval_series.csv");
      for (const auto& row : series.rows()) {
        auto& metrics = evaluations[std::stoll(row.at("train_episode"))];
        const std::string& name = row.at("series");
        for (const auto& [column, value] : row)
          if (column.rfind("slot_", 0) == 0 && !value.empty()) metrics[name + "_" + column].push_back(std::stod(value));
      }
    }
    nlohmann::json entry = nlohmann::json::object();
    int k = 0;
    for (const auto& [episode, metrics] : evaluations) {
      nlohmann::json step = nlohmann::json::object();
      step["step_count"] = episode;
      for (const auto& [metric, values] : metrics) step[metric] = values;
      entry["step_" + std::to_string(k++)] = step;
    }
    if (!evaluations.empty()) {
      nlohmann::json absolute = nlohmann::json::object();
      for (const auto& [metric, values] : evaluations.rbegin()->second) absolute[metric] = values;
      entry["absolute_metrics"] = absolute;
    }
    root[summary.value("scenario", std::string("?"))][task][fs::path(run.config).stem().string()]["run_" + seed] = entry;
    ++exported;
  }
  // The marl-eval tools read the metric names of one run's last step and look them up in every
  // step of every run of the environment: give every step the same names, an empty list where a
  // metric was undefined in every episode (steps_to_full before any episode served everyone).
  for (auto& [env, tasks] : root.items()) {
    std::set<std::string> names;
    for (auto& [task, algorithms] : tasks.items())
      for (auto& [algorithm, runs] : algorithms.items())
        for (auto& [run, steps] : runs.items())
          for (auto& [step, metrics] : steps.items())
            for (auto& [metric, values] : metrics.items())
              if (metric != "step_count") names.insert(metric);
    for (auto& [task, algorithms] : tasks.items())
      for (auto& [algorithm, runs] : algorithms.items())
        for (auto& [run, steps] : runs.items())
          for (auto& [step, metrics] : steps.items())
            for (const std::string& name : names)
              if (!metrics.contains(name)) metrics[name] = nlohmann::json::array();
  }
  write_file_atomically(sweep.folder / "marl_eval.json", root.dump(1) + "\n");
  return exported;
}

}  // namespace marl
