#pragma once
// The multi-agent Q-learner, templated on its bootstrap target rule and its replay sampler (the
// Q-learning kit's, algorithms/q_learning/):
//   DqnLearner<DqnTarget, UniformSampler>           MADQN (the paper's baseline)
//   DqnLearner<DoubleDqnTarget, PrioritizedSampler> the paper's method (with the dual action space)
// Each agent m has its own Q-network theta_m (or all share one with a one-hot agent id); the M
// networks are one BatchedMlp, so acting and updating cost one batched matmul per layer, or one
// entity network (network.kind = "entity", framework/nn/entity_network.h) made of such layers.
//
// A torch header: include it only from torch translation units (the learner and its tests).

#include <torch/torch.h>

#include <memory>
#include <optional>

#include "algorithms/dqn/dqn_config.h"
#include "algorithms/q_learning/agent_q_networks.h"
#include "algorithms/q_learning/bootstrap_targets.h"
#include "algorithms/q_learning/native_q_networks.h"
#include "framework/core/learner.h"
#include "framework/nn/torch_modules.h"
#include "framework/replay/replay_buffer.h"

namespace marl::algorithms {

template <typename TargetRule, typename Sampler>
class DqnLearner final : public Learner {
 public:
  DqnLearner(const EnvSpec& spec, DqnConfig config, const LearnerContext& context);

  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override;
  void observe(const TransitionView& transition) override;
  int updates_due() override;
  Stats update() override;
  Stats end_episode() override;
  Stats diagnostics() const override;
  void save(BinaryWriter& out) const override;
  void load(BinaryReader& in) override;
  // The online Q-networks (one forward per agent, batch 1); the target network never acts.
  InferenceCost inference_cost() const override;
  // The network greedy acting runs (marl export).
  std::optional<ExportedNetwork> export_acting_network() const override;
  // The online network's weights in a learner for `spec` (network.kind = "entity": any N_max).
  std::unique_ptr<Learner> acting_copy(const EnvSpec& spec) const override;

  // Q-values [M, B, A] of observations [M, B, obs_dim] under the online or the target network.
  torch::Tensor q_values(const torch::Tensor& observations, bool target = false);
  double epsilon() const;
  double beta() const;
  const ReplayBuffer<Sampler>& buffer() const { return buffer_; }
  // The slots and importance weights of the latest update's minibatch.
  const SampledIndices& last_sample() const { return indices_; }
  nn::AgentNetwork& online() { return online_; }
  nn::AgentNetwork& target() { return target_; }

 private:
  // network.backend = "native": the same update through NativeQNetworks (native_q_networks.h)
  // on the parameters of online_ and target_.
  Stats native_update();
  // PER: the minibatch's new priorities from its TD errors [agents, batch].
  void update_priorities(const float* td_errors);
  torch::Tensor member_gradient_norms() const;               // [members], L2 over each network
  void clip_gradients_per_member(const torch::Tensor& norms);
  // Throws the NumericalError that says which quantity of the failed update was not finite.
  [[noreturn]] void report_update_fault(const torch::Tensor& q_taken, const torch::Tensor& targets,
                                        const torch::Tensor& agent_losses, const torch::Tensor& grad_norms,
                                        double loss_value) const;

  EnvSpec spec_;
  DqnConfig config_;
  LearnerContext context_;
  torch::Device device_;
  int members_;
  nn::AgentNetwork online_, target_;
  std::unique_ptr<torch::optim::Adam> optimizer_;
  ReplayBuffer<Sampler> buffer_;
  Rng sample_rng_;
  std::int64_t steps_ = 0, episodes_ = 0, updates_ = 0;
  SampledIndices indices_;
  ReplayBatch batch_;
  EpsilonGreedyScratch acting_;
  // The native backend and its update's buffers (allocated once, reused by every update).
  std::optional<NativeQNetworks> native_;
  std::vector<float> q_taken_, targets_, td_, agent_losses_, clip_scales_;
};

// Builds the learner for the configured target rule and sampler.
std::unique_ptr<Learner> make_dqn_learner(const EnvSpec& spec, const DqnConfig& config, const LearnerContext& context);

}  // namespace marl::algorithms
