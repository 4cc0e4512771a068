#pragma once
// What the full-information baselines on uavbs (cbba_on_uavbs.cc, planner_on_uavbs.cc) share:
// the SNR from every grid point of each UAV's region to every user (computed once per episode
// layout with the scenario's own channel model), the region positions that baselines move
// toward, one grid step toward such a position, and the joint SINR of a set of links.

#include <array>
#include <span>
#include <vector>

#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs::baselines {

class RegionSnrTable {
 public:
  // Computes the table for the env's current layout (call after reset).
  void build(const uavbs::UavbsEnv& env);
  bool built_for(const uavbs::UavbsEnv& env) const;

  int points(int uav) const { return static_cast<int>(indices_[uav].size()); }
  const std::array<int, 3>& index(int uav, int point) const { return indices_[uav][point]; }
  double snr_db(int uav, int point, int user) const { return snr_db_[uav][static_cast<std::size_t>(point) * users_ + user]; }

  // The grid index in uav's region maximising its best SNR to an unserved user (ties: the first
  // point), or nullopt-like {-1,..} when every user is served.
  std::array<int, 3> best_snr_point(const uavbs::UavbsEnv& env, int uav) const;
  // The grid index maximising the number of unserved users with SNR >= the threshold (ties: the
  // higher best SNR to an unserved user), {-1,..} when every user is served.
  std::array<int, 3> most_users_point(const uavbs::UavbsEnv& env, int uav) const;

 private:
  const uavbs::UavbsEnv* env_ = nullptr;
  std::vector<uavbs::Vec3> users_seen_;
  int users_ = 0;
  std::vector<std::vector<std::array<int, 3>>> indices_;
  std::vector<std::vector<double>> snr_db_;
};

// The move action (1..6) of one grid step from `from` toward `to` along the axis of the largest
// difference (x before y before z on ties); uavbs::kHover when they are equal or `to` is {-1,..}.
int step_toward(const std::array<int, 3>& from, const std::array<int, 3>& to);

// Joint SINR in dB of `links` (each (uav, user)), with the env's received powers and noise.
std::vector<double> joint_sinr_db(const uavbs::UavbsEnv& env, std::span<const uavbs::Link> links);

}  // namespace marl::uavbs::baselines
