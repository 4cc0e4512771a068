#pragma once
// CBBA's uavbs adapter (see cbba_uavbs.cc).

#include <memory>

#include "framework/config/params.h"
#include "framework/core/learner.h"

namespace marl::cbba {

std::unique_ptr<Learner> make_uavbs_cbba(const EnvSpec& spec, const config::Params& params);

}  // namespace marl::cbba
