#include "framework/experiments/marl_eval_export.h"

#include <map>
#include <set>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "framework/config/value.h"
#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/train/experiment.h"
#include "framework/train/run_folder.h"
#include "framework/train/table_file.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

// Removes a dotted key ("scenario.users.count") from a nested table.
void erase_dotted(config::Table& table, const std::string& key) {
  const auto dot = key.find('.');
  const auto found = table.find(key.substr(0, dot));
  if (found == table.end()) return;
  if (dot == std::string::npos) {
    table.erase(found);
  } else if (found->second.is_table()) {
    erase_dotted(found->second.as_table(), key.substr(dot + 1));
  }
}

// A base config's method apart from the sweep's grid, as `marl compare` groups runs
// (method_of_run: the resolved config without [run] and the trainer keys that change no
// result), split into what the learner is (everything but [scenario]) and what it is trained
// on ([scenario]).
struct ConfigParts {
  std::string algorithm, scenario;
};

ConfigParts config_parts(const Sweep& sweep, const SweepRun& run) {
  config::Table table = load_experiment(run.config, run.overrides).resolved;
  table.erase("run");
  if (auto trainer = table.find("trainer"); trainer != table.end() && trainer->second.is_table()) {
    for (const char* key : kTrainerKeysWithoutEffectOnResults) trainer->second.as_table().erase(key);
    trainer->second.as_table().erase("tensorboard");
  }
  for (const auto& axis : sweep.axes) erase_dotted(table, axis);
  config::Table scenario;
  if (auto found = table.find("scenario"); found != table.end()) {
    scenario.insert(*found);
    table.erase(found);
  }
  return {config::format_toml_document(table), config::format_toml_document(scenario)};
}

bool is_algo_axis(const std::string& axis) { return axis.rfind("algo.", 0) == 0; }

// A folder's evaluations (eval.csv and eval_series.csv: a run folder's, or its absolute/) in
// order of training episode: metric -> values over that evaluation's episodes. Per-step series
// (aligned to the horizon) become one metric per slot, so that every metric stays a list over
// evaluation episodes as the format requires.
using Evaluations = std::map<long long, std::map<std::string, std::vector<double>>>;

Evaluations read_evaluations(const fs::path& folder) {
  Evaluations evaluations;
  const TableFile eval = TableFile::read_all(folder / "eval.csv");
  for (const auto& row : eval.rows()) {
    auto& metrics = evaluations[std::stoll(row.at("train_episode"))];
    for (const auto& [column, value] : row) {
      if (column == "train_episode" || column == "eval_episode" || column == "seed" || value.empty()) continue;
      metrics[column].push_back(std::stod(value));
    }
  }
  if (fs::exists(folder / "eval_series.csv")) {
    const TableFile series = TableFile::read_all(folder / "eval_series.csv");
    for (const auto& row : series.rows()) {
      auto& metrics = evaluations[std::stoll(row.at("train_episode"))];
      const std::string& name = row.at("series");
      for (const auto& [column, value] : row)
        if (column.rfind("slot_", 0) == 0 && !value.empty()) metrics[name + "_" + column].push_back(std::stod(value));
    }
  }
  return evaluations;
}

}  // namespace

int write_marl_eval_json(const Sweep& sweep) {
  // Whether the sweep's base configs are methods (they differ in what the learner is: its
  // [algo], its training; perhaps its [scenario] too, as an ablation's action space) or tasks
  // (the same learner on other [scenario] tables). Decided by the sweep, not by which runs have
  // finished, so that the labels stay the same while a sweep fills in.
  std::map<std::string, ConfigParts> parts;  // base config -> its parts
  for (const auto& run : sweep.runs)
    if (!parts.count(run.config)) parts[run.config] = config_parts(sweep, run);
  std::set<std::string> algorithm_parts;
  for (const auto& [config, part] : parts) algorithm_parts.insert(part.algorithm);
  const bool configs_are_methods = algorithm_parts.size() > 1;
  const bool configs_are_tasks = !configs_are_methods && parts.size() > 1;

  nlohmann::json root = nlohmann::json::object();
  std::map<std::string, std::string> exported_as;  // "env / task / algorithm / run_<seed>" -> run name
  int exported = 0;
  for (const auto& run : sweep.runs) {
    if (run_status(run.run_dir) != RunStatus::Finished) continue;
    const auto summary = nlohmann::json::parse(read_text_file(run.run_dir / "summary.json"));
    const std::string stem = fs::path(run.config).stem().string();
    const std::string env = summary.value("scenario", std::string("?")), seed = std::to_string(summary.value("seed", 0));
    // The algorithm: the base config's stem where the configs are methods, else the learner's
    // name; then the run's values of the grid's algo.* keys. The task: the stem where the
    // configs are tasks, then the run's other grid values but the seed.
    std::string algorithm = configs_are_methods ? stem : summary.value("algorithm", std::string("?"));
    std::string task = configs_are_tasks ? stem : "";
    for (std::size_t a = 0; a < sweep.axes.size(); ++a) {
      const std::string& axis = sweep.axes[a];
      const std::string& assignment = run.overrides[run.overrides.size() - sweep.axes.size() + a];
      if (axis == "run.seed") continue;
      if (is_algo_axis(axis)) {
        if (axis != "algo.name" || configs_are_methods) algorithm += "," + assignment;  // else it is the name already
      } else {
        task += (task.empty() ? "" : ",") + assignment;
      }
    }
    if (task.empty()) task = "default";
    const std::string where = env + " / " + task + " / " + algorithm + " / run_" + seed;
    if (const auto [other, inserted] = exported_as.emplace(where, run.name); !inserted)
      throw Error(fmt::format("{}: runs {} and {} would both be {}: they differ in nothing that names a task, an "
                              "algorithm or a seed",
                              (sweep.folder / "marl_eval.json").string(), other->second, run.name, where));
    const Evaluations evaluations = read_evaluations(run.run_dir);
    nlohmann::json entry = nlohmann::json::object();
    int k = 0;
    for (const auto& [episode, metrics] : evaluations) {
      nlohmann::json step = nlohmann::json::object();
      step["step_count"] = episode;
      for (const auto& [metric, values] : metrics) step[metric] = values;
      entry["step_" + std::to_string(k++)] = step;
    }
    // The absolute metric: the best policy's re-evaluation (<run>/absolute/, trainer.absolute_metric_factor),
    // else (a run trained without it) the final evaluation's episodes.
    const Evaluations absolute_evaluation =
        fs::exists(run.run_dir / "absolute" / "eval.csv") ? read_evaluations(run.run_dir / "absolute") : Evaluations{};
    const Evaluations& absolute_source = absolute_evaluation.empty() ? evaluations : absolute_evaluation;
    if (!absolute_source.empty()) {
      nlohmann::json absolute = nlohmann::json::object();
      for (const auto& [metric, values] : absolute_source.rbegin()->second) absolute[metric] = values;
      entry["absolute_metrics"] = absolute;
    }
    root[env][task][algorithm]["run_" + seed] = entry;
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
