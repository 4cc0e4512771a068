#include "scenarios/uavbs/sinr.h"

#include <cassert>
#include <cmath>

namespace marl::uavbs {

double link_sinr_linear(ReceivedPowerView received_power, std::span<const Link> links,
                        std::size_t index, double noise_mw) {
  assert(index < links.size());
  const Link& link = links[index];
  assert(link.uav >= 0 && static_cast<std::size_t>(link.uav) < received_power.uav_count);
  assert(link.user >= 0 && static_cast<std::size_t>(link.user) < received_power.user_count);
  const auto uav = static_cast<std::size_t>(link.uav);
  double interference_mw = 0.0;
  for (std::size_t other = 0; other < links.size(); ++other) {
    const Link& interferer = links[other];
    if (other == index || interferer.uav == link.uav || interferer.user == link.user) continue;
    assert(interferer.user >= 0 &&
           static_cast<std::size_t>(interferer.user) < received_power.user_count);
    interference_mw +=
        received_power.at(uav, static_cast<std::size_t>(interferer.user));  // I_jm, eq. (16)
  }
  return received_power.at(uav, static_cast<std::size_t>(link.user)) /
         (interference_mw + noise_mw);  // eq. (17)
}

void link_sinr_linear(ReceivedPowerView received_power, std::span<const Link> links,
                      double noise_mw, std::span<double> sinr_linear) {
  assert(sinr_linear.size() == links.size());
  for (std::size_t i = 0; i < links.size(); ++i) {
    sinr_linear[i] = link_sinr_linear(received_power, links, i, noise_mw);
  }
}

void link_sinr_db(ReceivedPowerView received_power, std::span<const Link> links, double noise_mw,
                  std::span<double> sinr_db) {
  assert(sinr_db.size() == links.size());
  for (std::size_t i = 0; i < links.size(); ++i) {
    sinr_db[i] = 10.0 * std::log10(link_sinr_linear(received_power, links, i, noise_mw));
  }
}

}  // namespace marl::uavbs
