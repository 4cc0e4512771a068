#pragma once
// The parameters of the independent actor-critic learner ([algo] name = "iac", the paper's
// MAIAC), torch-free. Sizes follow the paper's Section V-A: actors shaped like the DQN
// Q-network (4 x 1024 hidden) with learning rate 1e-4, critics with 512-unit hidden layers and
// learning rate 1e-3. "Four layers in all" for the critic is read as input, two hidden layers
// of 512 and the output layer: critic.hidden = [512, 512].

#include <string>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/nn/mlp_shape.h"

namespace marl::algorithms {

enum class ReturnKind { Episode, NStep };

// Each member's initial value is its parameter's default (iac_parameters() binds them).
struct IacConfig {
  std::vector<int> actor_hidden{1024, 1024, 1024, 1024};
  std::vector<int> critic_hidden{512, 512};
  nn::Activation activation = nn::Activation::kRelu;
  double actor_learning_rate = 1e-4;
  double critic_learning_rate = 1e-3;
  double gamma = 0.99;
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
