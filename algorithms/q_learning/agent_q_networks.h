#pragma once
// The Q-learning kit's per-agent Q-networks (dqn, vdn, qmix): how they are shaped and seeded, and
// epsilon-greedy acting on them through either backend (libtorch, or NativeQNetworks).
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <span>
#include <vector>

#include "algorithms/q_learning/epsilon_greedy.h"
#include "algorithms/q_learning/native_q_networks.h"
#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// One member per agent, or one shared member whose input carries the one-hot agent id; seeded
// from the learner's seed.
inline nn::BatchedMlpOptions agent_q_network_options(const EnvSpec& spec, const std::vector<int>& hidden,
                                                     nn::Activation activation, bool share_parameters,
                                                     std::uint64_t learner_seed) {
  nn::BatchedMlpOptions options;
  options.members = share_parameters ? 1 : spec.num_agents;
  options.shape.input_dim = spec.obs_dim + (share_parameters ? spec.num_agents : 0);
  options.shape.hidden = hidden;
  options.shape.output_dim = spec.num_actions;
  options.activation = activation;
  options.seed = derive_seed(learner_seed, 1);
  return options;
}

// What epsilon-greedy acting reuses from step to step.
struct EpsilonGreedyScratch {
  std::vector<char> explore;
  std::vector<int> legal;
  torch::Tensor q_values;  // keeps the torch backend's host Q-values alive while they are read
};

// The joint action of agents acting epsilon-greedily (exploration rate `epsilon`; 0 when
// greedy) on the online Q-networks: who explores is drawn first, so that the network runs only
// when an agent is greedy, through `native` when the learner has the native backend, else through
// libtorch on `device`. The draws are epsilon_greedy.h's.
inline void act_epsilon_greedy(const EnvSpec& spec, const StepView& view, ActMode mode, double epsilon,
                               nn::BatchedMlpImpl& online, NativeQNetworks* native, bool share_parameters,
                               const torch::Device& device, std::int64_t steps_done, Rng& rng, std::span<int> actions,
                               EpsilonGreedyScratch& scratch) {
  const int agents = spec.num_agents;
  const bool any_greedy = draw_explorers(agents, mode == ActMode::Explore ? epsilon : 0.0, rng, scratch.explore);
  const float* q_host = nullptr;  // [agents, A]
  if (any_greedy && native != nullptr) {
    q_host = native->act(online, view.observations.data());
  } else if (any_greedy) {
    torch::NoGradGuard no_grad;
    auto observations = torch::from_blob(const_cast<float*>(view.observations.data()), {agents, 1, spec.obs_dim});
    scratch.q_values =
        nn::agent_network_forward(online, observations.to(device), share_parameters).to(torch::kCPU).contiguous();
    q_host = scratch.q_values.data_ptr<float>();
  }
  choose_epsilon_greedy(spec, view, scratch.explore, q_host, mode, steps_done, rng, actions, scratch.legal);
}

}  // namespace marl::algorithms
