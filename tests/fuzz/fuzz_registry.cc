#include "tests/fuzz/fuzz_registry.h"

#include "algorithms/dqn/dqn_config.h"
#include "framework/config/value.h"
#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/core/registry.h"
#include "tests/fuzz/fuzz_support.h"

namespace marl::fuzz {

void register_validation_only_algorithms() {
  AlgorithmInfo info;
  info.name = "dqn";
  info.description = "DQN / Double DQN (parameters only: the fuzz build has no libtorch)";
  info.params = algorithms::dqn_schema();
  info.make = [](const EnvSpec&, const config::Params&, const LearnerContext&) -> std::unique_ptr<Learner> {
    throw Error("dqn: this build validates dqn configs but has no libtorch to train one");
  };
  registries().algorithms.add(std::move(info));
}

void build_settings(const Experiment& experiment) {
  experiment.scenario->make(experiment.scenario_params, experiment.seed);
  if (experiment.algorithm->name == "dqn") algorithms::DqnConfig::from_params(experiment.algo_params);
}

void check_resolved_round_trip(const Experiment& experiment, const std::filesystem::path& path) {
  const std::string document = config::format_toml_document(experiment.resolved);
  write_file_atomically(path, document);
  std::string reloaded;
  try {
    reloaded = config::format_toml_document(load_experiment(path.string(), {}).resolved);
  } catch (const Error& error) {
    check(false, std::string("the resolved config does not load back: ") + error.what() + "\n" + document);
  }
  check(reloaded == document, "the resolved config loads back differently:\n" + document + "---\n" + reloaded);
}

}  // namespace marl::fuzz
