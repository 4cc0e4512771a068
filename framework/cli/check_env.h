#pragma once
// `marl check-env`: checks a scenario against the MultiAgentEnv contract.

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "framework/core/env.h"

namespace marl {

struct EnvCheck {
  std::string name;
  enum class Outcome { Pass, Fail, Skip } outcome = Outcome::Pass;
  std::string detail;
};

// Runs every contract check on environments built by `make` (called more than once).
// `episodes` random episodes are played per check, seeded from `seed`.
std::vector<EnvCheck> check_environment(const std::function<std::unique_ptr<MultiAgentEnv>()>& make, int episodes,
                                        std::uint64_t seed);

}  // namespace marl
