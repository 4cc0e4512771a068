// An example plugin: the `corridor` scenario, built as a shared library that `marl` loads at
// run time with --plugin. Copy this folder to start a scenario of your own (docs/extending.md).
//
// N agents walk along a corridor of `length` cells from random start cells to the last cell.
// Actions: 0 stay, 1 step left, 2 step right (left is masked at the first cell, and every move
// is masked once an agent has arrived). Each step costs `step_cost` to every agent still on its
// way; arriving pays `goal_reward`. The episode terminates when everyone has arrived.

#include <algorithm>

#include "framework/config/bound_schema.h"
#include "framework/core/error.h"
#include "framework/core/plugin.h"
#include "framework/core/rng.h"

namespace corridor {

using namespace marl;

struct CorridorConfig {
  int agents = 2;
  int length = 6;
  int horizon = 30;
  double step_cost = 0.05;
  double goal_reward = 1.0;
};

class Corridor final : public MultiAgentEnv {
 public:
  explicit Corridor(CorridorConfig config) : config_(config) {
    spec_.name = "corridor";
    spec_.num_agents = config_.agents;
    spec_.obs_dim = 2;
    spec_.num_actions = 3;
    spec_.horizon = config_.horizon;
    spec_.observation_fields = {{"position", 0, 1, "cell / (length - 1)"}, {"arrived", 1, 1, "1 once at the goal"}};
    spec_.action_names = {"stay", "left", "right"};
    positions_.assign(config_.agents, 0);
    buffers_.resize(spec_);
  }

  const EnvSpec& spec() const override { return spec_; }

  StepView reset(std::uint64_t seed) override {
    Rng rng(seed);
    for (auto& position : positions_) position = static_cast<int>(rng.uniform_int(config_.length - 1));
    step_ = 0;
    done_ = false;
    std::fill(buffers_.rewards.begin(), buffers_.rewards.end(), 0.0f);
    refresh();
    return view(false);
  }

  StepView step(std::span<const int> actions) override {
    if (done_) throw Error("corridor: step() after the episode ended; call reset()");
    check_joint_action(spec_, buffers_.masks, actions, step_);
    for (int agent = 0; agent < config_.agents; ++agent) {
      int& position = positions_[agent];
      const bool was_done = position == config_.length - 1;
      position += actions[agent] == 2 ? 1 : actions[agent] == 1 ? -1 : 0;
      const bool now_done = position == config_.length - 1;
      buffers_.rewards[agent] = was_done ? 0.0f : static_cast<float>(now_done ? config_.goal_reward : -config_.step_cost);
    }
    ++step_;
    refresh();
    const bool terminated = std::all_of(positions_.begin(), positions_.end(), [&](int p) { return p == config_.length - 1; });
    done_ = terminated || step_ >= config_.horizon;
    return view(terminated);
  }

  EpisodeMetrics metrics() const override {
    EpisodeMetrics metrics;
    const auto arrived = std::count(positions_.begin(), positions_.end(), config_.length - 1);
    metrics.scalars["arrived_fraction"] = static_cast<double>(arrived) / config_.agents;
    return metrics;
  }

 private:
  void refresh() {
    for (int agent = 0; agent < config_.agents; ++agent) {
      const int position = positions_[agent];
      const bool arrived = position == config_.length - 1;
      const auto observation = buffers_.observation(agent);
      observation[0] = static_cast<float>(position) / static_cast<float>(config_.length - 1);
      observation[1] = arrived ? 1.0f : 0.0f;
      const auto mask = buffers_.mask(agent);
      mask[0] = 1;
      mask[1] = !arrived && position > 0;
      mask[2] = !arrived;
    }
  }

  StepView view(bool terminated) const { return buffers_.view(step_, terminated, !terminated && step_ >= config_.horizon); }

  CorridorConfig config_;
  EnvSpec spec_;
  std::vector<int> positions_;
  StepBuffers buffers_;
  int step_ = 0;
  bool done_ = false;
};

ScenarioInfo corridor_info() {
  using namespace marl::config;
  ScenarioInfo info;
  info.name = "corridor";
  info.description = "example plugin: agents walk a corridor to its last cell";
  // One line per parameter: its key, the member it fills (whose initial value is the default),
  // its help and its allowed values (framework/config/bound_schema.h).
  using C = CorridorConfig;
  static const BoundSchema<C> bound = [] {
    BoundSchema<C> s;
    s.bind("agents", &C::agents, "number of agents").range(1, 64);
    s.bind("length", &C::length, "cells in the corridor").range(2, 1000);
    s.bind("horizon", &C::horizon, "steps before truncation").range(1, 100000);
    s.bind("step_cost", &C::step_cost, "cost of each step for an agent still on its way").at_least(0);
    s.bind("goal_reward", &C::goal_reward, "reward for arriving");
    return s;
  }();
  info.params = bound.schema();
  info.make = [](const Params& params, std::uint64_t) { return std::make_unique<Corridor>(bound.make(params)); };
  return info;
}

}  // namespace corridor

MARL_PLUGIN(registries) { registries.scenarios.add(corridor::corridor_info()); }
