#pragma once
// Value decomposition, templated on the replay sampler:
//   vdn:  Q_tot(s, a) = sum_m Q_m(o_m, a_m)                          (Sunehag et al., 2018)
//   qmix: Q_tot(s, a) = f(Q_1, ..., Q_M; s), monotonic in every Q_m  (Rashid et al., 2018)
// trained end to end on the team reward r (the sum or mean of the agents' rewards) with one TD
// loss on joint transitions:
//   y = r + gamma * (1 - terminated) * Q_tot^target(s', a'),   loss = mean_i w_i * l(y_i - Q_tot(s_i, a_i)),
// where a'_m is each agent's legal argmax of its target network (target = "dqn") or of its
// online network, evaluated by the target network (target = "double"), and l is the squared
// error or Huber. Because the mixing is monotonic (a sum, or non-negative weights), the greedy
// joint action is each agent's own masked argmax, so agents act on their own Q_m alone
// (decentralised execution, epsilon-greedy as dqn). Prioritized replay keeps one priority per
// joint transition, |y - Q_tot|. QMIX's mixer reads the global state (EnvSpec::state_dim); a
// scenario without one gives it the agents' observations side by side.
//
// The agents are feed-forward (no recurrent state), like dqn's: the scenarios here give each
// agent the observation it acts on, and a replay of transitions, not of whole episodes,
// keeps prioritized replay and the checkpoints those of dqn.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <memory>
#include <optional>

#include "algorithms/q_learning/agent_q_networks.h"
#include "algorithms/q_learning/native_q_networks.h"
#include "algorithms/value_decomposition/mixers.h"
#include "algorithms/value_decomposition/value_decomposition_config.h"
#include "framework/core/learner.h"
#include "framework/nn/torch_modules.h"
#include "framework/replay/replay_buffer.h"

namespace marl::algorithms {

template <typename Sampler>
class ValueDecompositionLearner final : public Learner {
 public:
  ValueDecompositionLearner(const EnvSpec& spec, ValueDecompositionConfig config, const LearnerContext& context);

  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override;
  void observe(const TransitionView& transition) override;
  int updates_due() override;
  Stats update() override;
  Stats end_episode() override;
  Stats diagnostics() const override;
  void save(BinaryWriter& out) const override;
  void load(BinaryReader& in) override;
  // The agents' online Q-networks (the mixer is training-only).
  InferenceCost inference_cost() const override;
  // The network greedy acting runs (marl export).
  // The agents' online networks in a learner for `spec` (network.kind = "entity": any N_max);
  // QMIX's mixer reads the global state, whose size follows N_max, so only VDN has one.
  std::unique_ptr<Learner> acting_copy(const EnvSpec& spec) const override;
  std::optional<ExportedNetwork> export_acting_network() const override {
    return nn::export_agent_network(online_, "q_network", config_.share_parameters);
  }

  // Per-agent Q-values [M, B, A] of observations [M, B, obs_dim].
  torch::Tensor agent_q_values(const torch::Tensor& observations, bool target = false);
  // Q_tot [B] of per-agent values [B, M] in mixer inputs [B, mixer_input_dim()].
  torch::Tensor mix(const torch::Tensor& agent_values, const torch::Tensor& mixer_inputs, bool target = false);
  // The state the mixer reads: EnvSpec::state_dim, or the agents' observations side by side.
  int mixer_input_dim() const;
  double epsilon() const;
  double beta() const;
  const ReplayBuffer<Sampler>& buffer() const { return buffer_; }
  // The slots and importance weights of the latest update's minibatch.
  const SampledIndices& last_sample() const { return indices_; }
  nn::AgentNetwork& online() { return online_; }
  nn::AgentNetwork& target() { return target_; }
  QmixMixer& mixer() { return mixer_; }  // empty for VDN
  QmixMixer& target_mixer() { return target_mixer_; }  // empty for VDN

 private:
  // The mixer inputs [B, mixer_input_dim()] of a gathered batch (its state or its observations).
  torch::Tensor mixer_inputs(const std::vector<float>& state, const torch::Tensor& observations) const;
  double gradient_norm() const;  // L2 over every trained parameter
  // network.backend = "native" (VDN): the same update through NativeQNetworks
  // (the Q-learning kit's native_q_networks.h) on the parameters of online_ and target_.
  Stats native_update();
  [[noreturn]] void report_update_fault(const torch::Tensor& q_taken, const torch::Tensor& q_total,
                                        const torch::Tensor& targets, double loss_value, double grad_norm) const;

  EnvSpec spec_;
  ValueDecompositionConfig config_;
  LearnerContext context_;
  torch::Device device_;
  int members_;
  nn::AgentNetwork online_, target_;
  QmixMixer mixer_{nullptr}, target_mixer_{nullptr};  // null for VDN
  std::vector<torch::Tensor> parameters_;             // the agents' and the mixer's, as the optimiser steps them
  std::unique_ptr<torch::optim::Adam> optimizer_;
  ReplayBuffer<Sampler> buffer_;
  Rng sample_rng_;
  std::int64_t steps_ = 0, episodes_ = 0, updates_ = 0;
  SampledIndices indices_;
  ReplayBatch batch_;
  EpsilonGreedyScratch acting_;
  // The native backend and its update's buffers (allocated once, reused by every update).
  std::optional<NativeQNetworks> native_;
  std::vector<float> q_taken_, q_total_, targets_, td_, clip_scales_;
};

std::unique_ptr<Learner> make_value_decomposition_learner(const EnvSpec& spec, const ValueDecompositionConfig& config,
                                                          const LearnerContext& context);

}  // namespace marl::algorithms
