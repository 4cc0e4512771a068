#pragma once
// What the config targets (fuzz_config, fuzz_set) share: the torch learners' declared
// parameters, and the checks an accepted experiment must pass.

#include <filesystem>

#include "framework/train/experiment.h"

namespace marl::fuzz {

// Registers "dqn" with its real parameter declarations (algorithms/dqn/dqn_config.cc). The
// fuzz build has no libtorch, so its factory refuses to build a learner; validation and
// DqnConfig::from_params are the parts under test.
void register_validation_only_algorithms();

// Builds what a run builds from the validated parameters before training: the scenario's
// environment (its cross-key checks) and, for dqn, its DqnConfig.
void build_settings(const Experiment& experiment);

// The resolved config, written as a run's config.toml at `path`, loads back without error to
// the same document (aborts otherwise).
void check_resolved_round_trip(const Experiment& experiment, const std::filesystem::path& path);

}  // namespace marl::fuzz
