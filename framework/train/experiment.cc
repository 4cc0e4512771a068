#include "framework/train/experiment.h"

#include <filesystem>
#include <thread>

#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/train/config_tables.h"

namespace marl {

using namespace config;

const BoundSchema<RunSettings>& run_parameters() {
  using C = RunSettings;
  static const BoundSchema<C> bound = [] {
    BoundSchema<C> s;
    s.bind("name", &C::name, "run name; the run folder is <out_dir>/<name> (default: the config file's stem)");
    s.bind("seed", &C::seed, "run seed: every random stream of the run derives from it").at_least(0);
    s.bind("out_dir", &C::out_dir, "folder that holds run folders");
    s.bind("description", &C::description, "free text kept with the run");
    return s;
  }();
  return bound;
}

const BoundSchema<TrainerSettings>& trainer_parameters() {
  using C = TrainerSettings;
  static const BoundSchema<C> bound = [] {
    BoundSchema<C> s;
    s.bind("episodes", &C::episodes, "training episodes").at_least(1);
    s.bind("eval_every", &C::eval_every, "episodes between greedy evaluations (0: only at the end)").at_least(0);
    s.bind("eval_episodes", &C::eval_episodes, "greedy episodes per evaluation").at_least(1);
    s.bind("eval_seed", &C::eval_seed,
           "evaluation episode i uses seed eval_seed + i (no training episode uses these seeds)")
        .at_least(0);
    s.bind("eval_at_start", &C::eval_at_start,
           "also evaluate the untrained policy before the first episode (train_episode 0)");
    s.bind("absolute_metric_factor", &C::absolute_metric_factor,
           "the best evaluation's policy (highest mean return) is re-evaluated at the end on this many times "
           "eval_episodes episodes, seeds eval_seed + i (summary.json \"absolute_metric\"; 0: not at all)")
        .range(0, 1000);
    s.bind("checkpoint_every", &C::checkpoint_every, "episodes between checkpoints (0: only at the end)").at_least(0);
    s.bind("keep_checkpoints", &C::keep_checkpoints, "checkpoints kept on disk (the newest)").at_least(1);
    s.bind("threads", &C::threads_requested, "compute threads for the learner's tensors (\"auto\": every core)")
        .at_least(1);
    s.bind("progress", &C::progress, "progress display: a bar on a terminal, lines otherwise (auto)")
        .one_of({"auto", "bar", "lines", "none"});
    s.bind("progress_interval_s", &C::progress_interval_s, "seconds between progress lines (progress = \"lines\")")
        .above(0);
    s.bind("tensorboard", &C::tensorboard, "also write TensorBoard event files (scalars) to <run>/tensorboard");
    return s;
  }();
  return bound;
}

const Schema& run_schema() {
  static const Schema schema = run_parameters().schema();
  return schema;
}

const Schema& trainer_schema() {
  static const Schema schema = trainer_parameters().schema();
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

const Table& config_table(const Table& tree, const std::string& key) {
  static const Table empty;
  auto found = tree.find(key);
  if (found == tree.end()) return empty;
  if (!found->second.is_table())
    throw Error(found->second.origin.describe() + ": " + key + " must be a table, got " + found->second.type_name());
  return found->second.as_table();
}

Table scenario_table_of(const Table& tree, const std::string& source, const std::string& scenario) {
  const Table& table = config_table(tree, "scenario");
  if (auto name = table.find("name"); !scenario.empty() && name != table.end() && name->second.is_string() &&
                                      name->second.as_string() != scenario)
    throw Error(source + ": its [scenario] is '" + name->second.as_string() + "', not '" + scenario + "'");
  return table;
}

Table scenario_table_from_config(const std::string& path, const std::string& scenario) {
  return scenario_table_of(config::load_config_file(path), path, scenario);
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
  Experiment experiment;
  experiment.source = source;
  const Params run = validate_section("run", run_schema(), config_table(tree, "run"));
  const Params trainer = validate_section("trainer", trainer_schema(), config_table(tree, "trainer"));
  const Table& scenario_table = require_table(tree, "scenario", source);
  const Table& algo_table = require_table(tree, "algo", source);
  experiment.scenario = &lookup(registry.scenarios, scenario_table, "scenario", source);
  experiment.algorithm = &lookup(registry.algorithms, algo_table, "algo", source);
  experiment.scenario_params = validate_scenario_table(*experiment.scenario, scenario_table);
  experiment.algo_params = validate_section("algo", experiment.algorithm->params, algo_table, {"name"});

  const RunSettings run_settings = run_parameters().make(run);
  experiment.run_name = run_settings.name;
  if (experiment.run_name.empty()) experiment.run_name = std::filesystem::path(source).stem().string();
  if (experiment.run_name.find('/') != std::string::npos || experiment.run_name == "." || experiment.run_name == "..")
    run.fail("name", "a run name cannot contain '/' or be '.' or '..'");
  experiment.seed = run_settings.seed;
  experiment.out_root = run_settings.out_dir;

  TrainerSettings& settings = experiment.trainer;
  settings = trainer_parameters().make(trainer);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  settings.threads = settings.threads_requested.value_or(cores);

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
