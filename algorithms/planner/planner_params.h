#pragma once
// The [algo] parameters of `planner`, bound to the members they fill
// (framework/config/bound_schema.h), and what every planner learner shares (PlannerLearnerBase).
// The generic learner (planner_learner.cc) and the adapters registered beside a scenario build on
// both.

#include <cstdint>

#include "algorithms/planner/joint_search.h"
#include "framework/config/bound_schema.h"
#include "framework/core/archive.h"
#include "framework/core/learner.h"

namespace marl::planner {

struct LearnerParams {
  int top_k = 4;
  std::int64_t max_nodes = 0;
};

inline const config::BoundSchema<LearnerParams>& planner_parameters() {
  using C = LearnerParams;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    s.bind("top_k", &C::top_k, "K: candidates per agent in the exhaustive joint search").range(1, 64);
    s.bind("max_nodes", &C::max_nodes, "search nodes per step before taking the best so far (0: no limit)").at_least(0);
    return s;
  }();
  return bound;
}

// A planner learner: its parameters, the last search's diagnostics, and no state to save (it
// plans anew every step).
class PlannerLearnerBase : public Learner {
 public:
  PlannerLearnerBase(const EnvSpec& spec, const config::Params& params)
      : spec_(spec), params_(planner_parameters().make(params)) {}

  Stats diagnostics() const override {
    return {{"planner_nodes", static_cast<double>(last_.nodes)}, {"planner_complete", last_.complete ? 1.0 : 0.0}};
  }
  void save(BinaryWriter& out) const override { out.write_tag("planner"); }
  void load(BinaryReader& in) override { in.expect_tag("planner"); }

 protected:
  EnvSpec spec_;
  LearnerParams params_;
  SearchResult last_;
};

}  // namespace marl::planner
