#pragma once
// The parameters of MADDPG ([algo] name = "maddpg"; Lowe et al. 2017, for discrete masked
// actions with the straight-through Gumbel-Softmax), torch-free: the actor-critic kit's networks
// (algorithms/actor_critic/) and the replay and target networks'. The paper's sizes (Section
// V-A, Table V's minibatch of 256) are configs/uavbs/maddpg.toml's.

#include <string>
#include <vector>

#include "algorithms/actor_critic/actor_critic_params.h"
#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/schedule.h"

namespace marl::algorithms {

// Each member's initial value is its parameter's default (maddpg_parameters() binds them).
struct MaddpgConfig : ActorCriticNetworkConfig {
  double tau = 0.01;
  double temperature = 1.0;        // Gumbel-Softmax temperature of the relaxed actions
  double logit_regularization = 1e-3;  // weight of mean(logits^2) in the actor loss (MADDPG's code)
  int batch_size = 64;
  int capacity = 50000;
  int warmup_transitions = 1000;
  int train_every = 1;
  int updates_per_step = 1;
  double grad_clip_norm = 0.5;  // per agent's actor and critic (MADDPG's code: 0.5); 0 disables
  bool target_sample = true;    // target actions: Gumbel samples (true, as MADDPG) or the masked argmax
  // Optional extra uniform exploration over legal actions, linear over episodes (default off).
  Schedule epsilon{.kind = Schedule::Kind::Linear, .start = 0.0, .end = 0.0, .duration = 1000};
  std::string device = "cpu";

  static MaddpgConfig from_params(const config::Params& params);
};

const config::BoundSchema<MaddpgConfig>& maddpg_parameters();
const config::Schema& maddpg_schema();

}  // namespace marl::algorithms
