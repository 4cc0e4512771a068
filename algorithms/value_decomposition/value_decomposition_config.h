#pragma once
// The parameters of the value-decomposition learners ([algo] name = "vdn" or "qmix"),
// torch-free. The per-agent Q-networks, replay, target networks and exploration are the
// Q-learning kit's (algorithms/q_learning/q_learning_params.h), as dqn's; what is new is how the agents'
// values become the team's (the mixer) and how their rewards become the team reward.

#include "algorithms/q_learning/q_learning_params.h"
#include "framework/config/bound_schema.h"
#include "framework/config/params.h"

namespace marl::algorithms {

// VDN (Sunehag et al., 2018): Q_tot = sum_m Q_m. QMIX (Rashid et al., 2018): Q_tot is a
// monotonic function of the Q_m, its weights made non-negative by hypernetworks of the state.
enum class MixerKind { Vdn, Qmix };
// The team reward r = sum_m r_m, or their mean.
enum class TeamReward { Sum, Mean };

// Each member's initial value is its parameter's default (vdn_parameters() and
// qmix_parameters() bind them).
struct ValueDecompositionConfig : QLearningConfig {
  MixerKind mixer = MixerKind::Vdn;  // the algorithm's name, not a key
  TeamReward team_reward = TeamReward::Sum;
  int mixing_embed = 32;     // QMIX: width of the mixing layer
  int hypernet_hidden = 64;  // QMIX: hidden width of the weight hypernetworks (0: one linear layer)

  // One priority per joint transition, from the team TD error (replay.priority is not a key).
  ValueDecompositionConfig() { per.mode = PriorityMode::kSharedMax; }

  static ValueDecompositionConfig from_params(const config::Params& params, MixerKind mixer);
};

const config::BoundSchema<ValueDecompositionConfig>& vdn_parameters();
const config::BoundSchema<ValueDecompositionConfig>& qmix_parameters();
const config::Schema& vdn_schema();
const config::Schema& qmix_schema();

}  // namespace marl::algorithms
