#pragma once
// An experiment: one config file resolved into typed, validated settings. A config has four
// tables: [run] (name, seed, output folder), [trainer] (episodes, evaluation, checkpoints),
// [scenario] (name + the scenario's declared parameters) and [algo] (name + the algorithm's).

#include <cstdint>
#include <string>
#include <vector>

#include "framework/config/params.h"
#include "framework/core/registry.h"

namespace marl {

struct TrainerSettings {
  std::int64_t episodes = 0;
  std::int64_t eval_every = 0;        // episodes between evaluations (0: only at the end)
  std::int64_t eval_episodes = 0;
  std::uint64_t eval_seed = 0;        // evaluation episode i uses seed eval_seed + i
  bool eval_at_start = false;         // also evaluate the untrained policy (train_episode 0)
  std::int64_t checkpoint_every = 0;  // episodes between checkpoints (0: only at the end)
  std::int64_t keep_checkpoints = 0;
  int threads = 1;
  std::string progress;               // auto, bar, lines, none
  double progress_interval_s = 0;
  bool tensorboard = true;            // also write TensorBoard event files (scalars)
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
const config::Schema& run_schema();
const config::Schema& trainer_schema();

// Loads, composes (extends), overrides (--set) and validates a config.
Experiment load_experiment(const std::string& path, const std::vector<std::string>& overrides,
                           const Registries& registry = registries());
Experiment experiment_from_tree(const config::Table& tree, const std::string& source,
                                const Registries& registry = registries());

// Validates the [scenario] table alone (for check-env and probe): `name` picks the scenario.
config::Params validate_scenario_table(const ScenarioInfo& info, const config::Table& table);

}  // namespace marl
