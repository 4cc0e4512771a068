#pragma once
// Independent actor-critic (the paper's MAIAC): agent m has its own actor pi_m(a | o_m) and
// critic V_m(o_m), no parameter sharing and no centralised information. On-policy: observe()
// collects the transitions of the current segment (the episode, or update_every steps), the
// update computes n-step or Monte-Carlo returns G (bootstrapped from V at a cut, never after a
// terminal state), the advantage G - V(o) and the losses
//   actor:  -mean(adv * log pi(a|o)) - entropy_coef * mean(H(pi(.|o)))
//   critic: value_coef * mean((G - V(o))^2)
// with separate Adam optimisers and per-agent gradient clipping. The policy is a masked
// softmax: illegal actions have probability 0, in sampling, log-probabilities and entropy.
// The M actors (and the M critics) are one BatchedMlp each.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <memory>
#include <vector>

#include "algorithms/iac/iac_config.h"
#include "algorithms/actor_critic/actor_critic_networks.h"
#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/learner.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// Discounted returns of a segment of T transitions for one agent: n-step (n = n_steps) or, with
// n_steps <= 0, to the end of the segment. next_values[t] = V(o_{t+1}) bootstraps where the
// sum stops without reaching a terminal transition.
std::vector<float> segment_returns(const std::vector<float>& rewards, const std::vector<float>& next_values,
                                   const std::vector<std::uint8_t>& terminated, double gamma, int n_steps);

class IacLearner final : public Learner {
 public:
  IacLearner(const EnvSpec& spec, IacConfig config, const LearnerContext& context);

  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override;
  void observe(const TransitionView& transition) override;
  int updates_due() override;
  Stats update() override;
  Stats end_episode() override;
  Stats diagnostics() const override;
  void save(BinaryWriter& out) const override;
  void load(BinaryReader& in) override;
  // The actors (one forward per agent, batch 1); the critics are training-only.
  InferenceCost inference_cost() const override;
  // The network greedy acting runs (marl export).
  std::optional<ExportedNetwork> export_acting_network() const override { return ac::export_actor(networks_.actor, false); }

  // Action probabilities [M, B, A] of observations [M, B, obs] under masks [M, B, A].
  torch::Tensor policy(const torch::Tensor& observations, const torch::Tensor& masks);
  nn::AgentNetwork& actor() { return networks_.actor; }
  nn::BatchedMlp& critic() { return networks_.critic; }
  std::size_t segment_length() const { return terminated_.size(); }

 private:
  Stats update_segment();

  EnvSpec spec_;
  IacConfig config_;
  torch::Device device_;
  ac::ActorCritic networks_;  // actor, critic and their optimisers (the actor-critic kit)
  std::int64_t steps_ = 0, episodes_ = 0, updates_ = 0;
  // The current on-policy segment, transition-major: [T, N, ...].
  std::vector<float> observations_, next_observations_, rewards_;
  std::vector<std::uint8_t> masks_, terminated_;
  std::vector<std::int32_t> actions_;
  double last_entropy_ = 0;
};

std::unique_ptr<Learner> make_iac_learner(const EnvSpec& spec, const IacConfig& config, const LearnerContext& context);

}  // namespace marl::algorithms
