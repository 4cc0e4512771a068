#pragma once
// The uavbs trace records of scenarios/uavbs/MODEL.md section 10, shared by `marl rollout`
// (one record per JSON Lines line) and by UavbsEnv::trace_record_json (the trainer's
// <run>/eval_trace.json, read by scripts/plot.py for the trajectory and action-timeline figures).
//
// Beyond section 10, the reset record also lists the users' positions ("users") and every slot
// record decodes the joint action ("decoded"): per agent {"mode": "move", "move": "hover" | "+x" |
// "-x" | "+y" | "-y" | "+z" | "-z"} or {"mode": "associate", "user": i}.

#include <nlohmann/json.hpp>

namespace marl::uavbs {

class UavbsEnv;

// One per-agent action index decoded (see the header comment).
nlohmann::ordered_json decode_action(int action);

// The record after reset(): {"reset": true, "positions", "energy_j", "masks", "users"}.
nlohmann::ordered_json reset_record(const UavbsEnv& env);

// The record of the latest slot: {"t", "actions", "decoded", "requests", "served", "positions",
// "energy_j", "rewards", "reward_terms", "masks", "terminated", "truncated"}; t = step_index() - 1.
nlohmann::ordered_json slot_record(const UavbsEnv& env);

}  // namespace marl::uavbs
