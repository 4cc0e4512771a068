#pragma once
// The parameters of the multi-agent Q-learner ([algo] name = "dqn"), torch-free: the Q-learning
// kit's (algorithms/q_learning/q_learning_params.h) and network.backend. The paper's sizes
// (Table V, Section V-A) are the uavbs presets' (configs/uavbs/dqn_base.toml).

#include "algorithms/q_learning/q_learning_params.h"
#include "framework/config/bound_schema.h"
#include "framework/config/params.h"

namespace marl::algorithms {

// Each member's initial value is its parameter's default (dqn_parameters() binds them).
struct DqnConfig : QLearningConfig {
  static DqnConfig from_params(const config::Params& params);
};

// Every [algo] parameter of dqn, bound to the DqnConfig member it fills.
const config::BoundSchema<DqnConfig>& dqn_parameters();
const config::Schema& dqn_schema();

}  // namespace marl::algorithms
