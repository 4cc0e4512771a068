#pragma once
// `task_allocation`: a generic multi-agent task allocation problem, the test bed of CBBA and of
// other allocation baselines. Agents and tasks lie at random positions in the unit square (drawn
// from the episode seed); task j has a value v_j. Agent i's base score for task j is
//
//   c_ij = v_j * exp(-d_ij / length_scale)            (d_ij: agent-task distance)
//
// and the score of a path (an ordered bundle of at most L tasks) discounts each task by its
// position in the path:
//
//   S_i(p) = sum_n discount^n * c_{i,p_n}.
//
// Its best order is by decreasing c_ij, and the resulting set function is a positive sum of
// "sum of the top m values" functions, so it is monotone submodular: the scores have diminishing
// marginal gains (DMG), the condition of CBBA's convergence and 50% guarantee. The total
// assignment score is the sum of the agents' scores with their bundles in their best order.
//
// Episodes: L steps (L = bundle_size). Each step, every agent picks one task (action j) or none
// (action `tasks`); tasks already taken are masked. When several agents pick the same task in one
// step, the one with the highest marginal score takes it (ties: the lower index) and the others
// get nothing that step. Every agent receives the increase of the total assignment score (a
// team reward), so each agent's return is the total score of the final assignment.

#include <cstdint>
#include <span>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "framework/core/env.h"
#include "framework/core/rng.h"
#include "framework/core/task_utility_view.h"

namespace marl::scenarios {

// Each member's initial value is its parameter's default (task_allocation_parameters() binds them).
struct TaskAllocationConfig {
  int agents = 4;
  int tasks = 12;
  int bundle_size = 3;       // L
  double discount = 0.8;     // per path position
  double length_scale = 0.5;
  double value_min = 1.0, value_max = 10.0;

  static TaskAllocationConfig from_params(const config::Params& params);
};

const config::BoundSchema<TaskAllocationConfig>& task_allocation_parameters();
const config::Schema& task_allocation_schema();

// One random instance: positions, values and the base scores. Usable without an environment.
struct TaskAllocationInstance {
  int agents = 0, tasks = 0, bundle_size = 1;
  double discount = 1.0;
  std::vector<double> agent_xy, task_xy;  // 2 per agent / task
  std::vector<double> values;             // per task
  std::vector<double> base;               // agents x tasks: c_ij

  static TaskAllocationInstance generate(const TaskAllocationConfig& config, std::uint64_t seed);

  double base_score(int agent, int task) const { return base[static_cast<std::size_t>(agent) * tasks + task]; }
  // S_i(p) for the path in the given order (at most bundle_size tasks are expected, not checked).
  double path_score(int agent, std::span<const int> path) const;
  // S_i of the bundle in its best order (decreasing c_ij).
  double bundle_score(int agent, std::span<const int> bundle) const;
  // Sum of bundle scores of an assignment (per task: agent or -1). Does not check the limit L.
  double assignment_score(std::span<const int> task_owner) const;
};

// It offers its utilities to the allocation baselines (cbba, planner) as a TaskUtilityView.
class TaskAllocationEnv final : public MultiAgentEnv, public TaskUtilityView {
 public:
  explicit TaskAllocationEnv(TaskAllocationConfig config);

  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override;
  StepView step(std::span<const int> actions) override;
  EpisodeMetrics metrics() const override;

  // Full-information view for non-learning baselines (valid after reset).
  const TaskAllocationConfig& config() const { return config_; }
  const TaskAllocationInstance& instance() const { return instance_; }
  const std::vector<int>& task_owner() const { return owner_; }             // per task, -1: free
  const std::vector<std::vector<int>>& bundles() const { return bundles_; }  // per agent, in pick order
  int none_action() const { return config_.tasks; }

  // TaskUtilityView
  int task_count() const override { return instance_.tasks; }
  int max_bundle_size() const override { return instance_.bundle_size; }
  double path_score(int agent, std::span<const int> path) const override { return instance_.path_score(agent, path); }
  double bundle_score(int agent, std::span<const int> bundle) const override {
    return instance_.bundle_score(agent, bundle);
  }
  std::span<const int> held_tasks(int agent) const override { return bundles_[agent]; }
  int idle_action() const override { return none_action(); }

 private:
  StepView view() const;
  void write_observations_and_masks();

  TaskAllocationConfig config_;
  EnvSpec spec_;
  TaskAllocationInstance instance_;
  std::vector<int> owner_;
  std::vector<std::vector<int>> bundles_;
  int step_ = 0;
  int collisions_ = 0;
  double total_score_ = 0.0;
  bool truncated_ = false;
  StepBuffers buffers_;
};

}  // namespace marl::scenarios
