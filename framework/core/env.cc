#include "framework/core/env.h"

#include <utility>

#include "framework/core/batched_env.h"
#include "framework/core/error.h"

namespace marl {
namespace {

// The rule for every action type: an index in [0, num_actions) that the mask allows. A value
// beyond int's range (from an int64 array) is outside like any other, never narrowed first.
template <typename Action>
void check_actions(const EnvSpec& spec, std::span<const std::uint8_t> masks, std::span<const Action> actions, int step) {
  if (actions.size() != static_cast<std::size_t>(spec.num_agents))
    throw IllegalActionError(spec.name + ": step " + std::to_string(step) + ": got " +
                             std::to_string(actions.size()) + " actions for " +
                             std::to_string(spec.num_agents) + " agents");
  for (int agent = 0; agent < spec.num_agents; ++agent) {
    const Action action = actions[agent];
    if (std::cmp_less(action, 0) || std::cmp_greater_equal(action, spec.num_actions))
      throw IllegalActionError(spec.name + ": step " + std::to_string(step) + ", agent " + std::to_string(agent) +
                               ": action " + std::to_string(action) + " is outside [0, " +
                               std::to_string(spec.num_actions) + ")");
    if (!masks[static_cast<std::size_t>(agent) * spec.num_actions + static_cast<std::size_t>(action)]) {
      std::string legal;
      for (int a = 0; a < spec.num_actions; ++a)
        if (masks[static_cast<std::size_t>(agent) * spec.num_actions + a]) {
          if (!legal.empty()) legal += ',';
          legal += std::to_string(a);  // appended, not `"," + std::string&&` (g++ 12 -Wrestrict false positive)
        }
      throw IllegalActionError(spec.name + ": step " + std::to_string(step) + ", agent " + std::to_string(agent) +
                               ": action " + std::to_string(action) + " is masked (legal: " + legal + ")");
    }
  }
}

}  // namespace

void check_joint_action(const EnvSpec& spec, std::span<const std::uint8_t> masks, std::span<const int> actions, int step) {
  check_actions(spec, masks, actions, step);
}

void check_joint_action(const EnvSpec& spec, std::span<const std::uint8_t> masks, std::span<const std::int64_t> actions,
                        int step) {
  check_actions(spec, masks, actions, step);
}

}  // namespace marl
