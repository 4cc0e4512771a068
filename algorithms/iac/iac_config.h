#pragma once
// The parameters of the independent actor-critic learner ([algo] name = "iac", the paper's
// MAIAC), torch-free: the actor-critic kit's networks (algorithms/actor_critic/) and the
// on-policy update's. The paper's sizes (Section V-A) are configs/uavbs/maiac.toml's.

#include <string>
#include <vector>

#include "algorithms/actor_critic/actor_critic_params.h"
#include "framework/config/bound_schema.h"
#include "framework/config/params.h"

namespace marl::algorithms {

enum class ReturnKind { Episode, NStep };

// Each member's initial value is its parameter's default (iac_parameters() binds them).
struct IacConfig : ActorCriticNetworkConfig {
  ReturnKind returns = ReturnKind::Episode;  // Monte-Carlo (bootstrapped at a cut) or n-step
  int n_steps = 5;
  int update_every = 0;  // 0: update once per episode (in end_episode); else every this many steps
  double entropy_coef = 0.01;
  double value_coef = 0.5;
  bool normalize_advantage = false;
  double grad_clip_norm = 10.0;  // per agent's actor and critic; 0 disables
  std::string device = "cpu";

  static IacConfig from_params(const config::Params& params);
};

const config::BoundSchema<IacConfig>& iac_parameters();
const config::Schema& iac_schema();

}  // namespace marl::algorithms
