#include "scenarios/uavbs/trace.h"

#include <cmath>
#include <vector>

#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs {

using json = nlohmann::ordered_json;  // keys in the order of the spec's trace format

json decode_action(int action) {
  if (action >= 0 && action < kMoveActionCount) return json{{"mode", "move"}, {"move", kMoveActionNames[action]}};
  return json{{"mode", "associate"}, {"user", action - kMoveActionCount}};
}

namespace {

json point_json(const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); }

json number_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

// Masks list the first 7 + N actions (the padding slots beyond the user count are omitted).
json masks_json(const UavbsEnv& env) {
  json masks = json::array();
  const int A = env.spec().num_actions, shown = kMoveActionCount + env.user_count();
  for (int m = 0; m < env.uav_count(); ++m) {
    json row = json::array();
    for (int a = 0; a < shown; ++a) row.push_back(static_cast<int>(env.action_masks()[m * A + a]));
    masks.push_back(row);
  }
  return masks;
}

json positions_json(std::span<const Vec3> positions) {
  json out = json::array();
  for (const Vec3& p : positions) out.push_back(point_json(p));
  return out;
}

}  // namespace

json reset_record(const UavbsEnv& env) {
  return json{{"reset", true},
              {"positions", positions_json(env.uav_positions_m())},
              {"energy_j", std::vector<double>(env.energy_j().begin(), env.energy_j().end())},
              {"masks", masks_json(env)},
              {"users", positions_json(env.user_positions_m())}};
}

json slot_record(const UavbsEnv& env) {
  json requests = json::array();
  for (const Request& r : env.last_requests())
    requests.push_back({{"uav", r.uav}, {"user", r.user}, {"sinr_db", number_or_null(r.sinr_db)}, {"success", r.success}});
  json terms{{"individual", json::array()}, {"common", json::array()}, {"zeta1", json::array()},
             {"zeta2", json::array()}, {"energy", json::array()}};
  for (const RewardTerms& t : env.last_reward_terms()) {
    terms["individual"].push_back(t.individual);
    terms["common"].push_back(t.common);
    terms["zeta1"].push_back(t.zeta1);
    terms["zeta2"].push_back(t.zeta2);
    terms["energy"].push_back(t.energy);
  }
  json rewards = json::array();
  for (float r : env.last_rewards()) rewards.push_back(static_cast<double>(r));
  json decoded = json::array();
  for (int action : env.last_actions()) decoded.push_back(decode_action(action));
  return json{{"t", env.step_index() - 1},
              {"actions", std::vector<int>(env.last_actions().begin(), env.last_actions().end())},
              {"decoded", decoded},
              {"requests", requests},
              {"served", std::vector<int>(env.last_served().begin(), env.last_served().end())},
              {"positions", positions_json(env.uav_positions_m())},
              {"energy_j", std::vector<double>(env.energy_j().begin(), env.energy_j().end())},
              {"rewards", rewards},
              {"reward_terms", terms},
              {"masks", masks_json(env)},
              {"terminated", env.terminated()},
              {"truncated", env.truncated()}};
}

std::string UavbsEnv::trace_record_json() const {
  return (step_ == 0 ? reset_record(*this) : slot_record(*this)).dump();
}

}  // namespace marl::uavbs
