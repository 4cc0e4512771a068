#include "scenarios/uavbs/mcs.h"

#include <algorithm>
#include <array>

namespace marl::uavbs {

namespace {

using enum Modulation;

// Table III of the paper: MCS index, SINR range, modulation, code rate x/1024.
// clang-format off
constexpr std::array<McsEntry, kMcsCount> kTable = {{
    // index, SINR lower bound (dB), paper's upper end (dB), modulation, code rate x 1024
    {0, kMinimumMcsSinrDb, kQpskSinrThresholdDb, qpsk, 120},
    {1, kQpskSinrThresholdDb, -2.4, qpsk, 193},
    {2, -2.4, -0.1, qpsk, 308},
    {3, -0.1, 1.6, qpsk, 449},
    {4, 1.6, 4.2, qpsk, 602},
    {5, 4.2, 5.3, qam16, 378},
    {6, 5.3, 6.4, qam16, 434},
    {7, 6.4, 7.2, qam16, 490},
    {8, 7.2, 8.1, qam16, 553},
    {9, 8.1, 8.7, qam16, 616},
    {10, 8.7, 10.0, qam16, 658},
    {11, 10.0, 11.1, qam64, 466},
    {12, 11.1, 12.0, qam64, 517},
    {13, 12.0, 13.0, qam64, 567},
    {14, 13.0, 13.7, qam64, 616},
    {15, 13.7, 14.7, qam64, 666},
    {16, 14.7, 15.5, qam64, 719},
    {17, 15.5, 16.5, qam64, 772},
    {18, 16.5, 17.6, qam64, 822},
    {19, 17.6, 19.7, qam64, 873},
}};
// clang-format on

constexpr std::array<NamedSinrThreshold, 3> kNamedThresholds = {{{"qpsk", 1}, {"16qam", 5}, {"64qam", 11}}};

}  // namespace

std::string_view modulation_name(Modulation modulation) {
  switch (modulation) {
    case qpsk:
      return "QPSK";
    case qam16:
      return "16QAM";
    case qam64:
      return "64QAM";
  }
  return "unknown";
}

int bits_per_symbol(Modulation modulation) {
  switch (modulation) {
    case qpsk:
      return 2;
    case qam16:
      return 4;
    case qam64:
      return 6;
  }
  return 0;
}

std::span<const McsEntry> mcs_table() { return kTable; }

const McsEntry* mcs_for_sinr(double sinr_db) {
  if (!(sinr_db >= kMinimumMcsSinrDb)) return nullptr;  // also NaN
  // The last row whose lower bound is <= sinr_db.
  const auto after = std::upper_bound(
      kTable.begin(), kTable.end(), sinr_db,
      [](double value, const McsEntry& entry) { return value < entry.sinr_lower_bound_db; });
  return &*(after - 1);
}

double data_rate_bps(const McsEntry* entry, double bandwidth_hz) {
  return entry == nullptr ? 0.0 : bandwidth_hz * entry->spectral_efficiency();
}

double data_rate_bps(double sinr_db, double bandwidth_hz) {
  return data_rate_bps(mcs_for_sinr(sinr_db), bandwidth_hz);
}

double NamedSinrThreshold::sinr_db() const { return kTable[mcs_index].sinr_lower_bound_db; }

std::span<const NamedSinrThreshold> named_sinr_thresholds() { return kNamedThresholds; }

}  // namespace marl::uavbs
