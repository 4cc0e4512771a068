#pragma once
// The Q-learning kit's parameters: what every replay-based Q-learner (dqn;
// vdn and qmix in algorithms/value_decomposition/) declares the same way: bootstrap target,
// replay, network, optimiser, TD loss, target-network updates, epsilon-greedy exploration and the
// device. Torch-free, so that reports and tests can size the networks without including torch.
//
// A learner's config derives from QLearningConfig (its members, their defaults) and its schema
// calls bind_q_learning_params(); from_params calls check_q_learning_params(). The defaults suit
// a small scenario (two hidden layers of 64, minibatch 32); the paper's sizes (Table V,
// Section V-A: 4 x 1024, minibatch 256) are the uavbs presets' (configs/uavbs/dqn_base.toml).

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/error.h"
#include "framework/core/schedule.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/network_kind.h"
#include "framework/replay/samplers.h"

namespace marl::algorithms {

enum class TargetRuleKind { Dqn, Double };      // eq. (34) / eq. (35)
enum class ReplayKind { Uniform, Prioritized };
enum class LossKind { Mse, Huber };
enum class ScheduleUnit { Episode, Step };
// Who computes the networks: libtorch (any device), or framework/nn/native_mlp.h's BLAS calls on
// the CPU (the same parameters, no per-operation dispatch; faster for small networks).
enum class NetworkBackend { Torch, Native };

// Each member's initial value is its parameter's default (bind_q_learning_params binds them).
struct QLearningConfig {
  TargetRuleKind target = TargetRuleKind::Double;
  ReplayKind replay = ReplayKind::Prioritized;
  std::vector<int> hidden{64, 64};
  nn::Activation activation = nn::Activation::kRelu;
  bool share_parameters = false;  // one network for all agents, with a one-hot agent id input
  nn::EntityNetworkSettings entity_network;  // network.kind and network.entity.*
  double learning_rate = 1e-4;
  double gamma = 0.99;
  int batch_size = 32;
  int warmup_transitions = 1000;
  int capacity = 50000;
  int train_every = 1;       // environment steps between update rounds
  int updates_per_step = 1;  // gradient steps per update round
  LossKind loss = LossKind::Mse;
  double huber_delta = 1.0;
  double grad_clip_norm = 10.0;  // 0 disables
  bool soft_target_update = true;
  double tau = 0.01;
  int hard_update_every = 1000;  // updates between hard copies when soft_target_update = false
  Schedule epsilon{.kind = Schedule::Kind::LinearRate, .start = 0.7, .end = 0.01, .duration = 1000, .rate = 0.00035};
  ScheduleUnit epsilon_unit = ScheduleUnit::Episode;
  // replay.priority's default is per agent; a learner that does not declare the key (a joint TD
  // error) sets the mode it uses.
  PrioritizedConfig per{.alpha = 0.6, .epsilon = 1e-6, .mode = PriorityMode::kPerAgent};
  double beta_start = 0.4;  // annealed linearly to beta_end over the planned training episodes
  double beta_end = 1.0;
  std::string device = "cpu";
  NetworkBackend backend = NetworkBackend::Torch;  // declared by learners with a native backend
  nn::GemmLibrary native_gemm = nn::GemmLibrary::kAuto;  // the native backend's matrix products

  // The exploration rate after `episodes` episodes and `steps` steps (epsilon.unit says which
  // one the schedule counts).
  double exploration_rate(std::int64_t episodes, std::int64_t steps) const {
    return epsilon.value(static_cast<double>(epsilon_unit == ScheduleUnit::Episode ? episodes : steps));
  }
  // PER's importance-sampling exponent after `episodes` of `total_episodes` planned: annealed
  // linearly from beta_start to beta_end (beta_end when none are planned).
  double importance_exponent(std::int64_t episodes, std::int64_t total_episodes) const {
    const double progress =
        total_episodes > 0 ? std::min(1.0, static_cast<double>(episodes) / static_cast<double>(total_episodes)) : 1.0;
    return beta_start + (beta_end - beta_start) * progress;
  }
  // Update rounds due after `steps` environment steps with `stored` transitions in the replay.
  int updates_due(std::size_t stored, std::int64_t steps) const {
    if (stored < static_cast<std::size_t>(warmup_transitions)) return 0;
    return steps % train_every == 0 ? updates_per_step : 0;
  }
};

struct QLearningParamsOptions {
  // replay.priority: whether PER may keep one priority per agent. Learners whose TD error is
  // joint (a mixing network's) have one priority per transition and do not declare the key.
  bool priority_modes = true;
  std::string batch_help = "minibatch per agent (Table V: 256, the uavbs presets')";
  std::string clip_help = "clip each agent's gradient to this L2 norm (0: no clipping)";
  std::string share_help = "one network for all agents with a one-hot agent id input (default: one network per agent, theta_m)";
};

template <typename Config>
void bind_q_learning_params(config::BoundSchema<Config>& s, const QLearningParamsOptions& options = {}) {
  using C = Config;
  s.bind_choice("target", &C::target, {{"dqn", TargetRuleKind::Dqn}, {"double", TargetRuleKind::Double}},
                "bootstrap target: \"dqn\" (eq. 34, max of the target network) or \"double\" (eq. 35, online argmax "
                "evaluated by the target network)");
  s.bind_choice("replay.kind", &C::replay, {{"uniform", ReplayKind::Uniform}, {"prioritized", ReplayKind::Prioritized}},
                "replay sampling: uniform, or proportional prioritized (PER)");
  s.bind("replay.capacity", &C::capacity, "transitions kept (Table V: 50,000)").at_least(1);
  s.bind("replay.warmup", &C::warmup_transitions, "transitions stored before the first update (Table V: 1,000)")
      .at_least(1);
  if (options.priority_modes)
    s.bind_choice("replay.priority", [](C& c) -> auto& { return c.per.mode; },
                  {{"per_agent", PriorityMode::kPerAgent}, {"max", PriorityMode::kSharedMax},
                   {"mean", PriorityMode::kSharedMean}},
                  "PER priorities: one per agent (\"per_agent\"), or one per transition from the agents' TD errors "
                  "(\"max\", \"mean\")");
  s.bind("replay.alpha", [](C& c) -> auto& { return c.per.alpha; }, "PER priority exponent (Table V: 0.6)").range(0, 10);
  s.bind("replay.beta_start", &C::beta_start, "PER importance-sampling exponent at the start (Table V: 0.4)").range(0, 1);
  s.bind("replay.beta_end", &C::beta_end, "PER beta at the end of training (annealed linearly over episodes)").range(0, 1);
  s.bind("replay.priority_epsilon", [](C& c) -> auto& { return c.per.epsilon; },
         "added to |TD error| so that no priority is zero")
      .above(0);
  s.bind("network.hidden", &C::hidden, "hidden layer widths (Section V-A: 4 x 1024, the uavbs presets')").at_least(1);
  s.bind_choice("network.activation", &C::activation, nn::activation_choices(), "hidden activation");
  s.bind("network.share_parameters", &C::share_parameters, options.share_help);
  nn::bind_network_kind_params(s, &C::entity_network);
  s.bind("learning_rate", &C::learning_rate, "Adam learning rate (Table V: 0.0001)").above(0).at_most(1);
  s.bind("gamma", &C::gamma, "discount factor (Table V: 0.99)").range(0, 1);
  s.bind("batch_size", &C::batch_size, options.batch_help).range(1, 1 << 20);
  s.bind("train_every", &C::train_every, "environment steps between update rounds").at_least(1);
  s.bind("updates_per_step", &C::updates_per_step, "gradient steps per update round").range(1, 1000);
  s.bind_choice("loss", &C::loss, {{"mse", LossKind::Mse}, {"huber", LossKind::Huber}},
                "TD loss, weighted by the importance weights (the paper's is squared error)");
  s.bind("huber_delta", &C::huber_delta, "Huber loss threshold").above(0);
  s.bind("grad_clip_norm", &C::grad_clip_norm, options.clip_help).at_least(0);
  s.bind_choice("target_update", &C::soft_target_update, {{"soft", true}, {"hard", false}},
                "target network update: soft (tau every update) or hard copies");
  s.bind("tau", &C::tau, "soft update factor (Section V-A: 0.01)").above(0).at_most(1);
  s.bind("hard_update_every", &C::hard_update_every, "updates between hard target copies").at_least(1);
  s.bind_choice("epsilon.schedule", [](C& c) -> auto& { return c.epsilon.kind; },
                {{"linear_rate", Schedule::Kind::LinearRate}, {"exponential", Schedule::Kind::Exponential},
                 {"linear", Schedule::Kind::Linear}},
                "epsilon decay: linear_rate (start - decay * t), exponential (start * decay^t), linear (start to "
                "end over duration)");
  s.bind_choice("epsilon.unit", &C::epsilon_unit, {{"episode", ScheduleUnit::Episode}, {"step", ScheduleUnit::Step}},
                "what t counts in the epsilon schedule (spec ambiguity 8: episodes)");
  s.bind("epsilon.start", [](C& c) -> auto& { return c.epsilon.start; }, "initial exploration rate (Section V-A: 0.7)")
      .range(0, 1);
  s.bind("epsilon.end", [](C& c) -> auto& { return c.epsilon.end; }, "final exploration rate").range(0, 1);
  s.bind("epsilon.decay", [](C& c) -> auto& { return c.epsilon.rate; },
         "decrement (linear_rate) or factor (exponential) per unit")
      .at_least(0);
  s.bind("epsilon.duration", [](C& c) -> auto& { return c.epsilon.duration; }, "units from start to end (linear)")
      .above(0);
  s.bind("device", &C::device, "where tensors live: cpu, cuda (needs a CUDA build of libtorch), auto")
      .one_of({"cpu", "cuda", "auto"});
}

// network.backend, for the learners with a native backend (dqn, vdn: native_q_networks.h).
template <typename Config>
void bind_network_backend(config::BoundSchema<Config>& s) {
  s.bind_choice("network.backend", &Config::backend,
                {{"torch", NetworkBackend::Torch}, {"native", NetworkBackend::Native}},
                "who computes acting and updates: \"torch\" (libtorch, any device) or \"native\" (direct BLAS calls "
                "with a hand-written backward pass, CPU only; the same network, parameters and checkpoints)");
  s.bind_choice("network.native_gemm", &Config::native_gemm,
                {{"auto", nn::GemmLibrary::kAuto}, {"blas", nn::GemmLibrary::kBlas}, {"libxsmm", nn::GemmLibrary::kLibxsmm}},
                "who computes the native backend's matrix products: \"libxsmm\" (kernels generated for each shape; "
                "a build with libxsmm-dev), \"blas\" (OpenBLAS's sgemm) or \"auto\" (libxsmm where built)");
}

// Its cross-key check: the native backend computes on the CPU.
template <typename Config>
void check_network_backend(const Config& c, const config::Params& p) {
  if (c.backend == NetworkBackend::Native && c.device != "cpu")
    p.fail("network.backend", "\"native\" computes on the CPU; it needs device = \"cpu\" (got \"" + c.device + "\")");
  if (c.backend == NetworkBackend::Native && c.entity_network.kind != nn::NetworkKind::kMlp)
    p.fail("network.backend", "\"native\" computes MLPs; network.kind = \"entity\" needs network.backend = \"torch\"");
  if (c.native_gemm != nn::GemmLibrary::kAuto && c.backend != NetworkBackend::Native)
    p.fail("network.native_gemm", "chooses the native backend's matrix products; it needs network.backend = \"native\"");
  // What this build has is native_mlp.h's one check; its refusal is reported at the key.
  try {
    nn::resolve_gemm_library(c.native_gemm);
  } catch (const Error& error) {
    p.fail("network.native_gemm", error.what());
  }
}

// The replay sampler of `config` for `agents` agents: PER with its capacity and priorities, or
// uniform.
template <typename Sampler>
Sampler make_replay_sampler(const QLearningConfig& config, int agents) {
  if constexpr (Sampler::kPrioritized) return Sampler(static_cast<std::size_t>(config.capacity), agents, config.per);
  else return Sampler();
}

// The cross-key checks of those parameters: marl::Error naming the key.
template <typename Config>
void check_q_learning_params(const Config& c, const config::Params& p) {
  if (c.epsilon.kind == Schedule::Kind::Exponential && c.epsilon.rate > 1.0)
    p.fail("epsilon.decay", "an exponential decay factor must be in [0, 1]");
  if (c.warmup_transitions > c.capacity) p.fail("replay.warmup", "must not exceed replay.capacity");
}

}  // namespace marl::algorithms
