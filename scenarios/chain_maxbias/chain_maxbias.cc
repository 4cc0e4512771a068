// The maximisation-bias MDP of Sutton & Barto (2018), Example 6.7. From state A, "right" (action
// 1) ends the episode with reward 0; "left" (action 0) leads to state B with reward 0, from which
// each of `b_actions` actions ends the episode with a reward drawn from N(mean, stddev), by
// default N(-0.1, 1). Going left is worse in expectation, but the maximum of noisy estimates
// over B's actions looks positive: Q-learning (and DQN) prefers left early on, Double Q-learning
// much less. Observations are the one-hot state; actions beyond the two of A are masked in A.

#include <algorithm>
#include <cmath>

#include "framework/core/error.h"
#include "framework/config/bound_schema.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"

namespace marl::scenarios {
namespace {

struct ChainConfig {
  int b_actions = 10;
  double mean = -0.1;
  double stddev = 1.0;
};

class ChainMaxBias final : public MultiAgentEnv {
 public:
  explicit ChainMaxBias(ChainConfig config) : config_(config) {
    spec_.name = "chain_maxbias";
    spec_.num_agents = 1;
    spec_.obs_dim = 2;
    spec_.num_actions = std::max(2, config_.b_actions);
    spec_.horizon = 2;
    spec_.observation_fields = {{"in_a", 0, 1, "1 in state A"}, {"in_b", 1, 1, "1 in state B"}};
    buffers_.resize(spec_);
  }
  const EnvSpec& spec() const override { return spec_; }

  StepView reset(std::uint64_t seed) override {
    rng_.seed(seed);
    in_b_ = false;
    step_ = 0;
    done_ = false;
    went_left_ = false;
    buffers_.rewards[0] = 0.0f;
    refresh();
    return view();
  }

  StepView step(std::span<const int> actions) override {
    if (done_) throw Error("chain_maxbias: step() after the episode ended; call reset()");
    check_joint_action(spec_, buffers_.masks, actions, step_);
    ++step_;
    if (!in_b_) {
      went_left_ = actions[0] == 0;
      in_b_ = went_left_;
      done_ = !went_left_;
      buffers_.rewards[0] = 0.0f;
    } else {
      buffers_.rewards[0] = static_cast<float>(rng_.normal(config_.mean, config_.stddev));
      done_ = true;
    }
    refresh();
    return view();
  }

  EpisodeMetrics metrics() const override {
    EpisodeMetrics metrics;
    metrics.scalars["left_rate"] = went_left_ ? 1.0 : 0.0;
    return metrics;
  }

 private:
  void refresh() {
    buffers_.observations[0] = (!in_b_ && !done_) ? 1.0f : 0.0f;
    buffers_.observations[1] = (in_b_ && !done_) ? 1.0f : 0.0f;
    std::fill(buffers_.masks.begin(), buffers_.masks.end(), 0);
    if (in_b_) std::fill(buffers_.masks.begin(), buffers_.masks.begin() + config_.b_actions, 1);
    else buffers_.masks[0] = buffers_.masks[1] = 1;
  }
  StepView view() const { return buffers_.view(step_, done_, false); }

  ChainConfig config_;
  EnvSpec spec_;
  Rng rng_;
  bool in_b_ = false, done_ = false, went_left_ = false;
  int step_ = 0;
  StepBuffers buffers_;
};

ScenarioInfo chain_info() {
  using namespace config;
  ScenarioInfo info;
  info.name = "chain_maxbias";
  info.description = "maximisation-bias MDP (Sutton & Barto, Example 6.7): Double DQN goes left less than DQN";
  using C = ChainConfig;
  static const BoundSchema<C> bound = [] {
    BoundSchema<C> s;
    s.bind("b_actions", &C::b_actions, "actions in state B").range(1, 1000);
    s.bind("mean", &C::mean, "mean reward of B's actions");
    s.bind("stddev", &C::stddev, "standard deviation of B's rewards").at_least(0);
    return s;
  }();
  info.params = bound.schema();
  info.make = [](const Params& params, std::uint64_t) { return std::make_unique<ChainMaxBias>(bound.make(params)); };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(chain_info);

}  // namespace marl::scenarios
