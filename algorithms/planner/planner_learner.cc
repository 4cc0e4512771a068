// The `planner` algorithm: a centralised full-information planner that runs through the trainer
// like any learner (update() does nothing). Each step it searches the joint assignment of the
// agents' top-K candidates exhaustively (search_joint_association). It plans on any scenario
// whose environment offers a TaskUtilityView (framework/core/task_utility_view.h): the candidates
// are each agent's legal tasks by marginal score, and a joint assignment's score is the sum of
// the marginal scores (every assignment without duplicates is feasible). A scenario without that
// view may register a planner adapter beside it (uavbs does: scenarios/uavbs/baselines/).

#include <algorithm>

#include "algorithms/planner/joint_search.h"
#include "algorithms/planner/planner_params.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/task_utility_view.h"

namespace marl::algorithms {
namespace {

class PlannerLearner final : public planner::PlannerLearnerBase {
 public:
  PlannerLearner(const EnvSpec& spec, const config::Params& params)
      : PlannerLearnerBase(spec, params) {}

  void attach(const MultiAgentEnv& env) override {
    task_env_ = dynamic_cast<const TaskUtilityView*>(&env);
    if (!task_env_) throw Error(unsupported_scenario_message("planner", env.spec().name, "TaskUtilityView"));
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!task_env_) throw Error("planner: act() before attach(): the trainer attaches the environment first");
    const TaskUtilityView& view_of_tasks = *task_env_;
    const int agents = spec_.num_agents, tasks = view_of_tasks.task_count();
    std::vector<std::vector<planner::Candidate>> candidates(agents);
    std::vector<double> gains(tasks);
    std::vector<std::vector<double>> gain_table(agents, std::vector<double>(tasks, 0.0));
    for (int agent = 0; agent < agents; ++agent) {
      const auto held = view_of_tasks.held_tasks(agent);
      const double base = view_of_tasks.bundle_score(agent, held);
      std::vector<int> with(held.begin(), held.end());
      with.push_back(0);
      for (int task = 0; task < tasks; ++task) {
        const bool legal = view.mask(agent)[task] != 0;
        with.back() = task;
        gains[task] = legal ? view_of_tasks.bundle_score(agent, with) - base : 0.0;
        gain_table[agent][task] = gains[task];
      }
      candidates[agent] = planner::top_k(gains, params_.top_k, 0.0);
    }
    planner::SearchOptions options;
    options.monotone = true;
    options.scores_are_bounds = true;
    options.max_nodes = params_.max_nodes;
    const auto evaluate = [&](std::span<const int> assignment) -> std::optional<double> {
      double total = 0.0;
      for (int agent = 0; agent < agents; ++agent)
        if (assignment[agent] != planner::kNone) total += gain_table[agent][assignment[agent]];
      return total;
    };
    last_ = planner::search_joint_association(candidates, evaluate, options);
    for (int agent = 0; agent < agents; ++agent)
      actions[agent] = last_.assignment[agent] == planner::kNone ? task_env_->idle_action() : last_.assignment[agent];
  }

 private:
  const TaskUtilityView* task_env_ = nullptr;
};

AlgorithmInfo planner_info() {
  AlgorithmInfo info;
  info.name = "planner";
  info.description = "centralised full-information planner: exhaustive joint search over each agent's top-K candidates";
  info.params = planner::planner_parameters().schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
    return std::make_unique<PlannerLearner>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(planner_info);

}  // namespace marl::algorithms
