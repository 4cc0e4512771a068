#include "scenarios/uavbs/uavbs_inputs.h"

#include <cmath>
#include <cstdint>
#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "framework/core/error.h"

namespace marl::uavbs {
namespace {

using json = nlohmann::ordered_json;

json point_json(const Vec3& p) { return json::array({p.x(), p.y(), p.z()}); }

json number_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }

struct LineError {
  std::string text;
};

Vec3 read_point(const json& object, const char* key) {
  if (!object.contains(key)) throw LineError{fmt::format("missing \"{}\"", key)};
  const json& value = object.at(key);
  if (!value.is_array() || value.size() != 3)
    throw LineError{fmt::format("\"{}\" must be an array [x, y, z] of 3 numbers", key)};
  Vec3 p;
  for (int i = 0; i < 3; ++i) {
    if (!value[i].is_number()) throw LineError{fmt::format("\"{}\"[{}] is not a number", key, i)};
    p[i] = value[i].get<double>();
    if (!std::isfinite(p[i])) throw LineError{fmt::format("\"{}\"[{}] is not finite", key, i)};
  }
  return p;
}

void check_pair(const Building& building, const Vec3& user, const Vec3& uav) {
  if (!strictly_inside(building, user))
    throw LineError{fmt::format("user [{}, {}, {}] is not strictly inside the building [0, {}] x [0, {}] x [0, {}]",
                                user.x(), user.y(), user.z(), building.size_m.x(), building.size_m.y(),
                                building.size_m.z())};
  const bool outside = uav.x() < 0 || uav.y() < 0 || uav.z() < 0 || uav.x() > building.size_m.x() ||
                       uav.y() > building.size_m.y() || uav.z() > building.size_m.z();
  if (!outside)
    throw LineError{fmt::format("uav [{}, {}, {}] is not outside the building", uav.x(), uav.y(), uav.z())};
}

json answer(const UavbsConfig& config, const PathLossModel& model, const json& input) {
  if (!input.is_object()) throw LineError{"expected a JSON object"};
  const Building& building = config.building;
  const ChannelParams& channel = config.channel;
  if (input.contains("links")) {
    const json& links = input.at("links");
    if (!links.is_array() || links.empty()) throw LineError{"\"links\" must be a non-empty array"};
    // Identical positions are the same UAV (or user): eq. 17 excludes the same UAV's links.
    std::vector<Vec3> uavs, users;
    std::vector<Link> link_list;
    auto index_of = [](std::vector<Vec3>& list, const Vec3& p) {
      for (std::size_t i = 0; i < list.size(); ++i)
        if (list[i] == p) return static_cast<int>(i);
      list.push_back(p);
      return static_cast<int>(list.size() - 1);
    };
    for (std::size_t i = 0; i < links.size(); ++i) {
      if (!links[i].is_object()) throw LineError{fmt::format("links[{}] must be an object {{\"uav\", \"user\"}}", i)};
      try {
        const Vec3 uav = read_point(links[i], "uav");
        const Vec3 user = read_point(links[i], "user");
        check_pair(building, user, uav);
        link_list.push_back({index_of(uavs, uav), index_of(users, user)});
      } catch (const LineError& error) {
        throw LineError{fmt::format("links[{}]: {}", i, error.text)};
      }
    }
    std::vector<double> received(uavs.size() * users.size());
    for (std::size_t m = 0; m < uavs.size(); ++m)
      for (std::size_t n = 0; n < users.size(); ++n)
        received[m * users.size() + n] = dbm_to_mw(channel.user_tx_dbm - model.path_loss_db(users[n], uavs[m]));
    std::vector<double> sinr(link_list.size());
    link_sinr_db(ReceivedPowerView(received, uavs.size(), users.size()), link_list, dbm_to_mw(channel.noise_dbm),
                 sinr);
    json out{{"sinr_db", json::array()}, {"mcs", json::array()}, {"rate_mbps", json::array()}};
    for (double s : sinr) {
      const McsEntry* mcs = mcs_for_sinr(s);
      out["sinr_db"].push_back(number_or_null(s));
      out["mcs"].push_back(mcs ? json(mcs->index) : json(nullptr));
      out["rate_mbps"].push_back(data_rate_bps(mcs, channel.bandwidth_mhz * 1e6) * 1e-6);
    }
    return out;
  }
  if (input.contains("user") || input.contains("uav")) {
    const Vec3 user = read_point(input, "user");
    const Vec3 uav = read_point(input, "uav");
    check_pair(building, user, uav);
    const PathLossComponents c = model.components(user, uav);
    return json{{"pl_db", c.pl_db},         {"pl_b_db", c.pl_b_db},     {"pl_wall_db", c.pl_wall_db},
                {"pl_in_db", c.pl_in_db},   {"pl_floor_db", c.pl_floor_db},
                {"pl_interior_walls_db", c.pl_interior_walls_db}, {"interior_walls", c.interior_walls_crossed},
                {"n_floor", c.n_floor},     {"theta_rad", c.theta_rad}, {"d_out_m", c.d_out_m},
                {"d_in_m", c.d_in_m},       {"p_int", point_json(c.p_int_m)},
                {"snr_db", channel.user_tx_dbm - c.pl_db - channel.noise_dbm}};
  }
  if (input.contains("speed_mps")) {
    const json& v = input.at("speed_mps");
    if (!v.is_number() || !std::isfinite(v.get<double>()) || v.get<double>() < 0)
      throw LineError{"\"speed_mps\" must be a non-negative number"};
    return json{{"hover_w", hover_power_w(config.rotorcraft)},
                {"propulsion_w", propulsion_power_w(config.rotorcraft, v.get<double>())}};
  }
  throw LineError{"expected one of {\"user\", \"uav\"}, {\"links\"} or {\"speed_mps\"}"};
}

}  // namespace

Prober::Prober(UavbsConfig config)
    : config_(std::move(config)), model_(make_path_loss_model(config_.building, config_.channel)) {}

Prober::~Prober() = default;

Prober::Answer Prober::answer_line(const std::string& line, int number) const {
  json out;
  try {
    out = answer(config_, *model_, json::parse(line));
  } catch (const json::exception& error) {
    // parse_error, or out_of_range for a number beyond a double (1e999).
    out = json{{"error", fmt::format("line {}: malformed JSON: {}", number, error.what())}, {"line", number}};
  } catch (const LineError& error) {
    out = json{{"error", fmt::format("line {}: {}", number, error.text)}, {"line", number}};
  } catch (const Error& error) {
    out = json{{"error", fmt::format("line {}: {}", number, error.what())}, {"line", number}};
  }
  // A parse error quotes the bytes it read, which need not be UTF-8: replace those (U+FFFD)
  // instead of throwing, so every answer is one line of valid JSON.
  return {out.dump(-1, ' ', false, json::error_handler_t::replace), out.contains("error")};
}

std::vector<int> read_rollout_actions(const std::string& line, const std::string& where, const UavbsEnv& env) {
  const int M = env.uav_count(), A = env.spec().num_actions;
  json parsed;
  try {
    parsed = json::parse(line);
  } catch (const json::exception& error) {  // parse_error, or out_of_range for 1e999
    throw Error(fmt::format("{}: malformed JSON: {}", where, error.what()));
  }
  if (!parsed.is_array() || static_cast<int>(parsed.size()) != M)
    throw Error(fmt::format("{}: expected a JSON array of {} action indices (one per agent)", where, M));
  std::vector<int> actions(M);
  for (int m = 0; m < M; ++m) {
    const json& item = parsed[m];
    if (!item.is_number_integer()) throw Error(fmt::format("{}, agent {}: the action must be an integer", where, m));
    // Compared in 64 bits: a narrowing get<int>() would wrap 4294967297 to a legal 1.
    const bool in_range = item.is_number_unsigned() ? item.get<std::uint64_t>() < static_cast<std::uint64_t>(A)
                                                    : item.get<std::int64_t>() >= 0 && item.get<std::int64_t>() < A;
    if (!in_range) throw Error(fmt::format("{}, agent {}: action {} is outside [0, {})", where, m, item.dump(), A));
    const int a = static_cast<int>(item.get<std::int64_t>());
    if (!env.action_masks()[m * A + a]) {
      std::string legal;
      for (int b = 0; b < A; ++b)
        if (env.action_masks()[m * A + b]) {
          if (!legal.empty()) legal += ',';
          legal += std::to_string(b);
        }
      throw Error(fmt::format("{}, agent {}: action {} is masked (legal: {})", where, m, a, legal));
    }
    actions[m] = a;
  }
  return actions;
}

}  // namespace marl::uavbs
