#pragma once
// The parameters of the value-decomposition learners ([algo] name = "vdn" or "qmix"),
// torch-free. The per-agent Q-networks, replay, target networks and exploration are declared
// as dqn declares them (algorithms/dqn/q_learning_params.h); what is new is how the agents'
// values become the team's (the mixer) and how their rewards become the team reward.

#include <string>
#include <vector>

#include "algorithms/dqn/dqn_config.h"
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
struct ValueDecompositionConfig {
  MixerKind mixer = MixerKind::Vdn;  // the algorithm's name, not a key
  TeamReward team_reward = TeamReward::Sum;
  int mixing_embed = 32;     // QMIX: width of the mixing layer
  int hypernet_hidden = 64;  // QMIX: hidden width of the weight hypernetworks (0: one linear layer)

  // As DqnConfig (the same names, the same defaults: the paper's Q-network and Table V).
  TargetRuleKind target = TargetRuleKind::Double;
  ReplayKind replay = ReplayKind::Prioritized;
  std::vector<int> hidden{1024, 1024, 1024, 1024};
  nn::Activation activation = nn::Activation::kRelu;
  bool share_parameters = false;
  double learning_rate = 1e-4;
  double gamma = 0.99;
  int batch_size = 256;
  int warmup_transitions = 1000;
  int capacity = 50000;
  int train_every = 1;
  int updates_per_step = 1;
  LossKind loss = LossKind::Mse;
  double huber_delta = 1.0;
  double grad_clip_norm = 10.0;  // over every parameter (agents and mixer) together
  bool soft_target_update = true;
  double tau = 0.01;
  int hard_update_every = 1000;
  Schedule epsilon{.kind = Schedule::Kind::LinearRate, .start = 0.7, .end = 0.01, .duration = 1000, .rate = 0.00035};
  ScheduleUnit epsilon_unit = ScheduleUnit::Episode;
  // One priority per joint transition, from the team TD error.
  PrioritizedConfig per{.alpha = 0.6, .epsilon = 1e-6, .mode = PriorityMode::kSharedMax};
  double beta_start = 0.4;
  double beta_end = 1.0;
  std::string device = "cpu";
  NetworkBackend backend = NetworkBackend::Torch;  // vdn only: network.backend

  static ValueDecompositionConfig from_params(const config::Params& params, MixerKind mixer);
};

const config::BoundSchema<ValueDecompositionConfig>& vdn_parameters();
const config::BoundSchema<ValueDecompositionConfig>& qmix_parameters();
const config::Schema& vdn_schema();
const config::Schema& qmix_schema();

}  // namespace marl::algorithms
