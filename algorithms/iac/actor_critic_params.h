#pragma once
// The parameters both actor-critic learners (iac, maddpg) declare the same way: network sizes
// and learning rates of Section V-A and the discount. Torch-free, like the configs.

#include "framework/config/bound_schema.h"
#include "framework/nn/mlp_shape.h"

namespace marl::algorithms {

// actor.hidden, critic.hidden, network.activation, actor.learning_rate, critic.learning_rate,
// gamma, bound to the members of the same names that IacConfig and MaddpgConfig both have.
template <typename Config>
void bind_actor_critic_network_params(config::BoundSchema<Config>& s) {
  s.bind("actor.hidden", &Config::actor_hidden, "actor hidden widths (Section V-A: shaped like the Q-network, 4 x 1024)")
      .at_least(1);
  s.bind("critic.hidden", &Config::critic_hidden,
         "critic hidden widths (Section V-A: 512-unit layers, four layers in all = input, 2 x 512, output)")
      .at_least(1);
  s.bind_choice("network.activation", &Config::activation, nn::activation_choices(), "hidden activation");
  s.bind("actor.learning_rate", &Config::actor_learning_rate, "actor Adam learning rate (Section V-A: 1e-4)")
      .above(0)
      .at_most(1);
  s.bind("critic.learning_rate", &Config::critic_learning_rate, "critic Adam learning rate (Section V-A: 1e-3)")
      .above(0)
      .at_most(1);
  s.bind("gamma", &Config::gamma, "discount factor").range(0, 1);
}

}  // namespace marl::algorithms
