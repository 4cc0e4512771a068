#pragma once
// Proximal policy optimisation for several agents, on-policy:
//   ippo  (de Witt et al., 2020): agent m's critic values its own observation, V_m(o_m);
//   mappo (Yu et al., 2022): the critic values the global state, V_m(s) (centralised training,
//         decentralised masked actors).
// The trainer steps num_envs environment copies in lockstep (Learner::parallel_envs,
// framework/train/episode.h run_episodes_in_lockstep); observe() keeps each copy's transitions
// as its own stream, and once every stream's episode has ended the rollout is used for
// `epochs` passes of `minibatches` minibatches:
//   advantages  GAE: delta_t = r_t + gamma (1 - terminated_t) V(s_{t+1}) - V(s_t),
//               A_t = delta_t + gamma lambda (1 - done_t) A_{t+1}   (generalized_advantages)
//   returns     R_t = A_t + V(s_t); the critic learns R standardised by its running mean and
//               variance (value_normalization), V is de-standardised for GAE
//   actor       -mean min(rho A, clip(rho, 1 - eps, 1 + eps) A) - entropy_coef * mean H,
//               rho = pi(a|o) / pi_old(a|o), advantages standardised over the rollout
//   critic      mean max(l(V - R), l(V_old + clip(V - V_old, -c, c) - R)), l Huber or squared
// Each agent's losses are means over its samples, summed over agents, so that each agent's
// networks get what they alone would; separate Adam optimisers, per-agent gradient clipping.
// The policy is a masked softmax: an illegal action has probability exactly 0.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <memory>
#include <vector>

#include "algorithms/ppo/ppo_config.h"
#include "algorithms/actor_critic/actor_critic_networks.h"
#include "algorithms/actor_critic/actor_critic_step.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// GAE over one stream's T transitions (one agent): values[t] = V(s_t), next_values[t] =
// V(s_{t+1}); a terminated transition does not bootstrap, and the recursion stops at the end of
// the stream (where a truncated episode bootstraps through next_values).
std::vector<float> generalized_advantages(const std::vector<float>& rewards, const std::vector<float>& values,
                                          const std::vector<float>& next_values,
                                          const std::vector<std::uint8_t>& terminated, double gamma, double lambda);

// PPO's clipped surrogate objective, elementwise (Schulman et al., 2017, eq. 7):
// min(r A, clip(r, 1 - clip, 1 + clip) A) for probability ratios r and advantages A. The min
// keeps the pessimistic term: a ratio outside the range is clipped only where that lowers the
// objective (r > 1 + clip with A > 0, r < 1 - clip with A < 0).
torch::Tensor clipped_surrogate(const torch::Tensor& ratio, const torch::Tensor& advantage, double clip);

// Running mean and variance of the value targets (Welford over every target seen), for the
// critic's normalised targets.
struct RunningMoments {
  double count = 0, mean = 0, m2 = 0;
  void add(const float* values, std::size_t n);
  double stddev() const;  // 1 before two values are seen
};

class PpoLearner final : public Learner {
 public:
  PpoLearner(const EnvSpec& spec, PpoConfig config, const LearnerContext& context);

  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override;
  void observe(const TransitionView& transition) override;
  Stats update() override;
  Stats end_episode() override;
  Stats diagnostics() const override;
  int parallel_envs() const override { return config_.num_envs; }
  void save(BinaryWriter& out) const override;
  void load(BinaryReader& in) override;
  // The actors (one forward per agent, batch 1); the critics are training-only.
  InferenceCost inference_cost() const override;
  // The network greedy acting runs (marl export).
  std::optional<ExportedNetwork> export_acting_network() const override {
    return ac::export_actor(networks_.actor, config_.share_parameters);
  }
  // A learner that acts as this one on `spec` (another number of entities: an entity actor's
  // weights do not depend on it): the trained actor; the critic, which only training reads, as
  // built for the new sizes.
  std::unique_ptr<Learner> acting_copy(const EnvSpec& spec) const override;

  // Action probabilities [M, B, A] of observations [M, B, obs] under masks [M, B, A].
  torch::Tensor policy(const torch::Tensor& observations, const torch::Tensor& masks);
  // Values [M, B] (in the critic's normalised units) of observations [M, B, obs] and states [B, S].
  torch::Tensor values(const torch::Tensor& observations, const torch::Tensor& states);
  int critic_input_dim() const;  // before the agent id of a shared critic
  nn::AgentNetwork& actor() { return networks_.actor; }
  nn::BatchedMlp& critic() { return networks_.critic; }
  std::size_t rollout_length() const;  // transitions held, over every stream
  const RunningMoments& value_moments() const { return moments_; }

 private:
  struct Stream {
    std::vector<float> observations, next_observations, states, next_states, rewards;  // [T, ...]
    std::vector<std::uint8_t> masks, terminated;
    std::vector<std::int32_t> actions;
    bool open = false;  // its latest transition did not end the episode
    std::size_t length() const { return terminated.size(); }
  };
  Stats update_rollout();
  void clear_rollout();

  EnvSpec spec_;
  PpoConfig config_;
  LearnerContext context_;
  torch::Device device_;
  ac::ActorCritic networks_;  // actor, critic and their optimisers (the actor-critic kit)
  Rng minibatch_rng_;
  RunningMoments moments_;
  std::vector<Stream> streams_;
  std::int64_t steps_ = 0, episodes_ = 0, updates_ = 0;
  double last_entropy_ = 0;
};

std::unique_ptr<Learner> make_ppo_learner(const EnvSpec& spec, const PpoConfig& config, const LearnerContext& context);

}  // namespace marl::algorithms
