#include "scenarios/uavbs/uavbs_params.h"

#include <filesystem>
#include <fmt/format.h>

#include "framework/core/error.h"
#include "scenarios/uavbs/layout_file.h"

// 3-vectors ([x, y, z]) and lists of them ([[x, y, z], ...]) as config values.
namespace marl::config {

template <>
struct ParamTraits<uavbs::Vec3> {
  static ParamSpec declare(std::string key, const uavbs::Vec3& value, std::string help) {
    return param_real_list(std::move(key), {value.x(), value.y(), value.z()}, std::move(help)).with_length(3);
  }
  static uavbs::Vec3 read(const Params& params, const std::string& key) {
    const auto v = params.get_real_list(key);
    return uavbs::Vec3(v[0], v[1], v[2]);
  }
};

template <>
struct ParamTraits<std::vector<uavbs::Vec3>> {
  static ParamSpec declare(std::string key, const std::vector<uavbs::Vec3>& value, std::string help) {
    std::vector<std::vector<double>> rows;
    for (const auto& v : value) rows.push_back({v.x(), v.y(), v.z()});
    return param_real_matrix(std::move(key), rows, std::move(help)).with_length(3);
  }
  static std::vector<uavbs::Vec3> read(const Params& params, const std::string& key) {
    std::vector<uavbs::Vec3> result;
    for (const auto& row : params.get_real_matrix(key)) result.emplace_back(row[0], row[1], row[2]);
    return result;
  }
};

}  // namespace marl::config

namespace marl::uavbs {

namespace {

// mcs.h's named thresholds: "the named thresholds of Table III: -4.4 (qpsk, MCS 1), 4.2 (16qam,
// MCS 5), 10.0 (64qam, MCS 11)".
std::string named_sinr_thresholds_text() {
  std::string named;
  for (const NamedSinrThreshold& threshold : named_sinr_thresholds())
    named += fmt::format("{}{:.1f} ({}, MCS {})", named.empty() ? "" : ", ", threshold.sinr_db(), threshold.name,
                         threshold.mcs_index);
  return "the named thresholds of Table III: " + named;
}

// channel.sinr_threshold_db's help.
std::string sinr_threshold_help() {
  return "association threshold Gamma (dB), constraint C3; " + named_sinr_thresholds_text();
}

// Runs a validator of several keys. Its problems name the key they are about ("uav.z_max_m: must
// be >= ..."): the error then points at where that key was set; `key` is for the others.
template <typename Body>
void guard(const config::Params& params, const std::string& key, Body&& body) {
  try {
    body();
  } catch (const Error& error) {
    const std::string text = error.what();
    const std::size_t colon = text.find(": ");
    if (colon != std::string::npos && colon > 0) {
      const std::string named = text.substr(0, colon);
      bool declared = false;
      try {
        params.origin(named);
        declared = true;
      } catch (const Error&) {
      }
      if (declared) params.fail(named, text.substr(colon + 2));
    }
    params.fail(key, text);
  }
}

std::string vec_text(const Vec3& v) { return fmt::format("[{}, {}, {}]", v.x(), v.y(), v.z()); }

// A relative layout file is looked up beside the config file that set it, then from the
// working directory.
std::string resolve_layout_path(const config::Params& params, const std::string& path) {
  namespace fs = std::filesystem;
  if (path.empty() || fs::path(path).is_absolute()) return path;
  const config::Origin& origin = params.origin("users.layout_file");
  if (origin.source != "default" && origin.source != "--set" && !origin.source.empty()) {
    const fs::path beside = fs::path(origin.source).parent_path() / path;
    if (fs::exists(beside)) return beside.string();
  }
  return path;
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Parameters: one line each, bound to the UavbsConfig member it fills, whose initial value is its
// default (framework/config/bound_schema.h). scenarios/uavbs/MODEL.md explains each one.

const config::BoundSchema<UavbsConfig>& uavbs_parameters() {
  using C = UavbsConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    // building
    s.bind("building.size_m", [](C& c) -> auto& { return c.building.size_m; }, "building box [xb, yb, zb] in metres")
        .above(0);
    s.bind("building.floors", [](C& c) -> auto& { return c.building.floors; },
           "number of floors (floor height = zb / floors)")
        .range(1, 1000);
    config::BoundSchema<InteriorWall> wall;
    wall.bind_choice("axis", &InteriorWall::axis, {{"x", WallAxis::x}, {"y", WallAxis::y}},
                     "the plane of the wall: \"x\" (x = at_m) or \"y\" (y = at_m)");
    wall.bind("at_m", &InteriorWall::at_m, "the wall's coordinate on its axis (m)");
    wall.bind("from_m", &InteriorWall::from_m, "extent along the other horizontal axis: start (m)");
    wall.bind("to_m", &InteriorWall::to_m, "extent along the other horizontal axis: end (m)");
    wall.bind("z_from_m", &InteriorWall::z_from_m, "vertical extent: bottom (m)");
    wall.bind("z_to_m", &InteriorWall::z_to_m, "vertical extent: top (m)");
    s.bind_table_list("building.walls", [](C& c) -> auto& { return c.building.walls; }, wall,
                      "interior walls ([[building.walls]]), each adds channel.interior_wall_loss_db");
    // users
    s.bind("users.count", [](C& c) -> auto& { return c.users.count; },
           "number of indoor users N (a layout file gives its own count)")
        .range(1, 100000);
    s.bind("users.max_count", &C::max_users, "N_max: user slots of the observation and the action space")
        .range(1, 100000);
    s.bind("users.count_range", &C::count_range,
           "[lo, hi]: each per-episode layout draws N uniformly from lo..hi in place of users.count (users.layout = "
           "\"per_episode\", at most users.max_count); []: users.count in every episode")
        .at_least(1);
    s.bind("users.margin_m", [](C& c) -> auto& { return c.users.margin_m; }, "distance of users from the outer walls (m)")
        .above(0);
    s.bind("users.height_m", [](C& c) -> auto& { return c.users.height_m; }, "user height above its floor (m)").above(0);
    s.bind_choice("users.layout", &C::layout, {{"fixed", LayoutMode::fixed}, {"per_episode", LayoutMode::per_episode}},
                  "\"fixed\": one layout from the run seed for every episode; \"per_episode\": from each reset seed");
    s.bind("users.layout_file", &C::layout_file,
           "CSV of users (header x,y,z, one user per row); \"\": drawn at random");
    // uav
    s.bind("uav.count", &C::uav_count, "number of UAV-BSs M (one per side: east, north, west, south)").range(1, 4);
    s.bind("uav.grid_step_m", [](C& c) -> auto& { return c.region.grid_step_m; },
           "grid step g of the operational regions and of one move (m)")
        .above(0);
    s.bind("uav.min_offset_m", [](C& c) -> auto& { return c.region.min_offset_m; },
           "closest distance of a UAV to its facade (m)")
        .above(0);
    s.bind("uav.max_offset_m", [](C& c) -> auto& { return c.region.max_offset_m; },
           "farthest distance of a UAV from its facade (m)")
        .above(0);
    s.bind("uav.z_min_m", [](C& c) -> auto& { return c.region.z_min_m; }, "lowest UAV height (m)").at_least(0);
    s.bind("uav.z_max_m", [](C& c) -> auto& { return c.region.z_max_m; }, "highest UAV height (m)").at_least(0);
    s.bind("uav.start_offset_m", [](C& c) -> auto& { return c.region.start_offset_m; },
           "distance from the facade of the start positions (the paper's h)")
        .above(0);
    s.bind("uav.start_positions", &C::start_positions_m,
           "start positions [[x, y, z], ...], one per UAV in side order; []: drawn with the layout");
    s.bind("uav.battery_mah", &C::battery_mah, "battery capacity (mAh); 0: every UAV is grounded from the start")
        .at_least(0);
    s.bind("uav.battery_v", &C::battery_v, "battery voltage (V)").above(0);
    s.bind("uav.mask_out_of_region", &C::mask_out_of_region, "mask moves leaving the region (default: stay and pay zeta1)");
    s.bind("uav.speed_mps", &C::speed_mps, "flight speed V (m/s) of the propulsion power").above(0);
    // channel
    const auto channel = [](auto member) {
      return [member](C& c) -> auto& { return c.channel.*member; };
    };
    s.bind("channel.carrier_ghz", channel(&ChannelParams::carrier_ghz), "carrier frequency f (GHz), eq. 3").above(0);
    s.bind("channel.g1", channel(&ChannelParams::g1), "g1 (dB), eqs. 4-5").at_least(0);
    s.bind("channel.g2", channel(&ChannelParams::g2), "g2 (dB), eqs. 4-5").at_least(0);
    s.bind("channel.g3", channel(&ChannelParams::g3), "g3 (dB per indoor metre), eq. 6").at_least(0);
    s.bind("channel.interior_wall_loss_db", channel(&ChannelParams::interior_wall_loss_db),
           "loss per interior wall crossed (dB)")
        .at_least(0);
    s.bind("channel.user_tx_dbm", channel(&ChannelParams::user_tx_dbm), "user transmit power P_I (dBm)").range(-100, 100);
    s.bind("channel.noise_dbm", channel(&ChannelParams::noise_dbm), "noise power sigma^2 (dBm)").range(-300, 100);
    s.bind("channel.bandwidth_mhz", channel(&ChannelParams::bandwidth_mhz), "bandwidth (MHz)").above(0);
    s.bind("channel.sinr_threshold_db", &C::sinr_threshold_db, sinr_threshold_help()).range(-100, 100);
    // The named threshold key of earlier versions: run folders of theirs wrote it empty.
    s.declare(config::param_string("channel.sinr_threshold", "", "")
                  .retired("set channel.sinr_threshold_db instead; " + named_sinr_thresholds_text()));
    s.bind("channel.sensing_snr_db", &C::sensing_snr_db, "a UAV observes an unserved user whose SNR is at least this (dB)")
        .range(-100, 100);
    s.bind_choice("channel.floor_loss", channel(&ChannelParams::floor_loss),
                  {{"paper", FloorLossModel::paper}, {"winner_a1", FloorLossModel::winner_a1}},
                  "floor penetration: \"paper\" (eq. 5) or \"winner_a1\"");
    // energy
    s.bind_choice("energy.move_model", &C::move_model,
                  {{"paper", MoveEnergyModel::paper}, {"physical", MoveEnergyModel::physical}},
                  "\"paper\": P_p(V) for the whole slot of a move; \"physical\": P_p for g / V, P_h for the rest");
    const auto rotor = [](auto member) {
      return [member](C& c) -> auto& { return c.rotorcraft.*member; };
    };
    s.bind("energy.profile_drag_coefficient", rotor(&RotorcraftParams::profile_drag_coefficient), "delta (Table IV)")
        .above(0);
    s.bind("energy.air_density_kg_m3", rotor(&RotorcraftParams::air_density_kg_m3), "rho (Table IV)").above(0);
    s.bind("energy.rotor_solidity", rotor(&RotorcraftParams::rotor_solidity), "s (Table IV)").above(0);
    s.bind("energy.rotor_disc_area_m2", rotor(&RotorcraftParams::rotor_disc_area_m2), "A (Table IV)").above(0);
    s.bind("energy.blade_angular_velocity_rad_s", rotor(&RotorcraftParams::blade_angular_velocity_rad_s),
           "Omega (Table IV)")
        .above(0);
    s.bind("energy.rotor_radius_m", rotor(&RotorcraftParams::rotor_radius_m), "R (Table IV)").above(0);
    s.bind("energy.tip_speed_m_s", rotor(&RotorcraftParams::tip_speed_m_s), "V_tip (Table IV)").above(0);
    s.bind("energy.fuselage_drag_ratio", rotor(&RotorcraftParams::fuselage_drag_ratio), "d0 (Table IV)").above(0);
    s.bind("energy.mean_induced_velocity_m_s", rotor(&RotorcraftParams::mean_induced_velocity_m_s), "V_i (Table IV)")
        .above(0);
    s.bind("energy.induced_power_correction", rotor(&RotorcraftParams::induced_power_correction), "k (Table IV)")
        .at_least(0);
    s.bind("energy.mass_kg", rotor(&RotorcraftParams::mass_kg), "aircraft mass (kg; W = mass * 9.80665 N)").above(0);
    // episode
    s.bind("episode.max_steps", &C::max_steps, "horizon T (slots)").range(1, 1000000);
    s.bind("episode.slot_s", &C::slot_s, "slot length delta_t (s)").above(0);
    // actions, association
    s.bind_choice("action_space", &C::action_space, {{"dual", ActionSpace::dual}, {"flat", ActionSpace::flat}},
                  "\"dual\": the paper's dual-mode masks; \"flat\": everything, zeta2 for wrong modes");
    s.bind("dual.allow_hover_in_association", &C::allow_hover_in_association,
           "dual space: also allow hover in association mode");
    s.bind_choice("dual.association_mode", &C::mode_rule,
                  {{"per_uav", AssociationModeRule::per_uav}, {"all_uavs", AssociationModeRule::all_uavs}},
                  "dual space: \"per_uav\": each UAV with a candidate associates; \"all_uavs\": all flying UAVs "
                  "associate when each has a candidate, else all move (the paper's Section III)");
    s.bind("dual.repeat_failed_requests", &C::repeat_failed_requests,
           "dual space: false masks the users a UAV requested without serving since it last served or moved (until "
           "they cover its candidate set)");
    s.bind_choice("association.rule", &C::association,
                  {{"joint", AssociationRule::joint}, {"per_link", AssociationRule::per_link}},
                  "\"joint\": all requests succeed or none (C3); \"per_link\"");
    // reward
    s.bind_choice("reward.shaping", &C::shaping, {{"paper", RewardShaping::paper}, {"potential", RewardShaping::potential}},
                  "\"paper\": r_m = max observed D (eq. 31); \"potential\": gamma Phi(s') - Phi(s)");
    s.bind("reward.w", &C::w, "weights w1..w5 of eq. 33");
    s.bind("reward.zeta1", &C::zeta1, "value of the out-of-region term (weighted by w3)").at_least(0);
    s.bind("reward.zeta2", &C::zeta2, "value of the wrong-mode term (weighted by w4, flat space)").at_least(0);
    s.bind_choice("reward.common", &C::common_reward, {{"team", CommonReward::team}, {"difference", CommonReward::difference}},
                  "common term: \"team\": users served this slot (eq. 32); \"difference\": that minus the users the "
                  "slot would serve without this UAV's request (0 for a UAV that does not request)");
    s.bind("reward.time_penalty", &C::time_penalty, "w6: subtracted from every agent's reward each slot");
    s.bind("reward.gamma", &C::gamma, "discount of the potential shaping").range(0, 1);
    s.bind_choice("reward.potential_users", &C::potential_users,
                  {{"observed", PotentialUsers::observed}, {"unserved", PotentialUsers::unserved}},
                  "Phi_m is the largest D over the unserved users the UAV \"observed\" (eq. 31; 0 when none), or over "
                  "every \"unserved\" user (beyond the paper: no jump to 0 when the last one drops below the sensing "
                  "threshold)");
    s.bind("observation.snr_scale_db", &C::snr_scale_db, "SNR normalisation: D = clip(SNR_dB / scale, -1, 1)").above(0);
    s.bind("observation.leakage", &C::observe_leakage,
           "append per user slot D of the user's largest SNR at any other flying UAV (0 when served)");
    s.bind("observation.request_history", &C::observe_request_history,
           "append per user slot two bits: another UAV requested it in the previous slot; this agent requested it "
           "without serving since it last served or moved");
    s.bind("observation.user_position", &C::observe_user_position,
           "append per user slot: present (1 for a user of this layout), served, and the user's offset from the UAV "
           "(dx, dy, dz over the building's size); beyond the paper: the UAV knows where users are");
    s.bind("observation.user_floor", &C::observe_user_floor,
           "append per user slot the user's floor k / (floors - 1) (0 for a one-floor building); beyond the paper");
    s.bind("observation.neighbour_snr", &C::observe_neighbour_snr,
           "append per user slot D of the user's SNR at each of the 6 neighbouring grid points (+x, -x, +y, -y, "
           "+z, -z; 0 when served); beyond the paper: which move brings the user closer to a link");
    s.bind("observation.user_best_point", &C::observe_user_best_point,
           "append per user slot the offset from the UAV (over the building's size) to the grid point of its region "
           "where the user's SNR is highest, and D of that SNR (0 when served); beyond the paper: the full-information "
           "target CBBA's movement rule steers to");
    return s;
  }();
  return bound;
}

const config::Schema& uavbs_schema() {
  static const config::Schema schema = uavbs_parameters().schema();
  return schema;
}

UavbsConfig UavbsConfig::from_params(const config::Params& params) {
  UavbsConfig c = uavbs_parameters().make(params);
  guard(params, c.building.walls.empty() ? "building.size_m" : "building.walls",
        [&] { validate_building(c.building); });

  guard(params, "users.margin_m", [&] { validate_user_layout_params(c.building, c.users); });
  if (!c.layout_file.empty()) {
    c.layout_file = resolve_layout_path(params, c.layout_file);
    guard(params, "users.layout_file", [&] { c.file_users_m = read_layout_file(c.layout_file); });
    for (std::size_t i = 0; i < c.file_users_m.size(); ++i)
      if (!strictly_inside(c.building, c.file_users_m[i]))
        params.fail("users.layout_file",
                    fmt::format("{}: user {} (data row {}) at {} is not strictly inside the building [0, {}] x [0, {}] x [0, {}]",
                                c.layout_file, i, i + 1, vec_text(c.file_users_m[i]), c.building.size_m.x(),
                                c.building.size_m.y(), c.building.size_m.z()));
    const int rows = static_cast<int>(c.file_users_m.size());
    c.users.count = rows;
  }
  if (!c.count_range.empty()) {
    if (c.count_range.size() != 2 || c.count_range[0] > c.count_range[1])
      params.fail("users.count_range", fmt::format("needs two counts [lo, hi] with lo <= hi, got {} entries",
                                                   c.count_range.size()));
    if (c.layout != LayoutMode::per_episode)
      params.fail("users.count_range", "varies N from episode to episode, so it needs users.layout = \"per_episode\"");
    if (!c.layout_file.empty())
      params.fail("users.count_range", "a layout file gives its own users; set one or the other");
    if (c.count_range[1] > c.max_users)
      params.fail("users.count_range", fmt::format("{} users exceed users.max_count = {}", c.count_range[1], c.max_users));
  }
  if (c.count_range.empty() && c.users.count > c.max_users)  // a range replaces users.count
    params.fail(c.layout_file.empty() ? "users.count" : "users.layout_file",
                fmt::format("{} users exceed users.max_count = {}", c.users.count, c.max_users));

  guard(params, "uav.min_offset_m", [&] { validate_region_params(c.region); });
  const auto regions = operational_regions(c.building, c.region, c.uav_count);
  if (!c.start_positions_m.empty()) {
    if (static_cast<int>(c.start_positions_m.size()) != c.uav_count)
      params.fail("uav.start_positions", fmt::format("has {} positions for uav.count = {} UAVs",
                                                     c.start_positions_m.size(), c.uav_count));
    for (int m = 0; m < c.uav_count; ++m) {
      const auto& region = regions[m];
      const Vec3& p = c.start_positions_m[m];
      if (!region.contains(p))
        params.fail("uav.start_positions",
                    fmt::format("UAV {} ({}) at {} is outside its region {} .. {}", m, side_name(region.side), vec_text(p),
                                vec_text(region.lower_m), vec_text(region.upper_m)));
      if (!region.is_on_grid(p))
        params.fail("uav.start_positions",
                    fmt::format("UAV {} ({}) at {} is not on the grid (lower corner {} plus multiples of {} m)", m,
                                side_name(region.side), vec_text(p), vec_text(region.lower_m), region.grid_step_m));
    }
  }
  guard(params, "channel.carrier_ghz", [&] { validate_channel_params(c.channel); });
  if (c.sinr_threshold_db < c.sensing_snr_db)
    params.fail("channel.sinr_threshold_db",
                fmt::format("the association threshold {} dB is below channel.sensing_snr_db = {} dB: a candidate "
                            "must be observable", c.sinr_threshold_db, c.sensing_snr_db));

  guard(params, "energy.mass_kg", [&] { validate_rotorcraft_params(c.rotorcraft); });
  if (c.move_model == MoveEnergyModel::physical && c.region.grid_step_m / c.speed_mps > c.slot_s)
    params.fail("energy.move_model", fmt::format("\"physical\": one grid step ({} m at {} m/s) takes longer than a slot ({} s)",
                                                 c.region.grid_step_m, c.speed_mps, c.slot_s));

  if (c.action_space == ActionSpace::flat && !c.repeat_failed_requests)
    params.fail("dual.repeat_failed_requests", "applies to action_space = \"dual\" only; the flat space masks no request");
  if (c.action_space == ActionSpace::flat && c.mode_rule != AssociationModeRule::per_uav)
    params.fail("dual.association_mode", "applies to action_space = \"dual\" only; the flat space has no modes");
  return c;
}

}  // namespace marl::uavbs
