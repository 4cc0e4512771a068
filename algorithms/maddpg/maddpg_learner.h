#pragma once
// MADDPG (Lowe et al. 2017) for discrete masked actions. Agent i has a decentralised actor
// mu_i(o_i) -> logits over its actions and a centralised critic Q_i(x, a_1, ..., a_N) on the
// global input x (the environment's state when spec.state_dim > 0, else the concatenation of
// all observations) and the joint one-hot action. Actions are relaxed with the straight-through
// Gumbel-Softmax: the forward value is the one-hot of argmax(logits + g) over legal actions, the
// gradient that of softmax((logits + g) / temperature) over legal actions. Target actors and
// critics follow with soft updates (tau); transitions come from the framework's uniform replay.
//
//   critic i: y = r_i + gamma (1 - terminated) Q'_i(x', a'_1..a'_N), a'_j from target actor j
//             on o'_j under its next mask;  loss mean((y - Q_i(x, a))^2)
//   actor i:  loss -mean Q_i(x, a_1..GS(mu_i(o_i))..a_N) + reg * mean(logits^2), the other
//             agents' actions taken from the replay, as in the paper.
//
// Exploration samples the Gumbel-Softmax (argmax of the legal logits plus Gumbel noise, i.e.
// a draw from the masked softmax), plus an optional epsilon of uniform legal actions.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <array>
#include <memory>

#include "algorithms/maddpg/maddpg_config.h"
#include "algorithms/actor_critic/actor_critic_networks.h"
#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/learner.h"
#include "framework/nn/torch_modules.h"
#include "framework/replay/replay_buffer.h"

namespace marl::algorithms {

// Standard Gumbel noise -log(-log(u)) of `shape`, drawn from `rng` (so that a seed and a
// checkpoint reproduce it), as a float tensor on `device`.
torch::Tensor gumbel_noise(Rng& rng, torch::IntArrayRef shape, const torch::Device& device = torch::kCPU);

// Straight-through Gumbel-Softmax over legal actions: forward one-hot of the legal argmax of
// logits + noise, gradient of masked_softmax((logits + noise) / temperature). Illegal actions
// are 0 in the value and get zero gradient.
torch::Tensor gumbel_softmax_st(const torch::Tensor& logits, const torch::Tensor& mask, const torch::Tensor& noise,
                                double temperature);

// The critics' global input [B, G]: `state` [B, state_dim] when defined and non-empty, else
// the observations [N, B, obs] concatenated agent by agent into [B, N * obs].
torch::Tensor global_critic_input(const torch::Tensor& observations, const torch::Tensor& state);

// One critic input [B, G + N * A]: the global input, then agent 0's action, agent 1's, ...
// (`joint_actions` [N, B, A], one-hot or relaxed).
torch::Tensor critic_input(const torch::Tensor& global, const torch::Tensor& joint_actions);

// The actors' critic inputs [N, B, G + N * A]: member i's row is critic_input with agent i's
// action replaced by own_actions[i] (the others from joint_actions).
torch::Tensor critic_inputs_with_own_actions(const torch::Tensor& global, const torch::Tensor& joint_actions,
                                             const torch::Tensor& own_actions);

class MaddpgLearner final : public Learner {
 public:
  MaddpgLearner(const EnvSpec& spec, MaddpgConfig config, const LearnerContext& context);

  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override;
  void observe(const TransitionView& transition) override;
  int updates_due() override;
  Stats update() override;
  Stats end_episode() override;
  Stats diagnostics() const override;
  void save(BinaryWriter& out) const override;
  void load(BinaryReader& in) override;
  // The decentralised actors (one forward per agent, batch 1); the centralised critics and
  // the target networks are training-only.
  InferenceCost inference_cost() const override;
  // The network greedy acting runs (marl export).
  std::optional<ExportedNetwork> export_acting_network() const override { return ac::export_actor(networks_.actor, false); }

  double epsilon() const;
  int global_dim() const;
  nn::AgentNetwork& actor() { return networks_.actor; }
  nn::BatchedMlp& critic() { return networks_.critic; }
  nn::AgentNetwork& target_actor() { return networks_.target_actor; }
  nn::BatchedMlp& target_critic() { return networks_.target_critic; }
  const UniformReplayBuffer& buffer() const { return buffer_; }
  // The slots of the latest update's minibatch.
  const SampledIndices& last_sample() const { return indices_; }

 private:
  // The actor, its target, the critic and its target, in checkpoint order.
  std::array<torch::nn::Module*, 4> networks() const;

  EnvSpec spec_;
  MaddpgConfig config_;
  torch::Device device_;
  ac::ActorCritic networks_;  // actor, critic, their targets and optimisers (the actor-critic kit)
  UniformReplayBuffer buffer_;
  Rng sample_rng_;
  std::int64_t steps_ = 0, episodes_ = 0, updates_ = 0;
  SampledIndices indices_;
  ReplayBatch batch_;
};

std::unique_ptr<Learner> make_maddpg_learner(const EnvSpec& spec, const MaddpgConfig& config,
                                             const LearnerContext& context);

}  // namespace marl::algorithms
