#pragma once
// An experiment: one config file resolved into typed, validated settings. A config has four
// tables: [run] (name, seed, output folder), [trainer] (episodes, evaluation, checkpoints),
// [scenario] (name + the scenario's declared parameters) and [algo] (name + the algorithm's).

#include <cstdint>
#include <string>
#include <vector>

#include <optional>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/registry.h"

namespace marl {

// [run]. Each member's initial value is its parameter's default (run_parameters() binds them).
struct RunSettings {
  std::string name;          // "": the config file's stem
  std::uint64_t seed = 1;
  std::string out_dir = "runs";
  std::string description;
};

// [trainer]. Each member's initial value is its parameter's default (trainer_parameters()).
struct TrainerSettings {
  std::int64_t episodes = 1000;
  std::int64_t eval_every = 100;        // episodes between evaluations (0: only at the end)
  std::int64_t eval_episodes = 10;
  std::uint64_t eval_seed = 1000000;    // evaluation episode i uses seed eval_seed + i
  bool eval_at_start = false;           // also evaluate the untrained policy (train_episode 0)
  // The absolute metric (marl-eval): the policy of the evaluation with the highest mean return,
  // re-evaluated at the end with absolute_metric_factor x eval_episodes greedy episodes on seeds
  // eval_seed + i (the evaluation seeds and more); 0: none.
  std::int64_t absolute_metric_factor = 10;
  std::int64_t checkpoint_every = 100;  // episodes between checkpoints (0: only at the end)
  std::int64_t keep_checkpoints = 3;
  std::optional<int> threads_requested; // "auto" (nullopt): every core
  int threads = 1;                      // what threads_requested resolved to
  std::string progress = "auto";        // auto, bar, lines, none
  double progress_interval_s = 10.0;
  bool tensorboard = true;              // also write TensorBoard event files (scalars)
};

struct Experiment {
  std::string source;           // the config file it came from
  std::string run_name;
  std::uint64_t seed = 0;
  std::string out_root;         // runs are written to <out_root>/<run_name> unless --out is given
  TrainerSettings trainer;
  const ScenarioInfo* scenario = nullptr;
  config::Params scenario_params;
  const AlgorithmInfo* algorithm = nullptr;
  config::Params algo_params;
  config::Table resolved;       // every key with its value, written as the run's config.toml
};

// The declared keys of [run] and [trainer].
const config::BoundSchema<RunSettings>& run_parameters();
const config::BoundSchema<TrainerSettings>& trainer_parameters();
const config::Schema& run_schema();
const config::Schema& trainer_schema();

// Loads, composes (extends), overrides (--set) and validates a config.
Experiment load_experiment(const std::string& path, const std::vector<std::string>& overrides,
                           const Registries& registry = registries());
Experiment experiment_from_tree(const config::Table& tree, const std::string& source,
                                const Registries& registry = registries());

// Validates the [scenario] table alone (for check-env and probe): `name` picks the scenario.
config::Params validate_scenario_table(const ScenarioInfo& info, const config::Table& table);

// The [scenario] table of a run config (a preset), `extends` resolved, without validating the
// rest of the config (its algorithm may not be loaded: the Python bindings have none). When
// `scenario` is not empty, a config whose [scenario] name differs is refused, naming both.
config::Table scenario_table_from_config(const std::string& path, const std::string& scenario);

}  // namespace marl
