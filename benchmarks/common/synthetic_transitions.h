#pragma once
// Random joint transitions of a uavbs-sized problem for the learner benchmarks: 4 agents,
// observation 126, 47 actions (the sizes of benchmarks/nn), a global state of the 4
// observations side by side (504, as uavbs gives it), every action legal except a random ~third.

#include <cstdint>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/rng.h"

namespace marl::benchmarks {

inline EnvSpec uavbs_sized_spec() {
  EnvSpec spec;
  spec.name = "bench";
  spec.num_agents = 4;
  spec.obs_dim = 126;
  spec.num_actions = 47;
  spec.state_dim = 4 * 126;
  spec.horizon = 60;
  return spec;
}

struct SyntheticTransitions {
  explicit SyntheticTransitions(const EnvSpec& spec) : spec(spec), rng(7) {
    observations.resize(spec.observation_size());
    next_observations.resize(spec.observation_size());
    state.resize(static_cast<std::size_t>(spec.state_dim));
    next_state.resize(static_cast<std::size_t>(spec.state_dim));
    masks.resize(spec.mask_size());
    next_masks.resize(spec.mask_size());
    actions.resize(spec.num_agents);
    rewards.resize(spec.num_agents);
  }
  // The next random transition; `last` truncates the episode with it. `stream`: its copy.
  TransitionView next(bool last, int stream = 0) {
    for (auto* field : {&observations, &next_observations, &state, &next_state})
      for (auto& v : *field) v = static_cast<float>(rng.uniform(-1, 1));
    for (auto* m : {&masks, &next_masks})
      for (std::size_t i = 0; i < m->size(); ++i) (*m)[i] = i % spec.num_actions == 0 || rng.uniform() < 0.67;
    for (int a = 0; a < spec.num_agents; ++a) {
      int action;
      do action = static_cast<int>(rng.uniform_int(spec.num_actions));
      while (!masks[static_cast<std::size_t>(a) * spec.num_actions + action]);
      actions[a] = action;
      rewards[a] = static_cast<float>(rng.uniform(-1, 1));
    }
    return {observations, masks, state, actions, rewards, next_observations, next_masks, next_state, false, last, stream};
  }
  EnvSpec spec;
  Rng rng;
  std::vector<float> observations, next_observations, state, next_state, rewards;
  std::vector<std::uint8_t> masks, next_masks;
  std::vector<int> actions;
};

}  // namespace marl::benchmarks
