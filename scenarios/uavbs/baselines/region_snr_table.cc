#include "scenarios/uavbs/baselines/region_snr_table.h"

#include <cmath>
#include <cstdlib>
#include <limits>

namespace marl::uavbs::baselines {

bool RegionSnrTable::built_for(const uavbs::UavbsEnv& env) const {
  if (env_ != &env || users_ != env.user_count()) return false;
  const auto users = env.user_positions_m();
  for (int n = 0; n < users_; ++n)
    if (!(users[n] - users_seen_[n]).isZero(0.0)) return false;
  return true;
}

void RegionSnrTable::build(const uavbs::UavbsEnv& env) {
  env_ = &env;
  users_ = env.user_count();
  const auto users = env.user_positions_m();
  users_seen_.assign(users.begin(), users.end());
  const int M = env.uav_count();
  indices_.assign(M, {});
  snr_db_.assign(M, {});
  std::vector<double> path_loss(users_), snr(users_);
  for (int m = 0; m < M; ++m) {
    const auto& region = env.regions()[m];
    const auto counts = region.grid_counts();
    for (int i = 0; i < counts[0]; ++i)
      for (int j = 0; j < counts[1]; ++j)
        for (int k = 0; k < counts[2]; ++k) {
          const std::array<int, 3> index{i, j, k};
          uavbs::ChannelRow row;
          row.path_loss_db = path_loss;
          row.snr_db = snr;
          uavbs::compute_channel_row(env.path_loss_model(), env.channel_params(), region.grid_point(index),
                                     env.user_columns(), row);
          indices_[m].push_back(index);
          snr_db_[m].insert(snr_db_[m].end(), snr.begin(), snr.end());
        }
  }
}

std::array<int, 3> RegionSnrTable::best_snr_point(const uavbs::UavbsEnv& env, int uav) const {
  const auto served = env.served();
  std::array<int, 3> best{-1, -1, -1};
  double best_snr = -std::numeric_limits<double>::infinity();
  for (int p = 0; p < points(uav); ++p)
    for (int n = 0; n < users_; ++n)
      if (!served[n] && snr_db(uav, p, n) > best_snr) {
        best_snr = snr_db(uav, p, n);
        best = index(uav, p);
      }
  return best;
}

std::array<int, 3> RegionSnrTable::most_users_point(const uavbs::UavbsEnv& env, int uav) const {
  const auto served = env.served();
  const double threshold = env.sinr_threshold_db();
  std::array<int, 3> best{-1, -1, -1};
  int best_count = -1;
  double best_snr = -std::numeric_limits<double>::infinity();
  for (int p = 0; p < points(uav); ++p) {
    int count = 0;
    double top = -std::numeric_limits<double>::infinity();
    bool any = false;
    for (int n = 0; n < users_; ++n) {
      if (served[n]) continue;
      any = true;
      const double s = snr_db(uav, p, n);
      count += s >= threshold;
      top = std::max(top, s);
    }
    if (!any) return best;
    if (count > best_count || (count == best_count && top > best_snr)) {
      best_count = count;
      best_snr = top;
      best = index(uav, p);
    }
  }
  return best;
}

int step_toward(const std::array<int, 3>& from, const std::array<int, 3>& to) {
  if (to[0] < 0) return uavbs::kHover;
  int axis = -1, largest = 0;
  for (int a = 0; a < 3; ++a) {
    const int difference = std::abs(to[a] - from[a]);
    if (difference > largest) {
      largest = difference;
      axis = a;
    }
  }
  if (axis < 0) return uavbs::kHover;
  // Actions: 1 +x, 2 -x, 3 +y, 4 -y, 5 +z, 6 -z.
  return 1 + 2 * axis + (to[axis] > from[axis] ? 0 : 1);
}

std::vector<double> joint_sinr_db(const uavbs::UavbsEnv& env, std::span<const uavbs::Link> links) {
  std::vector<double> sinr(links.size());
  if (!links.empty()) uavbs::link_sinr_db(env.received_power_view(), links, env.noise_mw(), sinr);
  return sinr;
}

}  // namespace marl::uavbs::baselines
