#pragma once
// The configuration of the uavbs scenario (scenarios/uavbs/MODEL.md; every [scenario] key):
// UavbsConfig, the declaration of its parameters (uavbs_parameters(): one line per key, bound to
// the member it fills) and from_params, the checks that span keys. The environment
// (uavbs_env.h) reads a UavbsConfig; the layout CSV reader is layout_file.h.

#include <array>
#include <string>
#include <vector>

#include "framework/config/bound_schema.h"
#include "framework/config/params.h"
#include "scenarios/uavbs/energy.h"
#include "scenarios/uavbs/geometry.h"
#include "scenarios/uavbs/mcs.h"
#include "scenarios/uavbs/path_loss.h"

namespace marl::uavbs {

enum class LayoutMode { fixed, per_episode };
enum class ActionSpace { dual, flat };
enum class AssociationRule { joint, per_link };
enum class RewardShaping { paper, potential };
// The users Phi_m (the individual term, eq. 31) takes its largest D over: the unserved users the
// agent observes (the paper's), or every unserved user (the SNR of a user below the sensing
// threshold included, which makes the potential continuous in the UAV's position).
enum class PotentialUsers { observed, unserved };
// The common term of eq. 33: the team's count (eq. 32) or a difference reward (Wolpert & Tumer):
// the count minus the count without this UAV's request, which credits the UAV that broke a joint
// request; within a slot a UAV's best action is unchanged (the subtracted term does not depend
// on the UAV's own action).
enum class CommonReward { team, difference };
// Which UAVs are in association mode in the dual space: each UAV with a candidate (per_uav), or
// every flying UAV when each of them has one and none otherwise (all_uavs: the paper's Section
// III, "if any UAV-BS has no connectable indoor user, all UAV-BSs will move").
enum class AssociationModeRule { per_uav, all_uavs };

inline constexpr int kHover = 0;
inline constexpr int kMoveActionCount = 7;  // hover + 6 moves; association slots follow
// Names of the movement actions (EnvSpec::action_names, trace records).
inline constexpr std::array<const char*, kMoveActionCount> kMoveActionNames = {"hover", "+x", "-x", "+y",
                                                                               "-y", "+z", "-z"};

// observation.user_position's features per user slot: present, served, dx, dy, dz.
inline constexpr int kUserPositionFeatures = 5;
// observation.user_best_point's features per user slot: dx, dy, dz to the point, D of its SNR there.
inline constexpr int kUserBestPointFeatures = 4;

// Every parameter of the scenario, resolved and validated (the [scenario] table). Each member's
// initial value (and those of the physics structs it holds) is its parameter's default:
// uavbs_parameters() binds every key to its member.
struct UavbsConfig {
  Building building;
  UserLayoutParams users;          // users.count, users.margin_m, users.height_m
  int max_users = 40;              // users.max_count (N_max, pads the observation and actions)
  // users.count_range = [lo, hi]: each per-episode layout draws its N uniformly from lo..hi
  // (empty: users.count in every episode).
  std::vector<int> count_range;
  LayoutMode layout = LayoutMode::fixed;  // users.layout
  std::string layout_file;         // users.layout_file (resolved path, "" when none)
  std::vector<Vec3> file_users_m;  // the users read from layout_file (empty when none)

  int uav_count = 4;               // uav.count
  RegionParams region;             // uav.grid_step_m, offsets, heights, start offset
  std::vector<Vec3> start_positions_m;  // uav.start_positions (empty: drawn with the layout)
  double battery_mah = 5870.0;     // uav.battery_mah
  double battery_v = 15.2;         // uav.battery_v
  bool mask_out_of_region = false; // uav.mask_out_of_region
  double speed_mps = 20.0;         // uav.speed_mps

  ChannelParams channel;           // channel.*: path loss, link budget, bandwidth
  // channel.sinr_threshold_db: Gamma of constraint C3, read by the candidate sets and the
  // association rule (uavbs_env.cc) and by the baselines.
  double sinr_threshold_db = kQpskSinrThresholdDb;
  double sensing_snr_db = -6.4;    // channel.sensing_snr_db: observation threshold (SNR, dB)
  RotorcraftParams rotorcraft;     // energy.* (Table IV)
  MoveEnergyModel move_model = MoveEnergyModel::paper;  // energy.move_model

  int max_steps = 60;              // episode.max_steps (T)
  double slot_s = 30.0;            // episode.slot_s (delta_t)

  ActionSpace action_space = ActionSpace::dual;  // action_space
  bool allow_hover_in_association = false;       // dual.allow_hover_in_association
  AssociationModeRule mode_rule = AssociationModeRule::per_uav;  // dual.association_mode
  bool repeat_failed_requests = true;             // dual.repeat_failed_requests
  AssociationRule association = AssociationRule::joint;  // association.rule

  RewardShaping shaping = RewardShaping::paper;  // reward.shaping
  std::array<double, 5> w = {1.0, 1.0, 1.0, 1.0, 0.1};  // reward.w = [w1..w5]
  double zeta1 = 1.0;              // reward.zeta1: value of the out-of-region term
  double zeta2 = 1.0;              // reward.zeta2: value of the wrong-mode term
  CommonReward common_reward = CommonReward::team;  // reward.common
  double time_penalty = 0.0;       // reward.time_penalty (w6)
  double gamma = 0.99;             // reward.gamma (potential shaping)
  PotentialUsers potential_users = PotentialUsers::observed;  // reward.potential_users
  double snr_scale_db = 60.0;      // observation.snr_scale_db (D = clip(SNR_dB / scale, -1, 1))
  bool observe_leakage = false;    // observation.leakage
  bool observe_request_history = false;  // observation.request_history
  // Entity features beyond the paper's observation (MODEL.md section 4.3), off by default.
  bool observe_user_position = false;  // observation.user_position: present, served, dx, dy, dz
  bool observe_user_floor = false;     // observation.user_floor
  bool observe_neighbour_snr = false;  // observation.neighbour_snr: D at the 6 neighbouring grid points
  bool observe_user_best_point = false;  // observation.user_best_point: where in its region the UAV hears a user best

  double battery_j() const { return battery_energy_j(battery_mah, battery_v); }
  int action_count() const { return kMoveActionCount + max_users; }
  // Whether the environment keeps each UAV's failed requests (request history, no-repeat masks).
  bool tracks_failed_requests() const { return observe_request_history || !repeat_failed_requests; }
  // Offsets of the optional observation blocks (equal to obs_dim() when a block is off).
  int leakage_offset() const { return 6 + 3 * max_users; }
  int request_history_offset() const { return leakage_offset() + (observe_leakage ? max_users : 0); }
  int user_position_offset() const { return request_history_offset() + (observe_request_history ? 2 * max_users : 0); }
  int user_floor_offset() const { return user_position_offset() + (observe_user_position ? kUserPositionFeatures * max_users : 0); }
  int neighbour_snr_offset() const { return user_floor_offset() + (observe_user_floor ? max_users : 0); }
  int user_best_point_offset() const {
    return neighbour_snr_offset() + (observe_neighbour_snr ? (kMoveActionCount - 1) * max_users : 0);
  }
  int obs_dim() const { return user_best_point_offset() + (observe_user_best_point ? kUserBestPointFeatures * max_users : 0); }
  // The most users an episode can have (users.count, or the top of users.count_range).
  int most_users() const { return count_range.empty() ? users.count : count_range[1]; }

  // Reads and validates the [scenario] table; cross-key errors name the key and where it was set.
  static UavbsConfig from_params(const config::Params& params);
};

const config::BoundSchema<UavbsConfig>& uavbs_parameters();
const config::Schema& uavbs_schema();

}  // namespace marl::uavbs
