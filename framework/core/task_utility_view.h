#pragma once
// A capability a scenario's environment may offer besides MultiAgentEnv: agents that pick tasks,
// each task at most once, with a known utility for every ordered path of tasks. The
// full-information allocation baselines (cbba, planner) reach it in Learner::attach with
// dynamic_cast<const TaskUtilityView*>; an environment that offers it inherits from both.
//
// Actions: action t (0 <= t < task_count()) picks task t; idle_action() picks none.

#include <span>

namespace marl {

class TaskUtilityView {
 public:
  virtual ~TaskUtilityView() = default;

  virtual int task_count() const = 0;
  // L: the most tasks one agent may hold in an episode.
  virtual int max_bundle_size() const = 0;
  // The agent's utility for doing `path` in that order (CBBA's path score S_i(p)).
  virtual double path_score(int agent, std::span<const int> path) const = 0;
  // The agent's utility for holding `bundle`, in its best order.
  virtual double bundle_score(int agent, std::span<const int> bundle) const = 0;
  // The tasks the agent holds so far this episode, in the order it picked them.
  virtual std::span<const int> held_tasks(int agent) const = 0;
  virtual int idle_action() const = 0;
};

}  // namespace marl
