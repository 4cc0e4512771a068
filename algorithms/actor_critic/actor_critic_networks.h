#pragma once
// The actor-critic kit's networks: one masked-softmax actor and one critic per agent (or one of
// each shared by the agents), each with its own Adam optimiser, and optionally their target
// copies (maddpg). The critic is a BatchedMlp; the actor an AgentNetwork, the MLP or, with
// network.kind = "entity", the entity network over the scenario's entities. iac, ppo and maddpg build theirs here, so that the
// seeds, shapes and optimisers of every actor-critic learner are made one way.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <memory>
#include <vector>

#include "framework/core/env.h"
#include "framework/nn/agent_network.h"
#include "framework/nn/network_kind.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms::ac {

// What the networks are: `members` networks of each kind, the actor mapping actor_input_dim to
// one logit per action, the critic mapping critic_input_dim to one value.
struct ActorCriticShapes {
  int members = 1;
  int actor_input_dim = 0;
  int num_actions = 0;
  int critic_input_dim = 0;
  std::vector<int> actor_hidden, critic_hidden;
  nn::Activation activation = nn::Activation::kRelu;
  bool shared = false;  // one member for all agents, the one-hot agent id after the inputs
  nn::EntityNetworkSettings actor_network;  // network.kind of the actor
};

// The options of the actor (seeded derive_seed(learner_seed, 1)) and the critic
// (derive_seed(learner_seed, 3)).
struct ActorCriticOptions {
  nn::AgentNetworkOptions actor;
  nn::BatchedMlpOptions critic;
};
ActorCriticOptions actor_critic_options(const ActorCriticShapes& shapes, std::uint64_t learner_seed);

struct ActorCritic {
  nn::AgentNetwork actor;
  nn::BatchedMlp critic{nullptr};
  std::unique_ptr<torch::optim::Adam> actor_optimizer, critic_optimizer;
  // With targets: copies of actor and critic that no optimiser steps (requires_grad off).
  nn::AgentNetwork target_actor;
  nn::BatchedMlp target_critic{nullptr};
};

// The networks of `options` for the scenario `spec` on `device`, each optimiser plain Adam on
// its network's parameters.
ActorCritic make_actor_critic(const EnvSpec& spec, const ActorCriticOptions& options, double actor_learning_rate,
                              double critic_learning_rate, const torch::Device& device, bool with_targets);

// The trained actor's weights (and its target's, where both have one) into `copy`, whose actor
// was built for another number of entities (Learner::acting_copy: an entity actor's weights do
// not depend on it). The critics stay as `copy` built them.
void copy_trained_actor(const ActorCritic& trained, ActorCritic& copy);

// The networks' inputs and outputs; their widths, activation and learning rates are the config's.
struct ActorCriticDims {
  int members = 1;  // networks of each kind: one per agent, or one shared
  int actor_input_dim = 0;
  int num_actions = 0;
  int critic_input_dim = 0;
  bool shared = false;  // the one member reads the one-hot agent id (its width is in the input dims)
};

// A learner's networks from its config: any config with actor_hidden, critic_hidden, activation,
// actor_network, actor_learning_rate and critic_learning_rate (ActorCriticNetworkConfig's
// members; ppo's too).
template <typename Config>
ActorCritic make_actor_critic(const Config& config, const EnvSpec& spec, const ActorCriticDims& dims,
                              std::uint64_t learner_seed, const torch::Device& device, bool with_targets = false) {
  const ActorCriticShapes shapes{.members = dims.members,
                                 .actor_input_dim = dims.actor_input_dim,
                                 .num_actions = dims.num_actions,
                                 .critic_input_dim = dims.critic_input_dim,
                                 .actor_hidden = config.actor_hidden,
                                 .critic_hidden = config.critic_hidden,
                                 .activation = config.activation,
                                 .shared = dims.shared,
                                 .actor_network = config.actor_network};
  return make_actor_critic(spec, actor_critic_options(shapes, learner_seed), config.actor_learning_rate,
                           config.critic_learning_rate, device, with_targets);
}

}  // namespace marl::algorithms::ac
