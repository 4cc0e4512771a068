#pragma once
// The parameters of the value-based learners ([algo] name = "dqn"), torch-free so that reports
// and tests can size the networks without including torch. Defaults are the paper's
// (Table V and Section V-A; the update cadence and epsilon unit as the spec's ambiguity 8).

#include <string>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/schedule.h"
#include "framework/nn/mlp_shape.h"
#include "framework/replay/samplers.h"

namespace marl::algorithms {

enum class TargetRuleKind { Dqn, Double };      // eq. (34) / eq. (35)
enum class ReplayKind { Uniform, Prioritized };
enum class LossKind { Mse, Huber };
enum class ScheduleUnit { Episode, Step };
// Who computes the networks: libtorch (any device), or framework/nn/native_mlp.h's BLAS calls on
// the CPU (the same parameters, no per-operation dispatch; faster for small networks).
enum class NetworkBackend { Torch, Native };

// Each member's initial value is its parameter's default (dqn_parameters() binds them).
struct DqnConfig {
  TargetRuleKind target = TargetRuleKind::Double;
  ReplayKind replay = ReplayKind::Prioritized;
  std::vector<int> hidden{1024, 1024, 1024, 1024};
  nn::Activation activation = nn::Activation::kRelu;
  bool share_parameters = false;  // one network for all agents, with a one-hot agent id input
  double learning_rate = 1e-4;
  double gamma = 0.99;
  int batch_size = 256;
  int warmup_transitions = 1000;
  int capacity = 50000;
  int train_every = 1;       // environment steps between update rounds
  int updates_per_step = 1;  // gradient steps per update round
  LossKind loss = LossKind::Mse;
  double huber_delta = 1.0;
  double grad_clip_norm = 10.0;  // per agent's network; 0 disables
  bool soft_target_update = true;
  double tau = 0.01;
  int hard_update_every = 1000;  // updates between hard copies when soft_target_update = false
  Schedule epsilon{.kind = Schedule::Kind::LinearRate, .start = 0.7, .end = 0.01, .duration = 1000, .rate = 0.00035};
  ScheduleUnit epsilon_unit = ScheduleUnit::Episode;
  PrioritizedConfig per{.alpha = 0.6, .epsilon = 1e-6, .mode = PriorityMode::kPerAgent};
  double beta_start = 0.4;  // annealed linearly to beta_end over the planned training episodes
  double beta_end = 1.0;
  std::string device = "cpu";
  NetworkBackend backend = NetworkBackend::Torch;

  static DqnConfig from_params(const config::Params& params);
};

// Every [algo] parameter of dqn, bound to the DqnConfig member it fills.
const config::BoundSchema<DqnConfig>& dqn_parameters();
const config::Schema& dqn_schema();

}  // namespace marl::algorithms
