#pragma once
// The [algo] parameters of `cbba`, bound to the members they fill (framework/config/bound_schema.h).
// The generic learner (cbba_learner.cc) and the adapters registered beside a scenario read them
// through cbba_parameters().make(params).

#include <optional>

#include "algorithms/cbba/cbba.h"
#include "framework/config/bound_schema.h"

namespace marl::cbba {

struct LearnerParams {
  GraphKind graph = GraphKind::Full;
  int max_rounds = 1000;
  std::optional<int> bundle_size;  // "auto": the scenario's L
  bool warp_bids = false;
};

inline const config::BoundSchema<LearnerParams>& cbba_parameters() {
  using C = LearnerParams;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    s.bind_choice("graph", &C::graph, {{"full", GraphKind::Full}, {"ring", GraphKind::Ring}, {"line", GraphKind::Line}},
                  "communication graph of the consensus phase");
    s.bind("max_rounds", &C::max_rounds, "round limit of CBBA (one round: bundle construction, then one exchange)")
        .at_least(1);
    s.bind("bundle_size", &C::bundle_size, "L, the most tasks per bundle (\"auto\": the scenario's)").at_least(1);
    s.bind("warp_bids", &C::warp_bids,
           "cap each bid by the agent's previous bid (Johnson et al., 2012), for scores without DMG");
    return s;
  }();
  return bound;
}

}  // namespace marl::cbba
