// The centralised full-information planner on uavbs. Each slot: every flying UAV's candidates
// are its top-K unserved users with SNR >= the threshold (by SNR); the exhaustive joint search
// finds the association that serves the most users under the joint SINR rule (every requested
// link meets the threshold with the others as interferers; ties: the higher sum of
// log2(1 + SINR)); the UAVs left without a user move one grid step toward the position of their
// region that opens the most unserved users to them (ties: the higher best SNR), or hover there.
// It needs the flat action space, or the dual space with hover allowed in association mode, so
// that it can keep a UAV from requesting.

#include <cmath>
#include <limits>

#include "algorithms/planner/joint_search.h"
#include "algorithms/planner/planner_params.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "scenarios/uavbs/baselines/region_snr_table.h"
#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs::baselines {
namespace {

class UavbsPlanner final : public planner::PlannerLearnerBase {
 public:
  UavbsPlanner(const EnvSpec& spec, const config::Params& params)
      : PlannerLearnerBase(spec, params) {}

  void attach(const MultiAgentEnv& env) override {
    env_ = dynamic_cast<const uavbs::UavbsEnv*>(&env);
    if (!env_) throw Error("planner: the uavbs adapter needs the uavbs scenario, got '" + env.spec().name + "'");
    const auto& config = env_->config();
    if (config.action_space == uavbs::ActionSpace::dual && !config.allow_hover_in_association)
      throw Error("planner: on uavbs it needs action_space = \"flat\", or the dual space with "
                  "dual.allow_hover_in_association = true (it must be able to keep a UAV from requesting)");
  }

  void act(const StepView& view, ActMode, Rng&, std::span<int> actions) override {
    if (!env_) throw Error("planner: act() before attach()");
    if (!table_.built_for(*env_)) table_.build(*env_);
    const int M = env_->uav_count(), N = env_->user_count();
    const double threshold = env_->sinr_threshold_db();
    std::vector<std::vector<planner::Candidate>> candidates(M);
    std::vector<double> scores(N);
    for (int m = 0; m < M; ++m) {
      if (env_->grounded()[m]) continue;
      for (int n = 0; n < N; ++n)
        scores[n] = env_->is_candidate(m, n) ? std::log2(1.0 + std::pow(10.0, env_->snr_db(m, n) / 10.0))
                                             : -std::numeric_limits<double>::infinity();
      candidates[m] = planner::top_k(scores, params_.top_k, -std::numeric_limits<double>::infinity());
    }
    std::vector<uavbs::Link> links;
    const planner::JointEvaluator evaluate = [&](std::span<const int> assignment) -> std::optional<double> {
      links.clear();
      for (int m = 0; m < M; ++m)
        if (assignment[m] != planner::kNone) links.push_back({m, assignment[m]});
      double total = 0.0;
      const auto sinr = joint_sinr_db(*env_, links);
      for (double s : sinr) {
        if (s < threshold) return std::nullopt;
        total += std::log2(1.0 + std::pow(10.0, s / 10.0));
      }
      return total;
    };
    planner::SearchOptions options;
    options.monotone = true;            // a further link only adds interference
    options.scores_are_bounds = true;   // SINR <= SNR
    options.max_nodes = params_.max_nodes;
    last_ = planner::search_joint_association(candidates, evaluate, options);
    for (int m = 0; m < M; ++m) {
      const auto mask = view.mask(m);
      if (last_.assignment[m] != planner::kNone) {
        actions[m] = uavbs::kMoveActionCount + last_.assignment[m];
        continue;
      }
      const int move = step_toward(env_->uav_grid_indices()[m], table_.most_users_point(*env_, m));
      actions[m] = mask[move] ? move : uavbs::kHover;
      if (!mask[actions[m]]) throw Error("planner: UAV " + std::to_string(m) + " can neither move nor hover");
    }
  }

 private:
  const uavbs::UavbsEnv* env_ = nullptr;
  RegionSnrTable table_;
};

AdapterInfo planner_on_uavbs_info() {
  AdapterInfo info;
  info.algorithm = "planner";
  info.scenario = "uavbs";
  info.description = "each slot, the joint association of the UAVs' top-K users that serves the most under the SINR rule";
  info.make = [](const EnvSpec& spec, const config::Params& params, const LearnerContext&) -> std::unique_ptr<Learner> {
    return std::make_unique<UavbsPlanner>(spec, params);
  };
  return info;
}

}  // namespace

MARL_REGISTER_ADAPTER(planner_on_uavbs_info);

}  // namespace marl::uavbs::baselines
