#pragma once
// The Q-learning kit's masked epsilon-greedy acting over per-agent Q-values (dqn; vdn and qmix). Torch-free: the Q-values arrive as a host array (agent_q_networks.h
// computes them).
//
// The draws, in this order, are what every such learner's runs (and checkpoints) depend on:
// one uniform per agent deciding whether it explores, then one uniform index into the legal
// actions for each exploring agent, in agent order.

#include <fmt/format.h>

#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"

namespace marl::algorithms {

// Who explores this step: explore[a] = 1 with probability epsilon. Returns whether any agent is
// greedy (so that the network runs only when someone needs it).
inline bool draw_explorers(int agents, double epsilon, Rng& rng, std::vector<char>& explore) {
  explore.assign(static_cast<std::size_t>(agents), 0);
  bool any_greedy = false;
  for (int agent = 0; agent < agents; ++agent) {
    explore[agent] = epsilon > 0.0 && rng.uniform() < epsilon;
    any_greedy |= !explore[agent];
  }
  return any_greedy;
}

// The joint action: a uniformly drawn legal action for each explorer, the legal argmax of its
// Q-values (q_values[agent * num_actions + a], first on ties) for everyone else. Numerical guard:
// a non-finite Q-value throws NumericalError naming the agent, since a NaN would make the
// comparison pick an arbitrary action. `steps_done` is the learner's count of training steps.
inline void choose_epsilon_greedy(const EnvSpec& spec, const StepView& view, const std::vector<char>& explore,
                                  const float* q_values, ActMode mode, std::int64_t steps_done, Rng& rng,
                                  std::span<int> actions, std::vector<int>& legal) {
  const int num_actions = spec.num_actions;
  for (int agent = 0; agent < spec.num_agents; ++agent) {
    const std::uint8_t* mask = view.mask(agent).data();
    if (explore[agent]) {
      legal.clear();
      for (int a = 0; a < num_actions; ++a)
        if (mask[a]) legal.push_back(a);
      if (legal.empty()) throw Error(fmt::format("{}: agent {} has no legal action at step {}", spec.name, agent, view.step));
      actions[agent] = legal[rng.uniform_int(legal.size())];
      continue;
    }
    const float* values = q_values + static_cast<std::size_t>(agent) * num_actions;
    int best = -1;
    for (int a = 0; a < num_actions; ++a) {
      if (!std::isfinite(values[a])) {
        NumericalFault fault;
        fault.quantity = "q_value";
        fault.where = mode == ActMode::Greedy ? "greedy act" : "act";
        fault.agent = agent;
        if (mode == ActMode::Explore) fault.total_step = steps_done + 1;
        fault.episode_step = view.step + 1;
        fault.values[fmt::format("q[{}]", a)] = values[a];
        throw NumericalError(fault);
      }
      if (mask[a] && (best < 0 || values[a] > values[best])) best = a;
    }
    if (best < 0) throw Error(fmt::format("{}: agent {} has no legal action at step {}", spec.name, agent, view.step));
    actions[agent] = best;
  }
}

}  // namespace marl::algorithms
