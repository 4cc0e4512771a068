#pragma once
// The parameters of the PPO learners ([algo] name = "ippo" or "mappo"), torch-free. Defaults
// follow the MAPPO paper's recommendations (Yu et al., 2022, Section 5 and Appendix): 64-unit
// networks, GAE with lambda 0.95, a clip of 0.2 for both the ratio and the value, a normalised
// value target, a Huber value loss (delta 10), advantage normalisation over the batch, a few
// epochs over the rollout, and several environment copies collected per update.

#include <string>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/network_kind.h"

namespace marl::algorithms {

// IPPO (de Witt et al., 2020): each agent's critic values its own observation. MAPPO (Yu et
// al., 2022): the critic values the global state (EnvSpec::state_dim; the observations side by
// side without one), centralised training with decentralised actors.
enum class CriticInput { Observation, State };
enum class ValueLoss { Mse, Huber };

// Each member's initial value is its parameter's default (ippo_parameters() and
// mappo_parameters() bind them).
struct PpoConfig {
  CriticInput critic_input = CriticInput::Observation;  // the algorithm's name, not a key
  std::vector<int> actor_hidden{64, 64};
  std::vector<int> critic_hidden{64, 64};
  nn::Activation activation = nn::Activation::kRelu;
  bool share_parameters = false;  // one actor and one critic for all agents, with a one-hot agent id
  nn::EntityNetworkSettings actor_network;  // network.kind and network.entity.* (the actor's; the critic stays an MLP)
  double actor_learning_rate = 5e-4;
  double critic_learning_rate = 5e-4;
  double gamma = 0.99;
  double gae_lambda = 0.95;
  int num_envs = 8;  // environment copies stepped in lockstep; one update per round of their episodes
  int epochs = 5;
  int minibatches = 1;
  double clip = 0.2;
  double value_clip = 0.2;  // 0: no value clipping
  bool value_normalization = true;
  ValueLoss value_loss = ValueLoss::Huber;
  double huber_delta = 10.0;
  double entropy_coef = 0.01;
  bool normalize_advantage = true;
  double grad_clip_norm = 10.0;  // per agent's actor and critic (the shared network's, when shared); 0 disables
  std::string device = "cpu";

  static PpoConfig from_params(const config::Params& params, CriticInput critic_input);
};

const config::BoundSchema<PpoConfig>& ppo_parameters();
const config::Schema& ippo_schema();
const config::Schema& mappo_schema();

}  // namespace marl::algorithms
