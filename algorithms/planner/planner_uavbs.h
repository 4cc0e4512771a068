#pragma once
// The planner's uavbs adapter (see planner_uavbs.cc).

#include <memory>

#include "framework/config/params.h"
#include "framework/core/learner.h"

namespace marl::planner {

std::unique_ptr<Learner> make_uavbs_planner(const EnvSpec& spec, const config::Params& params);

}  // namespace marl::planner
