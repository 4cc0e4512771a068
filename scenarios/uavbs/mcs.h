#pragma once
// Uplink SINR-to-MCS lookup (paper Table III; docs section 3).
//
// Boundaries. The paper prints each row as a half-open range (lower, upper] and its first row as
// "(~, -6.4] N/A". This project reads every row's left end as an inclusive lower bound: MCS i
// applies for sinr_lower_bound_db(i) <= SINR < sinr_lower_bound_db(i + 1). That is what makes
// the named thresholds ("qpsk" = -4.4 is "the lower bound of MCS 1") agree with constraint C3's
// SINR >= Gamma: a link accepted at exactly Gamma gets the MCS Gamma names. Consequences, at
// exact boundary values only: SINR = -6.4 dB gets MCS 0 (the paper: none; the docs: "below
// -6.4 dB there is no MCS"), and SINR = -4.4 dB gets MCS 1 (the paper: MCS 0). Above the last
// row's printed upper end (19.7 dB) MCS 19 still applies: the table ends there, the link does
// not fail.

#include <span>
#include <string_view>

namespace marl::uavbs {

enum class Modulation { qpsk, qam16, qam64 };
std::string_view modulation_name(Modulation modulation);  // "QPSK", "16QAM", "64QAM"
int bits_per_symbol(Modulation modulation);               // 2, 4, 6

struct McsEntry {
  int index = 0;                   // MCS index 0..19
  double sinr_lower_bound_db = 0;  // inclusive (see above)
  double sinr_upper_bound_db = 0;  // the paper's printed upper end (the next row's lower bound)
  Modulation modulation = Modulation::qpsk;
  int code_rate_x1024 = 0;  // code rate = code_rate_x1024 / 1024

  int bits_per_symbol() const { return uavbs::bits_per_symbol(modulation); }
  double code_rate() const { return code_rate_x1024 / 1024.0; }
  // bit/s/Hz = bits per symbol * code rate.
  double spectral_efficiency() const { return bits_per_symbol() * code_rate(); }
};

inline constexpr int kMcsCount = 20;
inline constexpr double kMinimumMcsSinrDb = -6.4;  // below this there is no MCS
// The lower bound of MCS 1, the QPSK association threshold: the default of the association
// threshold Gamma (channel.sinr_threshold_db, constraint C3; MODEL.md section 3.4).
inline constexpr double kQpskSinrThresholdDb = -4.4;

// All 20 rows of Table III, index order (= ascending lower bound).
std::span<const McsEntry> mcs_table();

// The row for an SINR, or nullptr when SINR < -6.4 dB (or NaN).
const McsEntry* mcs_for_sinr(double sinr_db);

// bandwidth * spectral efficiency (bit/s); 0 without an MCS.
double data_rate_bps(const McsEntry* entry, double bandwidth_hz);
double data_rate_bps(double sinr_db, double bandwidth_hz);

// The association thresholds of the paper's evaluation, named by modulation: the lower bounds of
// MCS 1 ("qpsk", kQpskSinrThresholdDb), 5 ("16qam") and 11 ("64qam"). The help text of
// channel.sinr_threshold_db lists them; configs/uavbs/qpsk.toml, 16qam.toml and 64qam.toml set them.
struct NamedSinrThreshold {
  std::string_view name;
  int mcs_index = 0;

  double sinr_db() const;  // the lower bound of MCS mcs_index
};
std::span<const NamedSinrThreshold> named_sinr_thresholds();

}  // namespace marl::uavbs
