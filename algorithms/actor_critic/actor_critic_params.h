#pragma once
// The actor-critic kit's parameters: what the actor-critic learners with one actor and one critic
// per agent (iac, maddpg) declare the same way: network sizes, learning rates and the discount.
// Torch-free, like the configs. A learner's config derives from ActorCriticNetworkConfig (its
// members, their defaults) and its schema calls bind_actor_critic_network_params(). The defaults
// suit a small scenario; the paper's sizes (Section V-A: actors 4 x 1024, critics 2 x 512) are
// the uavbs presets' (configs/uavbs/maiac.toml, maddpg.toml).

#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/network_kind.h"

namespace marl::algorithms {

// Each member's initial value is its parameter's default.
struct ActorCriticNetworkConfig {
  std::vector<int> actor_hidden{64, 64};
  std::vector<int> critic_hidden{64, 64};
  nn::Activation activation = nn::Activation::kRelu;
  nn::EntityNetworkSettings actor_network;  // network.kind and network.entity.* (the actor's; critics stay MLPs)
  double actor_learning_rate = 1e-4;   // Section V-A
  double critic_learning_rate = 1e-3;  // Section V-A
  double gamma = 0.99;
};

// actor.hidden, critic.hidden, network.activation, network.kind (the actor's network; critics
// of the global state stay MLPs), actor.learning_rate, critic.learning_rate, gamma, bound to
// ActorCriticNetworkConfig's members.
template <typename Config>
void bind_actor_critic_network_params(config::BoundSchema<Config>& s) {
  s.bind("actor.hidden", &Config::actor_hidden,
         "actor hidden widths (Section V-A: shaped like the Q-network, 4 x 1024, the uavbs presets')")
      .at_least(1);
  s.bind("critic.hidden", &Config::critic_hidden,
         "critic hidden widths (Section V-A: 512-unit layers, four layers in all = input, 2 x 512, output: the uavbs "
         "presets')")
      .at_least(1);
  s.bind_choice("network.activation", &Config::activation, nn::activation_choices(), "hidden activation");
  nn::bind_network_kind_params(s, &Config::actor_network);
  s.bind("actor.learning_rate", &Config::actor_learning_rate, "actor Adam learning rate (Section V-A: 1e-4)")
      .above(0)
      .at_most(1);
  s.bind("critic.learning_rate", &Config::critic_learning_rate, "critic Adam learning rate (Section V-A: 1e-3)")
      .above(0)
      .at_most(1);
  s.bind("gamma", &Config::gamma, "discount factor").range(0, 1);
}

}  // namespace marl::algorithms
