#pragma once
// SINR of simultaneous uplinks on the one shared channel (paper eqs. 15-17; docs section 3).

#include <cstddef>
#include <span>

namespace marl::uavbs {

// One uplink: user `user` transmits to UAV `uav`.
struct Link {
  int uav = 0;
  int user = 0;
  bool operator==(const Link&) const = default;
};

// A read-only view of the received-power matrix [M x N] in mW: row m holds P_r from every
// user at UAV m (row-major, row_stride >= user_count doubles between rows).
struct ReceivedPowerView {
  const double* data_mw = nullptr;
  std::size_t uav_count = 0;
  std::size_t user_count = 0;
  std::size_t row_stride = 0;

  ReceivedPowerView() = default;
  ReceivedPowerView(const double* data_mw, std::size_t uav_count, std::size_t user_count,
                    std::size_t row_stride)
      : data_mw(data_mw), uav_count(uav_count), user_count(user_count), row_stride(row_stride) {}
  ReceivedPowerView(std::span<const double> data_mw, std::size_t uav_count, std::size_t user_count)
      : ReceivedPowerView(data_mw.data(), uav_count, user_count, user_count) {}

  double at(std::size_t uav, std::size_t user) const { return data_mw[uav * row_stride + user]; }
};

// Eq. (17): for each link (m, n) of `links`,
//   SINR = P_r,nm / (sum over the other links (k, j) with k != m and j != n of P_r,jm + noise),
// i.e. every other user that transmits in this slot interferes at UAV m through its own path
// loss to m. sinr_linear[i] is the SINR (linear) of links[i]; sinr_linear.size() must equal
// links.size(). Indices must be within the matrix. No allocation; O(L^2) for L links.
void link_sinr_linear(ReceivedPowerView received_power, std::span<const Link> links,
                      double noise_mw, std::span<double> sinr_linear);

// The same in dB (10 log10 of the linear value).
void link_sinr_db(ReceivedPowerView received_power, std::span<const Link> links, double noise_mw,
                  std::span<double> sinr_db);

// Eq. (17) for the single link `index` of `links`.
double link_sinr_linear(ReceivedPowerView received_power, std::span<const Link> links,
                        std::size_t index, double noise_mw);

}  // namespace marl::uavbs
