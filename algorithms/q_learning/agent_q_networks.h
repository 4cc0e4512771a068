#pragma once
// The Q-learning kit's per-agent Q-networks (dqn, vdn, qmix): how they are shaped and seeded, and
// epsilon-greedy acting on them through either backend (libtorch, or NativeQNetworks).
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <string>
#include <span>
#include <vector>

#include "algorithms/q_learning/epsilon_greedy.h"
#include "algorithms/q_learning/native_q_networks.h"
#include "algorithms/q_learning/q_learning_params.h"
#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"
#include "framework/nn/agent_network.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// One member per agent, or one shared member whose input carries the one-hot agent id; seeded
// from the learner's seed.
// network.kind chooses the MLP over the observation or the entity network (network_kind.h).
inline nn::AgentNetworkOptions agent_q_network_options(const EnvSpec& spec, const QLearningConfig& config,
                                                       std::uint64_t learner_seed) {
  nn::AgentNetworkOptions options;
  options.mlp.members = config.share_parameters ? 1 : spec.num_agents;
  options.mlp.shape.input_dim = spec.obs_dim + (config.share_parameters ? spec.num_agents : 0);
  options.mlp.shape.hidden = config.hidden;
  options.mlp.shape.output_dim = spec.num_actions;
  options.mlp.activation = config.activation;
  options.mlp.seed = derive_seed(learner_seed, 1);
  options.shared = config.share_parameters;
  options.entity = config.entity_network;
  return options;
}

// A learner's config for an acting copy (Learner::acting_copy): a one-slot replay, which acting
// never reads, instead of the trained run's capacity.
template <typename Config>
Config acting_only(Config config) {
  config.capacity = 1;
  config.warmup_transitions = 1;
  return config;
}

// The trained online network's weights into an acting copy's online and target networks (the
// entity network's weights do not depend on the number of entity slots).
inline void copy_acting_state(const nn::AgentNetwork& trained, nn::AgentNetwork& online, nn::AgentNetwork& target) {
  nn::load_module_bytes(*online, nn::save_module_bytes(*trained));
  nn::hard_copy(*target, *online);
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
                               nn::AgentNetwork& online, NativeQNetworks* native, const torch::Device& device, std::int64_t steps_done, Rng& rng, std::span<int> actions,
                               EpsilonGreedyScratch& scratch) {
  const int agents = spec.num_agents;
  const bool any_greedy = draw_explorers(agents, mode == ActMode::Explore ? epsilon : 0.0, rng, scratch.explore);
  const float* q_host = nullptr;  // [agents, A]
  if (any_greedy && native != nullptr) {
    q_host = native->act(online.require_mlp("network.backend = \"native\""), view.observations.data());
  } else if (any_greedy) {
    torch::NoGradGuard no_grad;
    auto observations = torch::from_blob(const_cast<float*>(view.observations.data()), {agents, 1, spec.obs_dim});
    scratch.q_values = online.forward(observations.to(device)).to(torch::kCPU).contiguous();
    q_host = scratch.q_values.data_ptr<float>();
  }
  choose_epsilon_greedy(spec, view, scratch.explore, q_host, mode, steps_done, rng, actions, scratch.legal);
}

}  // namespace marl::algorithms
