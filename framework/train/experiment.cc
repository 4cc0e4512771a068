#include "framework/train/experiment.h"

#include <filesystem>
#include <thread>

#include "framework/config/loader.h"
#include "framework/core/error.h"

namespace marl {

using namespace config;

const Schema& run_schema() {
  static const Schema schema = {
      param_string("name", "", "run name; the run folder is <out_dir>/<name> (default: the config file's stem)"),
      param_int("seed", 1, "run seed: every random stream of the run derives from it").at_least(0),
      param_string("out_dir", "runs", "folder that holds run folders"),
      param_string("description", "", "free text kept with the run"),
  };
  return schema;
}

const Schema& trainer_schema() {
  static const Schema schema = {
      param_int("episodes", 1000, "training episodes").at_least(1),
      param_int("eval_every", 100, "episodes between greedy evaluations (0: only at the end)").at_least(0),
      param_int("eval_episodes", 10, "greedy episodes per evaluation").at_least(1),
      param_int("eval_seed", 1000000,
                "evaluation episode i uses seed eval_seed + i (no training episode uses these seeds)").at_least(0),
      param_bool("eval_at_start", false, "also evaluate the untrained policy before the first episode (train_episode 0)"),
      param_int("checkpoint_every", 100, "episodes between checkpoints (0: only at the end)").at_least(0),
      param_int("keep_checkpoints", 3, "checkpoints kept on disk (the newest)").at_least(1),
      param_int_or_auto("threads", "compute threads for the learner's tensors (\"auto\": every core)").at_least(1),
      param_string("progress", "auto", "progress display: a bar on a terminal, lines otherwise (auto)")
          .one_of({"auto", "bar", "lines", "none"}),
      param_real("progress_interval_s", 10.0, "seconds between progress lines (progress = \"lines\")").above(0),
      param_bool("tensorboard", true, "also write TensorBoard event files (scalars) to <run>/tensorboard"),
  };
  return schema;
}

namespace {

const Table& require_table(const Table& tree, const std::string& key, const std::string& source) {
  auto found = tree.find(key);
  if (found == tree.end())
    throw Error(source + ": missing [" + key + "] table (with at least name = \"...\")");
  if (!found->second.is_table())
    throw Error(found->second.origin.describe() + ": " + key + " must be a table, got " + found->second.type_name());
  return found->second.as_table();
}

const std::string& require_name(const Table& table, const std::string& section, const std::string& source,
                                const std::vector<std::string>& known) {
  auto found = table.find("name");
  if (found == table.end()) {
    std::string list;
    for (const auto& name : known) list += (list.empty() ? "" : ", ") + name;
    throw Error(source + ": [" + section + "] has no name; registered: " + list);
  }
  if (!found->second.is_string())
    throw Error(found->second.origin.describe() + ": " + section + ".name: expected a string, got " +
                found->second.type_name());
  return found->second.as_string();
}

template <typename Info>
const Info& lookup(const Registry<Info>& registry, const Table& table, const std::string& section,
                   const std::string& source) {
  const std::string& name = require_name(table, section, source, registry.names());
  try {
    return registry.get(name);
  } catch (const Error& error) {
    throw Error(table.at("name").origin.describe() + ": " + section + ".name: " + error.what());
  }
}

Table with_name(const Params& params, const std::string& name) {
  Table table = params.values();
  Value value;
  value.data = name;
  table["name"] = value;
  return table;
}

Value table_value(Table table) {
  Value value;
  value.data = std::move(table);
  return value;
}

}  // namespace

Params validate_scenario_table(const ScenarioInfo& info, const Table& table) {
  return validate_section("scenario", info.params, table, {"name"});
}

Experiment experiment_from_tree(const Table& tree, const std::string& source, const Registries& registry) {
  static const std::vector<std::string> sections = {"run", "trainer", "scenario", "algo"};
  for (const auto& [key, value] : tree) {
    if (std::find(sections.begin(), sections.end(), key) != sections.end()) continue;
    std::string message = value.origin.describe() + ": unknown top-level key '" + key + "'";
    if (auto suggestion = closest_match(key, sections)) message += " (did you mean '" + *suggestion + "'?)";
    message += "; a config holds extends = \"...\" and the tables [run], [trainer], [scenario], [algo]";
    throw Error(message);
  }
  static const Table empty;
  auto optional_table = [&](const std::string& key) -> const Table& {
    auto found = tree.find(key);
    if (found == tree.end()) return empty;
    if (!found->second.is_table())
      throw Error(found->second.origin.describe() + ": " + key + " must be a table, got " + found->second.type_name());
    return found->second.as_table();
  };

  Experiment experiment;
  experiment.source = source;
  const Params run = validate_section("run", run_schema(), optional_table("run"));
  const Params trainer = validate_section("trainer", trainer_schema(), optional_table("trainer"));
  const Table& scenario_table = require_table(tree, "scenario", source);
  const Table& algo_table = require_table(tree, "algo", source);
  experiment.scenario = &lookup(registry.scenarios, scenario_table, "scenario", source);
  experiment.algorithm = &lookup(registry.algorithms, algo_table, "algo", source);
  experiment.scenario_params = validate_scenario_table(*experiment.scenario, scenario_table);
  experiment.algo_params = validate_section("algo", experiment.algorithm->params, algo_table, {"name"});

  experiment.run_name = run.get_string("name");
  if (experiment.run_name.empty()) experiment.run_name = std::filesystem::path(source).stem().string();
  if (experiment.run_name.find('/') != std::string::npos || experiment.run_name == "." || experiment.run_name == "..")
    run.fail("name", "a run name cannot contain '/' or be '.' or '..'");
  experiment.seed = static_cast<std::uint64_t>(run.get_int("seed"));
  experiment.out_root = run.get_string("out_dir");

  TrainerSettings& settings = experiment.trainer;
  settings.episodes = trainer.get_int("episodes");
  settings.eval_every = trainer.get_int("eval_every");
  settings.eval_episodes = trainer.get_int("eval_episodes");
  settings.eval_seed = static_cast<std::uint64_t>(trainer.get_int("eval_seed"));
  settings.eval_at_start = trainer.get_bool("eval_at_start");
  settings.checkpoint_every = trainer.get_int("checkpoint_every");
  settings.keep_checkpoints = trainer.get_int("keep_checkpoints");
  const auto cores = static_cast<std::int64_t>(std::max(1u, std::thread::hardware_concurrency()));
  settings.threads = static_cast<int>(trainer.get_int_or_auto("threads", cores));
  settings.progress = trainer.get_string("progress");
  settings.progress_interval_s = trainer.get_real("progress_interval_s");
  settings.tensorboard = trainer.get_bool("tensorboard");

  Table run_values = run.values();
  run_values["name"].data = experiment.run_name;
  experiment.resolved["run"] = table_value(run_values);
  experiment.resolved["trainer"] = table_value(trainer.values());
  experiment.resolved["scenario"] = table_value(with_name(experiment.scenario_params, experiment.scenario->name));
  experiment.resolved["algo"] = table_value(with_name(experiment.algo_params, experiment.algorithm->name));
  return experiment;
}

Experiment load_experiment(const std::string& path, const std::vector<std::string>& overrides,
                           const Registries& registry) {
  Table tree = load_config_file(path);
  apply_overrides(tree, overrides);
  return experiment_from_tree(tree, path, registry);
}

}  // namespace marl
