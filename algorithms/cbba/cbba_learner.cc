// The `cbba` algorithm: the consensus-based bundle algorithm as a non-learning baseline that runs
// through the trainer like any learner (update() does nothing). It plans on any scenario whose
// environment offers a TaskUtilityView (framework/core/task_utility_view.h), reached through
// Learner::attach: at the first step of each episode it solves the allocation, then each agent
// picks its bundle's tasks in order. A scenario without that view may register a cbba adapter
// beside it (uavbs does: scenarios/uavbs/baselines/).

#include <algorithm>

#include "algorithms/cbba/cbba.h"
#include "algorithms/cbba/cbba_params.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/task_utility_view.h"

namespace marl::algorithms {
namespace {

class CbbaLearner final : public Learner {
 public:
  CbbaLearner(const EnvSpec& spec, const config::Params& params)
      : spec_(spec), params_(cbba::cbba_parameters().make(params)) {}

  void attach(const MultiAgentEnv& env) override {
    task_env_ = dynamic_cast<const TaskUtilityView*>(&env);
    if (!task_env_) throw Error(unsupported_scenario_message("cbba", env.spec().name, "TaskUtilityView"));
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!task_env_) throw Error("cbba: act() before attach(): the trainer attaches the environment first");
    if (view.step == 0) plan();
    const int none = task_env_->idle_action();
    for (int agent = 0; agent < spec_.num_agents; ++agent) {
      const auto& bundle = plan_.bundles[agent];
      int action = view.step < static_cast<int>(bundle.size()) ? bundle[view.step] : none;
      if (!view.mask(agent)[action]) action = none;
      actions[agent] = action;
    }
  }

  Stats diagnostics() const override {
    return {{"cbba_rounds", plan_.rounds},
            {"cbba_converged", plan_.converged ? 1.0 : 0.0},
            {"cbba_consensus", plan_.consensus ? 1.0 : 0.0},
            {"cbba_messages", static_cast<double>(plan_.messages)},
            {"cbba_score", plan_.total_score}};
  }

  void save(BinaryWriter& out) const override { out.write_tag("cbba"); }
  void load(BinaryReader& in) override { in.expect_tag("cbba"); }

 private:
  void plan() {
    const TaskUtilityView& view = *task_env_;
    const int limit = view.max_bundle_size();
    cbba::Options options;
    options.bundle_size = params_.bundle_size ? std::min(*params_.bundle_size, limit) : limit;
    options.max_rounds = params_.max_rounds;
    options.warp_bids = params_.warp_bids;
    plan_ = cbba::solve(
        spec_.num_agents, view.task_count(),
        [&view](int agent, std::span<const int> path) { return view.path_score(agent, path); },
        cbba::CommGraph::make(params_.graph, spec_.num_agents), options);
  }

  EnvSpec spec_;
  cbba::LearnerParams params_;
  const TaskUtilityView* task_env_ = nullptr;
  cbba::Result plan_;
};

AlgorithmInfo cbba_info() {
  AlgorithmInfo info;
  info.name = "cbba";
  info.description = "consensus-based bundle algorithm (Choi, Brunet & How, 2009); full information, no learning";
  info.params = cbba::cbba_parameters().schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
    return std::make_unique<CbbaLearner>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(cbba_info);

}  // namespace marl::algorithms
