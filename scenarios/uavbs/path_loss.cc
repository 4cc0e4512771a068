#include "scenarios/uavbs/path_loss.h"

#include <algorithm>
#include <bit>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <sstream>

#include "framework/core/error.h"

// The row kernels below are plain loops written for the compiler's auto-vectoriser: no
// branches (only selects), no library calls (log and exp are evaluated here), few divisions.
// scenarios/uavbs/CMakeLists.txt compiles this file with -fno-math-errno -fno-trapping-math
// (so that sqrt and selects vectorise), the dynamic vectoriser cost model and
// -ffp-contract=off; none of these changes a result. Without them the code is still correct,
// only scalar.
//
// On x86-64 Linux with GCC or Clang the row kernels are also compiled for AVX2 and the better
// version is picked when the library loads (target_clones; an ifunc). AVX2 without FMA gives
// bit-identical results, so a run reproduces on any x86-64 machine. Define
// MARL_UAVBS_NO_TARGET_CLONES to build the baseline version only.

#if defined(__x86_64__) && defined(__linux__) && defined(__GNUC__) && \
    !defined(MARL_UAVBS_NO_TARGET_CLONES)
#define MARL_UAVBS_VECTOR_CLONES __attribute__((target_clones("avx2", "default")))
#else
#define MARL_UAVBS_VECTOR_CLONES
#endif
#if defined(__GNUC__)
// The kernels' helpers must be inlined into each clone to be compiled for its instruction set.
#define MARL_UAVBS_ALWAYS_INLINE [[gnu::always_inline]] inline
#else
#define MARL_UAVBS_ALWAYS_INLINE inline
#endif

namespace marl::uavbs {

namespace {

constexpr double kLn2High = 0x1.62e42fee00000p-1;  // ln 2 split in two for exact n * ln2
constexpr double kLn2Low = 0x1.a39ef35793c76p-33;
constexpr double kLog2E = 1.4426950408889634074;  // 1 / ln 2
constexpr double kLn10 = 2.3025850929940456840;
constexpr double kSqrt2 = 1.4142135623730950488;
constexpr double kTwoPow52 = 4503599627370496.0;

// Natural logarithm of a positive, finite, normal x, in two steps so that the kernel can share
// one division between the logarithm and its other quotients. x = 2^e * m with m in
// [sqrt(1/2), sqrt(2)); ln m = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.1716, by its series
// up to s^17 (truncation error below 1e-15 relative).
struct LogDecomposition {
  double mantissa;  // m
  double exponent;  // e
};

MARL_UAVBS_ALWAYS_INLINE LogDecomposition decompose_for_log(double x) {
  const auto bits = std::bit_cast<std::uint64_t>(x);
  double mantissa = std::bit_cast<double>((bits & 0x000FFFFFFFFFFFFFULL) | 0x3FF0000000000000ULL);
  // The biased exponent read as a double: the bits of 2^52 + e, minus 2^52 and the bias.
  double exponent =
      std::bit_cast<double>((bits >> 52) | 0x4330000000000000ULL) - (kTwoPow52 + 1023.0);
  const bool above_sqrt2 = mantissa > kSqrt2;
  mantissa = above_sqrt2 ? 0.5 * mantissa : mantissa;
  exponent = above_sqrt2 ? exponent + 1.0 : exponent;
  return {mantissa, exponent};
}

// ln x from its decomposition and s = (m - 1) / (m + 1).
MARL_UAVBS_ALWAYS_INLINE double log_from_decomposition(double exponent, double s) {
  const double s2 = s * s;
  // series = sum over k = 0..7 of s2^k / (2k + 3), by Estrin's scheme (short dependency chains).
  const double s4 = s2 * s2;
  const double s8 = s4 * s4;
  const double c01 = 1.0 / 3.0 + s2 * (1.0 / 5.0);
  const double c23 = 1.0 / 7.0 + s2 * (1.0 / 9.0);
  const double c45 = 1.0 / 11.0 + s2 * (1.0 / 13.0);
  const double c67 = 1.0 / 15.0 + s2 * (1.0 / 17.0);
  const double series = (c01 + s4 * c23) + s8 * (c45 + s4 * c67);
  const double log_mantissa = 2.0 * s + 2.0 * s * s2 * series;
  return exponent * kLn2High + (exponent * kLn2Low + log_mantissa);
}

// e^x for any x, clamped to [-708, 709] (results below 1e-307 or above 8e307 are not
// needed: received powers span about -250..+20 dBm). x = n ln 2 + r, |r| <= ln2 / 2; e^r by its
// Taylor polynomial to r^12 (truncation error below 4e-16 relative); 2^n built in the
// exponent bits.
MARL_UAVBS_ALWAYS_INLINE double exp_clamped(double x) {
  x = x < -708.0 ? -708.0 : x;
  x = x > 709.0 ? 709.0 : x;
  constexpr double kRoundingShift = 0x1.8p52;  // adding it rounds to an integer
  const double shifted = x * kLog2E + kRoundingShift;
  const double n = shifted - kRoundingShift;
  const double r = (x - n * kLn2High) - n * kLn2Low;
  // Estrin's scheme (short dependency chains) for the coefficients 1/k!, k = 0..12.
  const double r2 = r * r;
  const double r4 = r2 * r2;
  const double r8 = r4 * r4;
  const double c01 = 1.0 + r;
  const double c23 = 0.5 + r * (1.0 / 6.0);
  const double c45 = 1.0 / 24.0 + r * (1.0 / 120.0);
  const double c67 = 1.0 / 720.0 + r * (1.0 / 5040.0);
  const double c89 = 1.0 / 40320.0 + r * (1.0 / 362880.0);
  const double c1011 = 1.0 / 3628800.0 + r * (1.0 / 39916800.0);
  const double c12 = 1.0 / 479001600.0;
  const double c0123 = c01 + r2 * c23;
  const double c4567 = c45 + r2 * c67;
  const double c891011 = c89 + r2 * c1011;
  const double p = (c0123 + r4 * c4567) + r8 * (c891011 + r4 * c12);
  // The low mantissa bits of `shifted` hold 2^51 + n; adding the bias and shifting by 52
  // leaves n + 1023 in the exponent field (n in [-1022, 1023]): the double 2^n.
  const auto shifted_bits = std::bit_cast<std::uint64_t>(shifted);
  const double two_pow_n = std::bit_cast<double>((shifted_bits + 1023ULL) << 52);
  return p * two_pow_n;
}

// Loop-invariant constants of one row.
struct RowConstants {
  double size_x_m, size_y_m, size_z_m;
  double inverse_floor_height;
  double free_space_offset_db;  // 20 log10(f_GHz) + 32.4: PL_b = this + 10 log10(d^2), eq. (3)
  double g1, g2, g3;
  // When the UAV faces a single facade (exits_through_facing_facade), its axis (0 or 1) and the
  // facade's coordinate; -1 for the general slab method.
  int facing_axis;
  double facing_face_m;
};

// PL without interior walls for users [0, count) from the UAV at (lx, ly, lz); writes the loss
// into out_db[0..count) and the exit fraction of u -> l into fraction[0..count).
// The same equations as components(), rearranged for speed: with d = |l - u| and h its
// horizontal part, sin(theta) = |dz| / d, 1 - cos(theta) = dz^2 / (d (d + h)) (no cancellation at
// small angles), d_in = fraction * d because P_int lies on the segment (so d_out + d_in = d),
// and PL_b from ln(d^2). Per user: two square roots and two divisions (the exit fraction, and
// one reciprocal shared by 1 / (d (d + h)) and the logarithm's (m - 1) / (m + 1)); with
// kFacingFacade the exit fraction is that of the facing facade alone (exactly box_exit's there).
template <FloorLossModel kFloorLoss, bool kFacingFacade>
MARL_UAVBS_ALWAYS_INLINE void path_loss_chunk(
    const RowConstants& c, double lx, double ly, double lz, const double* __restrict ux,
    const double* __restrict uy, const double* __restrict uz, const double* __restrict user_floor,
    std::size_t count, double* __restrict out_db, double* __restrict fraction) {
  constexpr double kTenOverLn10 = 10.0 / kLn10;
  const double size_x = c.size_x_m, size_y = c.size_y_m, size_z = c.size_z_m;
  const double inverse_floor_height = c.inverse_floor_height;
  const double free_space_offset = c.free_space_offset_db;
  const double g1 = c.g1, g2 = c.g2, g3 = c.g3;
  const double* __restrict facing_column = c.facing_axis == 1 ? uy : ux;
  const double facing_uav = c.facing_axis == 1 ? ly : lx;
  const double facing_face = c.facing_face_m;
  for (std::size_t i = 0; i < count; ++i) {
    const double dx = lx - ux[i];
    const double dy = ly - uy[i];
    const double dz = lz - uz[i];
    double exit_fraction;
    if constexpr (kFacingFacade) {
      exit_fraction =
          std::abs(facing_face - facing_column[i]) / std::abs(facing_uav - facing_column[i]);
    } else {
      exit_fraction = box_exit(size_x, size_y, size_z, ux[i], uy[i], uz[i], dx, dy, dz).fraction;
    }
    // eq. (11): the floor of P_int.
    const double z_int = uz[i] + exit_fraction * dz;
    const double n_floor =
        std::abs(user_floor[i] - floor_index_of_height(z_int, inverse_floor_height));

    const double horizontal2 = dx * dx + dy * dy;
    const double distance2 = horizontal2 + dz * dz;
    const double distance = std::sqrt(distance2);
    const double horizontal = std::sqrt(horizontal2);
    const double distance_plus_horizontal = distance + horizontal;
    const double angle_denominator = distance * distance_plus_horizontal;  // d (d + h)
    const LogDecomposition log_parts = decompose_for_log(distance2);
    const double log_denominator = log_parts.mantissa + 1.0;
    const double shared_reciprocal = 1.0 / (angle_denominator * log_denominator);
    const double inverse_angle = shared_reciprocal * log_denominator;  // 1 / (d (d + h))
    const double s = (log_parts.mantissa - 1.0) * (shared_reciprocal * angle_denominator);
    const double one_minus_cos = dz * dz * inverse_angle;  // 1 - cos(theta)
    const double sin_theta = std::abs(dz) * distance_plus_horizontal * inverse_angle;  // eq. (10)

    const double ln_distance2 = log_from_decomposition(log_parts.exponent, s);
    const double pl_b = free_space_offset + kTenOverLn10 * ln_distance2;  // (3)
    const double pl_wall = g1 + g2 * one_minus_cos * one_minus_cos;       // (4)
    const double pl_in = g3 * exit_fraction * distance;                   // (6)
    double pl_floor;
    if constexpr (kFloorLoss == FloorLossModel::paper) {
      const double one_minus_sin = 1.0 - sin_theta;
      pl_floor = n_floor * (g1 + g2 * one_minus_sin * one_minus_sin);  // (5)
    } else {
      pl_floor = n_floor >= 1.0 ? 17.0 + 4.0 * (n_floor - 1.0) : 0.0;
    }
    out_db[i] = pl_b + pl_wall + pl_in + pl_floor;  // (2)
    fraction[i] = exit_fraction;
  }
}

// Adds loss_db to out_db[i] for each user whose segment u -> P_int crosses the wall.
MARL_UAVBS_ALWAYS_INLINE void add_wall_loss_chunk(
    const InteriorWall& wall, double loss_db, double lx, double ly, double lz,
    const double* __restrict ux, const double* __restrict uy, const double* __restrict uz,
    std::size_t count, const double* __restrict fraction, double* __restrict out_db) {
  const bool plane_of_x = wall.axis == WallAxis::x;
  const double* __restrict normal = plane_of_x ? ux : uy;
  const double* __restrict along = plane_of_x ? uy : ux;
  const double uav_normal = plane_of_x ? lx : ly;
  const double uav_along = plane_of_x ? ly : lx;
  for (std::size_t i = 0; i < count; ++i) {
    const bool crossed = crosses_wall(wall, normal[i], uav_normal - normal[i], along[i],
                                      uav_along - along[i], uz[i], lz - uz[i], fraction[i]);
    out_db[i] += crossed ? loss_db : 0.0;
  }
}

template <FloorLossModel kFloorLoss>
MARL_UAVBS_ALWAYS_INLINE void path_loss_row(const Building& building, const ChannelParams& params,
                                            double free_space_offset_db, const Vec3& uav_m,
                                            const UserColumns& users, std::span<double> out_db) {
  RowConstants constants{building.size_m.x(),
                         building.size_m.y(),
                         building.size_m.z(),
                         1.0 / building.floor_height_m(),
                         free_space_offset_db,
                         params.g1,
                         params.g2,
                         params.g3,
                         -1,
                         0.0};
  for (int axis = 0; axis < 2; ++axis) {
    if (exits_through_facing_facade(building.size_m, uav_m, axis)) {
      constants.facing_axis = axis;
      constants.facing_face_m = uav_m[axis] < 0.0 ? 0.0 : building.size_m[axis];
    }
  }
  const std::size_t user_count = users.size();
  const double* ux = users.x_m().data();
  const double* uy = users.y_m().data();
  const double* uz = users.z_m().data();
  const double* user_floor = users.floor_index().data();
  // Users in chunks, so that the exit fractions the wall pass needs fit on the stack.
  constexpr std::size_t kChunk = 128;
  double fraction[kChunk];
  for (std::size_t begin = 0; begin < user_count; begin += kChunk) {
    const std::size_t count = std::min(kChunk, user_count - begin);
    if (constants.facing_axis >= 0) {
      path_loss_chunk<kFloorLoss, true>(constants, uav_m.x(), uav_m.y(), uav_m.z(), ux + begin,
                                        uy + begin, uz + begin, user_floor + begin, count,
                                        out_db.data() + begin, fraction);
    } else {
      path_loss_chunk<kFloorLoss, false>(constants, uav_m.x(), uav_m.y(), uav_m.z(), ux + begin,
                                         uy + begin, uz + begin, user_floor + begin, count,
                                         out_db.data() + begin, fraction);
    }
    for (const InteriorWall& wall : building.walls) {
      add_wall_loss_chunk(wall, params.interior_wall_loss_db, uav_m.x(), uav_m.y(), uav_m.z(),
                          ux + begin, uy + begin, uz + begin, count, fraction,
                          out_db.data() + begin);
    }
  }
}

MARL_UAVBS_VECTOR_CLONES void path_loss_row_paper(const Building& building,
                                                  const ChannelParams& params,
                                                  double free_space_offset_db, const Vec3& uav_m,
                                                  const UserColumns& users,
                                                  std::span<double> out_db) {
  path_loss_row<FloorLossModel::paper>(building, params, free_space_offset_db, uav_m, users,
                                       out_db);
}

MARL_UAVBS_VECTOR_CLONES void path_loss_row_winner_a1(const Building& building,
                                                      const ChannelParams& params,
                                                      double free_space_offset_db,
                                                      const Vec3& uav_m, const UserColumns& users,
                                                      std::span<double> out_db) {
  path_loss_row<FloorLossModel::winner_a1>(building, params, free_space_offset_db, uav_m, users,
                                           out_db);
}

// out[n] = scale * 10^((offset_db - loss_db[n]) / 10).
MARL_UAVBS_VECTOR_CLONES void power_from_loss(const double* __restrict loss_db, std::size_t count,
                                              double offset_db, double scale,
                                              double* __restrict out) {
  constexpr double kLnTenOverTen = kLn10 / 10.0;
  for (std::size_t n = 0; n < count; ++n)
    out[n] = scale * exp_clamped((offset_db - loss_db[n]) * kLnTenOverTen);
}

std::string format_number(double value) {
  std::ostringstream text;
  text << value;
  return text.str();
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Parameters and conversions

std::string_view floor_loss_model_name(FloorLossModel model) {
  switch (model) {
    case FloorLossModel::paper:
      return "paper";
    case FloorLossModel::winner_a1:
      return "winner_a1";
  }
  return "unknown";
}

std::optional<FloorLossModel> parse_floor_loss_model(std::string_view name) {
  if (name == "paper") return FloorLossModel::paper;
  if (name == "winner_a1") return FloorLossModel::winner_a1;
  return std::nullopt;
}

void validate_channel_params(const ChannelParams& params) {
  const auto require = [](bool ok, const char* key, const char* rule, double value) {
    if (!ok) throw Error(std::string(key) + ": " + rule + ", got " + format_number(value));
  };
  require(params.carrier_ghz > 0.0 && std::isfinite(params.carrier_ghz), "channel.carrier_ghz",
          "must be a positive frequency", params.carrier_ghz);
  require(params.g1 >= 0.0 && std::isfinite(params.g1), "channel.g1", "must be >= 0 dB", params.g1);
  require(params.g2 >= 0.0 && std::isfinite(params.g2), "channel.g2", "must be >= 0 dB", params.g2);
  require(params.g3 >= 0.0 && std::isfinite(params.g3), "channel.g3", "must be >= 0 dB/m",
          params.g3);
  require(params.interior_wall_loss_db >= 0.0 && std::isfinite(params.interior_wall_loss_db),
          "channel.interior_wall_loss_db", "must be >= 0 dB", params.interior_wall_loss_db);
  require(std::isfinite(params.user_tx_dbm), "channel.user_tx_dbm", "must be finite",
          params.user_tx_dbm);
  require(std::isfinite(params.noise_dbm), "channel.noise_dbm", "must be finite", params.noise_dbm);
  require(params.bandwidth_mhz > 0.0 && std::isfinite(params.bandwidth_mhz),
          "channel.bandwidth_mhz", "must be positive", params.bandwidth_mhz);
}

double dbm_to_mw(double power_dbm) { return std::pow(10.0, power_dbm / 10.0); }
double mw_to_dbm(double power_mw) { return 10.0 * std::log10(power_mw); }
double db_to_linear(double ratio_db) { return std::pow(10.0, ratio_db / 10.0); }
double linear_to_db(double ratio) { return 10.0 * std::log10(ratio); }

// ---------------------------------------------------------------------------------------------
// UserColumns

void UserColumns::assign(const Building& building, std::span<const Vec3> users_m) {
  const std::size_t count = users_m.size();
  for (std::size_t n = 0; n < count; ++n) {
    if (!strictly_inside(building, users_m[n])) {
      std::ostringstream message;
      message << "user " << n << " at (" << users_m[n].x() << ", " << users_m[n].y() << ", "
              << users_m[n].z() << ") is not strictly inside the building";
      throw Error(message.str());
    }
  }
  x_m_.resize(count);
  y_m_.resize(count);
  z_m_.resize(count);
  floor_index_.resize(count);
  floor_height_m_ = building.floor_height_m();
  for (std::size_t n = 0; n < count; ++n) {
    x_m_[n] = users_m[n].x();
    y_m_[n] = users_m[n].y();
    z_m_[n] = users_m[n].z();
    floor_index_[n] = static_cast<double>(uavbs::floor_index(building, users_m[n].z()));
  }
}

// ---------------------------------------------------------------------------------------------
// FloorAwareOutdoorIndoorLoss

FloorAwareOutdoorIndoorLoss::FloorAwareOutdoorIndoorLoss(Building building, ChannelParams params)
    : building_(std::move(building)), params_(params) {
  validate_building(building_);
  validate_channel_params(params_);
  free_space_offset_db_ = 20.0 * std::log10(params_.carrier_ghz) + 32.4;  // eq. (3) without d
}

std::vector<ModelAttribute> FloorAwareOutdoorIndoorLoss::attributes() const {
  const Vec3& size = building_.size_m;
  return {
      {"channel.carrier_ghz", format_number(params_.carrier_ghz),
       "carrier frequency f (GHz), eq. (3)"},
      {"channel.g1", format_number(params_.g1), "building coefficient g1 (dB), eqs. (4), (5)"},
      {"channel.g2", format_number(params_.g2), "building coefficient g2 (dB), eqs. (4), (5)"},
      {"channel.g3", format_number(params_.g3),
       "in-building loss g3 (dB per indoor metre), eq. (6)"},
      {"channel.interior_wall_loss_db", format_number(params_.interior_wall_loss_db),
       "loss of each interior wall on the indoor segment (dB)"},
      {"channel.floor_loss", std::string(floor_loss_model_name(params_.floor_loss)),
       "floor penetration: \"paper\" (eq. 5) or \"winner_a1\" (17 + 4 (n_floor - 1) dB)"},
      {"building.size_m",
       "[" + format_number(size.x()) + ", " + format_number(size.y()) + ", " +
           format_number(size.z()) + "]",
       "building box [xb, yb, zb] (m)"},
      {"building.floors", std::to_string(building_.floors), "number of floors (hf = zb / floors)"},
      {"building.walls", std::to_string(building_.walls.size()) + " walls", "interior walls"},
  };
}

PathLossComponents FloorAwareOutdoorIndoorLoss::components(const Vec3& user_m,
                                                           const Vec3& uav_m) const {
  PathLossComponents result;
  const ExitPoint exit = building_exit_point(building_, user_m, uav_m);  // eq. (7)
  result.p_int_m = exit.point_m;
  result.d_out_m = (uav_m - exit.point_m).norm();  // eq. (8)
  result.d_in_m = (exit.point_m - user_m).norm();  // eq. (9)
  const double distance = result.d_out_m + result.d_in_m;
  const double height_difference = std::abs(uav_m.z() - user_m.z());
  result.theta_rad = height_difference == 0.0
                         ? 0.0
                         : std::asin(std::min(1.0, height_difference / distance));  // (10)
  result.n_floor = std::abs(floor_index(building_, user_m.z()) -
                            floor_index(building_, exit.point_m.z()));  // (11)

  const double sin_theta = std::sin(result.theta_rad);
  const double cos_theta = std::cos(result.theta_rad);
  result.pl_b_db = 20.0 * std::log10(params_.carrier_ghz * distance) + 32.4;            // eq. (3)
  result.pl_wall_db = params_.g1 + params_.g2 * (1.0 - cos_theta) * (1.0 - cos_theta);  // eq. (4)
  result.pl_in_db = params_.g3 * result.d_in_m;                                         // eq. (6)
  switch (params_.floor_loss) {
    case FloorLossModel::paper:  // eq. (5)
      result.pl_floor_db =
          result.n_floor * (params_.g1 + params_.g2 * (1.0 - sin_theta) * (1.0 - sin_theta));
      break;
    case FloorLossModel::winner_a1:
      result.pl_floor_db = result.n_floor >= 1 ? 17.0 + 4.0 * (result.n_floor - 1) : 0.0;
      break;
  }
  result.interior_walls_crossed =
      count_walls_crossed(building_.walls, user_m, uav_m - user_m, exit.fraction);
  result.pl_interior_walls_db = result.interior_walls_crossed * params_.interior_wall_loss_db;
  result.pl_db = result.pl_b_db + result.pl_wall_db + result.pl_in_db + result.pl_floor_db +
                 result.pl_interior_walls_db;  // eq. (2)
  return result;
}

void FloorAwareOutdoorIndoorLoss::path_loss_row_db(const Vec3& uav_m, const UserColumns& users,
                                                   std::span<double> path_loss_db) const {
  assert(path_loss_db.size() == users.size());
  assert(users.floor_height_m() == building_.floor_height_m());
  switch (params_.floor_loss) {
    case FloorLossModel::paper:
      path_loss_row_paper(building_, params_, free_space_offset_db_, uav_m, users, path_loss_db);
      break;
    case FloorLossModel::winner_a1:
      path_loss_row_winner_a1(building_, params_, free_space_offset_db_, uav_m, users,
                              path_loss_db);
      break;
  }
}

std::unique_ptr<PathLossModel> make_path_loss_model(const Building& building,
                                                    const ChannelParams& params) {
  return std::make_unique<FloorAwareOutdoorIndoorLoss>(building, params);
}

// ---------------------------------------------------------------------------------------------
// Link budget

void link_budget_row(std::span<const double> path_loss_db, const ChannelParams& params,
                     std::span<double> received_power_mw, std::span<double> snr_db,
                     std::span<double> snr_linear) {
  const std::size_t count = path_loss_db.size();
  assert(received_power_mw.empty() || received_power_mw.size() == count);
  assert(snr_db.empty() || snr_db.size() == count);
  assert(snr_linear.empty() || snr_linear.size() == count);
  const double* __restrict loss = path_loss_db.data();
  const double tx_dbm = params.user_tx_dbm;
  const double inverse_noise_mw = 1.0 / dbm_to_mw(params.noise_dbm);
  // P_r = 10^((P_I - PL) / 10) mW, eq. (15); SNR = P_r / sigma^2.
  if (!received_power_mw.empty()) {
    power_from_loss(loss, count, tx_dbm, 1.0, received_power_mw.data());
    if (!snr_linear.empty()) {
      const double* __restrict power = received_power_mw.data();
      double* __restrict snr = snr_linear.data();
      for (std::size_t n = 0; n < count; ++n) snr[n] = power[n] * inverse_noise_mw;
    }
  } else if (!snr_linear.empty()) {
    power_from_loss(loss, count, tx_dbm, inverse_noise_mw, snr_linear.data());
  }
  if (!snr_db.empty()) {
    double* __restrict out = snr_db.data();
    const double budget_db = tx_dbm - params.noise_dbm;
    for (std::size_t n = 0; n < count; ++n) out[n] = budget_db - loss[n];
  }
}

void compute_channel_row(const PathLossModel& model, const ChannelParams& params, const Vec3& uav_m,
                         const UserColumns& users, const ChannelRow& row) {
  model.path_loss_row_db(uav_m, users, row.path_loss_db);
  link_budget_row(row.path_loss_db, params, row.received_power_mw, row.snr_db, row.snr_linear);
}

}  // namespace marl::uavbs
