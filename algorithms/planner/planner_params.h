#pragma once
// The [algo] parameters of `planner`, bound to the members they fill
// (framework/config/bound_schema.h). The generic learner (planner_learner.cc) and the adapters
// registered beside a scenario read them through planner_parameters().make(params).

#include <cstdint>

#include "framework/config/bound_schema.h"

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

}  // namespace marl::planner
