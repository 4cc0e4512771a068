#pragma once
// The parameters both actor-critic learners (iac, maddpg) declare the same way: network sizes
// and learning rates of Section V-A and the discount. Torch-free, like the configs.

#include <cstdint>
#include <vector>

#include "framework/config/params.h"

namespace marl::algorithms {

// actor.hidden, critic.hidden, network.activation, actor.learning_rate, critic.learning_rate, gamma.
inline std::vector<config::ParamSpec> actor_critic_network_params() {
  using namespace config;
  return {
      param_int_list("actor.hidden", {1024, 1024, 1024, 1024},
                     "actor hidden widths (Section V-A: shaped like the Q-network, 4 x 1024)")
          .at_least(1),
      param_int_list("critic.hidden", {512, 512},
                     "critic hidden widths (Section V-A: 512-unit layers, four layers in all = input, 2 x 512, output)")
          .at_least(1),
      param_string("network.activation", "relu", "hidden activation").one_of({"relu", "tanh", "elu", "leaky_relu"}),
      param_real("actor.learning_rate", 1e-4, "actor Adam learning rate (Section V-A: 1e-4)").above(0).at_most(1),
      param_real("critic.learning_rate", 1e-3, "critic Adam learning rate (Section V-A: 1e-3)").above(0).at_most(1),
      param_real("gamma", 0.99, "discount factor").range(0, 1),
  };
}

// A declared int list as layer widths.
inline std::vector<int> layer_widths(const std::vector<std::int64_t>& values) { return {values.begin(), values.end()}; }

}  // namespace marl::algorithms
