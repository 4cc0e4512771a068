#include "framework/core/env.h"

#include <fmt/format.h>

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

std::vector<std::string> entity_set_problems(const EnvSpec& spec) {
  std::vector<std::string> problems;
  if (!spec.entities) return problems;
  const EntitySet& set = *spec.entities;
  const std::string where = fmt::format("{}: entity set '{}'", spec.name, set.name);
  if (set.max_count < 1) problems.push_back(fmt::format("{}: max_count is {}, needs at least 1 slot", where, set.max_count));
  if (set.features.empty()) problems.push_back(where + ": declares no features");
  if (set.presence_feature < -1 || set.presence_feature >= set.feature_count())
    problems.push_back(fmt::format("{}: presence_feature {} is not one of its {} features (or -1)", where,
                                   set.presence_feature, set.feature_count()));
  if (set.addresses_actions() && set.first_action + set.max_count > spec.num_actions)
    problems.push_back(fmt::format("{}: actions {}..{} address its slots, but there are {} actions", where,
                                   set.first_action, set.first_action + set.max_count - 1, spec.num_actions));
  if (set.first_action < -1) problems.push_back(fmt::format("{}: first_action {} (allowed: -1 or an action)", where, set.first_action));
  if (!problems.empty()) return problems;
  // Which slot's feature claims each entry: every (slot, feature) needs an entry of its own.
  std::vector<std::pair<int, int>> owner(static_cast<std::size_t>(spec.obs_dim), {-1, -1});
  for (int slot = 0; slot < set.max_count; ++slot) {
    for (int f = 0; f < set.feature_count(); ++f) {
      const int index = set.observation_index(slot, f);
      const std::string& name = set.features[static_cast<std::size_t>(f)].name;
      if (index < 0 || index >= spec.obs_dim) {
        problems.push_back(fmt::format("{}: feature '{}' of slot {} is observation entry {}, outside [0, {})", where,
                                       name, slot, index, spec.obs_dim));
        return problems;
      }
      auto& claimed = owner[static_cast<std::size_t>(index)];
      if (claimed.first >= 0) {
        problems.push_back(fmt::format("{}: feature '{}' of slot {} and feature '{}' of slot {} are both entry {}", where,
                                       name, slot, set.features[static_cast<std::size_t>(claimed.second)].name,
                                       claimed.first, index));
        return problems;
      }
      claimed = {slot, f};
    }
  }
  return problems;
}

std::vector<int> own_feature_indices(const EnvSpec& spec) {
  std::vector<char> claimed(static_cast<std::size_t>(spec.obs_dim), 0);
  if (spec.entities)
    for (int slot = 0; slot < spec.entities->max_count; ++slot)
      for (int f = 0; f < spec.entities->feature_count(); ++f) {
        const int index = spec.entities->observation_index(slot, f);
        if (index >= 0 && index < spec.obs_dim) claimed[static_cast<std::size_t>(index)] = 1;
      }
  std::vector<int> own;
  for (int index = 0; index < spec.obs_dim; ++index)
    if (!claimed[static_cast<std::size_t>(index)]) own.push_back(index);
  return own;
}

bool entity_present(const EntitySet& set, std::span<const float> observation, int slot) {
  if (set.presence_feature >= 0)
    return observation[static_cast<std::size_t>(set.observation_index(slot, set.presence_feature))] != 0.0f;
  for (int f = 0; f < set.feature_count(); ++f)
    if (observation[static_cast<std::size_t>(set.observation_index(slot, f))] != 0.0f) return true;
  return false;
}

}  // namespace marl
