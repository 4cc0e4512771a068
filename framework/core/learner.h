#pragma once
// The learner interface. One Learner object controls all agents of an environment, so that
// independent learners (DQN per agent) and centrally trained ones (MADDPG) fit the same loop:
//
//   reset -> act -> step -> observe -> updates_due/update -> ... -> end_episode
//
// Non-learning baselines (random, CBBA, planners) implement the same interface and do nothing
// in update().

#include <cmath>
#include <cstdint>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/core/policy_export.h"
#include "framework/core/rng.h"

namespace marl {

class BinaryReader;
class BinaryWriter;

enum class ActMode { Explore, Greedy };

// What a learner is told when it is built.
struct LearnerContext {
  std::uint64_t seed = 0;            // for the learner's own streams (network init, replay sampling)
  std::int64_t total_episodes = 0;   // planned training episodes (for schedules such as PER's beta)
  int threads = 1;                   // compute threads granted to the learner
};

// Named scalar statistics of one update or one episode (loss, mean Q, epsilon, ...).
using Stats = std::map<std::string, double>;

// The cost of one joint greedy act (every agent, batch 1), counted from the networks the
// learner built (paper Table VIII). Only the networks that run at execution time count: the
// Q-networks of DQN, the actors of IAC and MADDPG (critics and target networks are
// training-only). FLOPs follow nn::mlp_inference_flops (framework/nn/mlp_shape.h): 2*in*out per
// linear layer (a multiply and an add per weight), plus one per bias and one per hidden
// activation; masking and the argmax are not counted.
struct InferenceCost {
  std::int64_t flops_per_step = 0;  // all agents together, one joint action
  std::int64_t parameters = 0;      // scalar parameters of the acting networks
  std::string networks;             // e.g. "q_network 3 x 126-128-128-47"; empty: none (a baseline)
};

class Learner {
 public:
  virtual ~Learner() = default;

  // Chooses one action per agent, legal under view.action_masks. Exploration draws come from
  // `rng`, which the trainer owns (and checkpoints); greedy evaluation passes its own stream.
  virtual void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) = 0;

  // The environment the next episode runs in, given before its reset. Learners ignore it; the
  // non-learning baselines (CBBA, planners) that the paper grants full information use it to
  // reach the scenario's full-information view through a capability interface (e.g.
  // dynamic_cast to TaskUtilityView, framework/core/task_utility_view.h); adapters registered
  // beside a scenario (registry.h) may cast to the scenario's own environment type.
  virtual void attach(const MultiAgentEnv& env) {}

  // A training transition (never called during evaluation).
  virtual void observe(const TransitionView& transition) {}
  // How many update() calls are due after the latest observe().
  virtual int updates_due() { return 0; }
  virtual Stats update() { return {}; }
  // Called at the end of each training episode (epsilon schedules per episode, on-policy
  // learners that update from whole episodes).
  virtual Stats end_episode() { return {}; }

  // How many environment copies the trainer steps in lockstep for this learner's training
  // (framework/train/episode.h, run_episodes_in_lockstep): K > 1 plays training episodes in
  // rounds of K, one per copy, each copy's transitions marked with its TransitionView::stream,
  // and end_episode() is called for each of the round's episodes after the round. 1 (the
  // default): one episode at a time.
  virtual int parallel_envs() const { return 1; }

  // Scalars reported with each training episode (epsilon, beta, buffer size, ...).
  virtual Stats diagnostics() const { return {}; }

  // Full state for checkpoints: everything needed to continue exactly as if never stopped.
  virtual void save(BinaryWriter& out) const = 0;
  virtual void load(BinaryReader& in) = 0;

  // What one greedy act costs in network arithmetic. The default (no network) fits the
  // baselines (random, CBBA, planners): their cost is their measured latency alone.
  virtual InferenceCost inference_cost() const { return {}; }

  // The network greedy acting runs, as plain weights (framework/core/policy_export.h), for
  // `marl export` and the Python package's load_policy. The default (none) fits the baselines,
  // which act without a network.
  virtual std::optional<ExportedNetwork> export_acting_network() const { return std::nullopt; }

  // A learner that acts in a scenario of other sizes (`spec`: more entity slots, other N_max)
  // with this learner's trained networks, for evaluating a run on settings it was not trained
  // on (marl eval --set). Only acting is carried over: no replay, no optimiser state. nullptr
  // (the default) when the learner cannot act on other sizes; marl::Error saying what differs
  // when its networks cannot read `spec` (an MLP reads a fixed observation length).
  virtual std::unique_ptr<Learner> acting_copy(const EnvSpec& spec) const { (void)spec; return nullptr; }
};

// Numerical guard for observe(): throws NumericalError (quantity "reward", "observation",
// "next_observation", "state" or "next_state", with the agent) when the environment handed over
// a non-finite value, before it can reach a replay buffer or a checkpoint. `total_step` is the
// 1-based training step of the transition. A few hundred comparisons per step.
inline void check_transition_finite(const TransitionView& transition, std::int64_t total_step) {
  const std::size_t agents = transition.rewards.size();
  const auto check = [&](std::span<const float> values, const char* quantity, bool per_agent) {
    for (std::size_t i = 0; i < values.size(); ++i) {
      if (std::isfinite(values[i])) continue;
      NumericalFault fault;
      fault.quantity = quantity;
      fault.where = "observe";
      fault.total_step = total_step;
      // "reward" (one per agent), "observation[k]" (entry k of the agent's), "state[k]".
      const std::size_t width = per_agent && agents > 0 ? values.size() / agents : 0;
      if (width > 0) fault.agent = static_cast<int>(i / width);
      std::string name = quantity;
      if (width != 1) name.append(1, '[').append(std::to_string(width > 0 ? i % width : i)).append(1, ']');
      fault.values[name] = values[i];
      throw NumericalError(fault);
    }
  };
  check(transition.rewards, "reward", true);
  check(transition.observations, "observation", true);
  check(transition.next_observations, "next_observation", true);
  check(transition.state, "state", false);
  check(transition.next_state, "next_state", false);
}

}  // namespace marl
