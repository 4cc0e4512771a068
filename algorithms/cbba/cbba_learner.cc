// The `cbba` algorithm: the consensus-based bundle algorithm as a non-learning baseline that runs
// through the trainer like any learner (update() does nothing). It reaches the scenario's
// full-information view through Learner::attach. Scenarios: task_allocation, uavbs (cbba_uavbs.cc).

#include <algorithm>

#include "algorithms/cbba/cbba.h"
#ifdef MARL_WITH_UAVBS
#include "algorithms/cbba/cbba_uavbs.h"
#endif
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "scenarios/task_allocation/task_allocation.h"

namespace marl::algorithms {
namespace {

const config::Schema& cbba_schema() {
  using namespace config;
  static const Schema schema = {
      param_string("graph", "full", "communication graph of the consensus phase").one_of({"full", "ring", "line"}),
      param_int("max_rounds", 1000, "round limit of CBBA (one round: bundle construction, then one exchange)")
          .at_least(1),
      param_int_or_auto("bundle_size", "L, the most tasks per bundle (\"auto\": the scenario's)").at_least(1),
      param_bool("warp_bids", false,
                 "cap each bid by the agent's previous bid (Johnson et al., 2012), for scores without DMG"),
  };
  return schema;
}

class CbbaLearner final : public Learner {
 public:
  CbbaLearner(const EnvSpec& spec, const config::Params& params)
      : spec_(spec),
        graph_(cbba::parse_graph_kind(params.get_string("graph"))),
        max_rounds_(static_cast<int>(params.get_int("max_rounds"))),
        bundle_size_(params.get_int_or_auto("bundle_size", 0)),
        warp_bids_(params.get_bool("warp_bids")) {}

  void attach(const MultiAgentEnv& env) override {
    task_env_ = dynamic_cast<const scenarios::TaskAllocationEnv*>(&env);
    if (!task_env_)
      throw Error("cbba: scenario '" + env.spec().name +
                  "' exposes no full-information view for CBBA (supported: task_allocation)");
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!task_env_) throw Error("cbba: act() before attach(): the trainer attaches the environment first");
    if (view.step == 0) plan();
    const int none = task_env_->none_action();
    for (int agent = 0; agent < spec_.num_agents; ++agent) {
      const auto& bundle = plan_.bundles[agent];
      int action = view.step < static_cast<int>(bundle.size()) ? bundle[view.step] : none;
      if (!view.action_masks[static_cast<std::size_t>(agent) * spec_.num_actions + action]) action = none;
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
    const auto& instance = task_env_->instance();
    cbba::Options options;
    options.bundle_size = bundle_size_ > 0 ? static_cast<int>(std::min<std::int64_t>(bundle_size_, instance.bundle_size))
                                           : instance.bundle_size;
    options.max_rounds = max_rounds_;
    options.warp_bids = warp_bids_;
    plan_ = cbba::solve(
        instance.agents, instance.tasks,
        [&instance](int agent, std::span<const int> path) { return instance.path_score(agent, path); },
        cbba::CommGraph::make(graph_, instance.agents), options);
  }

  EnvSpec spec_;
  cbba::GraphKind graph_;
  int max_rounds_;
  std::int64_t bundle_size_;
  bool warp_bids_;
  const scenarios::TaskAllocationEnv* task_env_ = nullptr;
  cbba::Result plan_;
};

AlgorithmInfo cbba_info() {
  AlgorithmInfo info;
  info.name = "cbba";
  info.description = "consensus-based bundle algorithm (Choi, Brunet & How, 2009); full information, no learning";
  info.params = cbba_schema();
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
#ifdef MARL_WITH_UAVBS
    if (spec.name == "uavbs") return cbba::make_uavbs_cbba(spec, params);
#endif
    if (spec.name != "task_allocation")
      throw Error("cbba: no adapter for scenario '" + spec.name + "' (supported: task_allocation, uavbs)");
    return std::make_unique<CbbaLearner>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ALGORITHM(cbba_info);

}  // namespace marl::algorithms
