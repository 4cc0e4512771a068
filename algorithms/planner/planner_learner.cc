// The `planner` algorithm: a centralised full-information planner that runs through the trainer
// like any learner (update() does nothing). Each step it searches the joint assignment of the
// agents' top-K candidates exhaustively (search_joint_association). Scenarios: uavbs
// (planner_uavbs.cc) and task_allocation,
// where the candidates are each agent's free tasks by marginal score and a joint assignment's
// score is the sum of the marginal scores (every assignment without duplicates is feasible).

#include <algorithm>

#include "algorithms/planner/joint_search.h"
#ifdef MARL_WITH_UAVBS
#include "algorithms/planner/planner_uavbs.h"
#endif
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "scenarios/task_allocation/task_allocation.h"

namespace marl::algorithms {
namespace {

const config::Schema& planner_schema() {
  using namespace config;
  static const Schema schema = {
      param_int("top_k", 4, "K: candidates per agent in the exhaustive joint search").range(1, 64),
      param_int("max_nodes", 0, "search nodes per step before taking the best so far (0: no limit)").at_least(0),
  };
  return schema;
}

class PlannerLearner final : public Learner {
 public:
  PlannerLearner(const EnvSpec& spec, const config::Params& params)
      : spec_(spec),
        top_k_(static_cast<int>(params.get_int("top_k"))),
        max_nodes_(params.get_int("max_nodes")) {}

  void attach(const MultiAgentEnv& env) override {
    task_env_ = dynamic_cast<const scenarios::TaskAllocationEnv*>(&env);
    if (!task_env_)
      throw Error("planner: scenario '" + env.spec().name +
                  "' exposes no full-information view for the planner (supported: task_allocation)");
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!task_env_) throw Error("planner: act() before attach(): the trainer attaches the environment first");
    const auto& instance = task_env_->instance();
    const auto& bundles = task_env_->bundles();
    const int agents = instance.agents, tasks = instance.tasks;
    std::vector<std::vector<planner::Candidate>> candidates(agents);
    std::vector<double> gains(tasks);
    std::vector<std::vector<double>> gain_table(agents, std::vector<double>(tasks, 0.0));
    for (int agent = 0; agent < agents; ++agent) {
      const double base = instance.bundle_score(agent, bundles[agent]);
      std::vector<int> with = bundles[agent];
      with.push_back(0);
      for (int task = 0; task < tasks; ++task) {
        const bool legal = view.action_masks[static_cast<std::size_t>(agent) * spec_.num_actions + task] != 0;
        with.back() = task;
        gains[task] = legal ? instance.bundle_score(agent, with) - base : 0.0;
        gain_table[agent][task] = gains[task];
      }
      candidates[agent] = planner::top_k(gains, top_k_, 0.0);
    }
    planner::SearchOptions options;
    options.monotone = true;
    options.scores_are_bounds = true;
    options.max_nodes = max_nodes_;
    const auto evaluate = [&](std::span<const int> assignment) -> std::optional<double> {
      double total = 0.0;
      for (int agent = 0; agent < agents; ++agent)
        if (assignment[agent] != planner::kNone) total += gain_table[agent][assignment[agent]];
      return total;
    };
    last_ = planner::search_joint_association(candidates, evaluate, options);
    for (int agent = 0; agent < agents; ++agent)
      actions[agent] = last_.assignment[agent] == planner::kNone ? task_env_->none_action() : last_.assignment[agent];
  }

  Stats diagnostics() const override {
    return {{"planner_nodes", static_cast<double>(last_.nodes)}, {"planner_complete", last_.complete ? 1.0 : 0.0}};
  }

  void save(BinaryWriter& out) const override { out.write_tag("planner"); }
  void load(BinaryReader& in) override { in.expect_tag("planner"); }

 private:
  EnvSpec spec_;
  int top_k_;
  std::int64_t max_nodes_;
  const scenarios::TaskAllocationEnv* task_env_ = nullptr;
  planner::SearchResult last_;
};

AlgorithmInfo planner_info() {
  AlgorithmInfo info;
  info.name = "planner";
  info.description = "centralised full-information planner: exhaustive joint search over each agent's top-K candidates";
  info.params = planner_schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
#ifdef MARL_WITH_UAVBS
    if (spec.name == "uavbs") return planner::make_uavbs_planner(spec, params);
#endif
    if (spec.name != "task_allocation")
      throw Error("planner: no adapter for scenario '" + spec.name + "' (supported: task_allocation, uavbs)");
    return std::make_unique<PlannerLearner>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(planner_info);

}  // namespace marl::algorithms
