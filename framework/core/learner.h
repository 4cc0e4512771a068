#pragma once
// The learner interface. One Learner object controls all agents of an environment, so that
// independent learners (DQN per agent) and centrally trained ones (MADDPG) fit the same loop:
//
//   reset -> act -> step -> observe -> updates_due/update -> ... -> end_episode
//
// Non-learning baselines (random, CBBA, planners) implement the same interface and do nothing
// in update().

#include <cstdint>
#include <map>
#include <span>
#include <string>

#include "framework/core/env.h"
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

class Learner {
 public:
  virtual ~Learner() = default;

  // Chooses one action per agent, legal under view.action_masks. Exploration draws come from
  // `rng`, which the trainer owns (and checkpoints); greedy evaluation passes its own stream.
  virtual void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) = 0;

  // The environment the next episode runs in, given before its reset. Learners ignore it; the
  // non-learning baselines (CBBA, planners) that the paper grants full information use it to
  // reach the scenario's full-information view (e.g. dynamic_cast to uavbs::UavbsEnv).
  virtual void attach(const MultiAgentEnv& env) {}

  // A training transition (never called during evaluation).
  virtual void observe(const TransitionView& transition) {}
  // How many update() calls are due after the latest observe().
  virtual int updates_due() { return 0; }
  virtual Stats update() { return {}; }
  // Called at the end of each training episode (epsilon schedules per episode, on-policy
  // learners that update from whole episodes).
  virtual Stats end_episode() { return {}; }

  // Scalars reported with each training episode (epsilon, beta, buffer size, ...).
  virtual Stats diagnostics() const { return {}; }

  // Full state for checkpoints: everything needed to continue exactly as if never stopped.
  virtual void save(BinaryWriter& out) const = 0;
  virtual void load(BinaryReader& in) = 0;
};

}  // namespace marl
