#pragma once
// Outdoor-to-indoor path loss of the uavbs scenario (paper eqs. 2-11; docs section 2) and the
// link budget that turns it into received power and SNR (eq. 15).
//
// A PathLossModel is an interchangeable object, like ns-3's PropagationLossModel: the
// environment holds one through the interface and a configuration key picks the concrete
// model. A model offers two paths that agree to rounding:
//   - components(user, uav): every term of eq. (2) for one pair, computed literally from the
//     paper's equations (probes, traces, tests);
//   - path_loss_row_db(uav, users, out): the loss from one UAV to all N users, a
//     structure-of-arrays kernel without allocation or transcendental library calls, for the
//     environment's step (it recomputes only the rows of the UAVs that moved).

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "scenarios/uavbs/geometry.h"

namespace marl::uavbs {

// Penetration loss of the floors between user and exit point.
//   paper:     n_floor * (g1 + g2 (1 - sin theta)^2)       (eq. 5)
//   winner_a1: 17 + 4 (n_floor - 1) dB for n_floor >= 1, 0 for n_floor = 0 (WINNER II A1 floor
//              term, as an alternative that does not depend on the angle)
enum class FloorLossModel { paper, winner_a1 };
std::string_view floor_loss_model_name(FloorLossModel model);
std::optional<FloorLossModel> parse_floor_loss_model(std::string_view name);

// The channel's propagation and link-budget constants. The association and sensing thresholds
// (channel.sinr_threshold_db, channel.sensing_snr_db) are not here: the path loss and the link
// budget never read them; UavbsConfig holds them beside the association and observation code
// that does.
struct ChannelParams {
  double carrier_ghz = 2.0;            // channel.carrier_ghz: f_GHz of eq. (3)
  double g1 = 14.0;                    // channel.g1 (dB): eqs. (4), (5)
  double g2 = 15.0;                    // channel.g2 (dB): eqs. (4), (5)
  double g3 = 0.5;                     // channel.g3 (dB per indoor metre): eq. (6)
  double interior_wall_loss_db = 5.0;  // channel.interior_wall_loss_db: per interior wall
  double user_tx_dbm = 20.0;           // channel.user_tx_dbm: P_I, eq. (14)
  double noise_dbm = -120.0;           // channel.noise_dbm: sigma^2
  double bandwidth_mhz = 20.0;         // channel.bandwidth_mhz
  FloorLossModel floor_loss = FloorLossModel::paper;  // channel.floor_loss: "paper"|"winner_a1"
};

// Throws marl::Error for a non-positive carrier or bandwidth, negative g1..g3 or wall loss, or
// non-finite values.
void validate_channel_params(const ChannelParams& params);

// dB / linear conversions (powers in mW).
double dbm_to_mw(double power_dbm);
double mw_to_dbm(double power_mw);
double db_to_linear(double ratio_db);
double linear_to_db(double ratio);

// Every term of eq. (2) for one user-UAV pair.
struct PathLossComponents {
  double pl_db = 0.0;                 // total: pl_b + pl_wall + pl_in + pl_floor + interior walls
  double pl_b_db = 0.0;               // eq. (3), free space over d_out + d_in
  double pl_wall_db = 0.0;            // eq. (4), outer wall
  double pl_in_db = 0.0;              // eq. (6), indoor distance
  double pl_floor_db = 0.0;           // eq. (5) or the winner_a1 term
  double pl_interior_walls_db = 0.0;  // interior_walls_crossed * interior_wall_loss_db
  int n_floor = 0;                    // eq. (11), absolute value
  int interior_walls_crossed = 0;     // walls on the segment u -> P_int
  double theta_rad = 0.0;             // eq. (10)
  double d_out_m = 0.0;               // eq. (8)
  double d_in_m = 0.0;                // eq. (9)
  Vec3 p_int_m = Vec3::Zero();        // eq. (7), generalised (geometry.h)
};

// User positions as structure of arrays (x, y, z, floor index), the row kernel's input. Users
// must lie strictly inside the building the columns are built for (the model's building);
// assign() throws marl::Error otherwise.
class UserColumns {
 public:
  UserColumns() = default;
  UserColumns(const Building& building, std::span<const Vec3> users_m) {
    assign(building, users_m);
  }
  // Reuses the buffers (no allocation once the capacity suffices).
  void assign(const Building& building, std::span<const Vec3> users_m);

  std::size_t size() const { return x_m_.size(); }
  std::span<const double> x_m() const { return x_m_; }
  std::span<const double> y_m() const { return y_m_; }
  std::span<const double> z_m() const { return z_m_; }
  // floor(z / hf) as a double (eq. 11's first term).
  std::span<const double> floor_index() const { return floor_index_; }
  double floor_height_m() const { return floor_height_m_; }

 private:
  std::vector<double> x_m_, y_m_, z_m_, floor_index_;
  double floor_height_m_ = 0.0;
};

// A documented parameter of a model, for `marl list` and traces (ns-3's attributes).
struct ModelAttribute {
  std::string name;   // the configuration key
  std::string value;  // the value in use, as text
  std::string description;
};

class PathLossModel {
 public:
  virtual ~PathLossModel() = default;

  virtual std::string_view name() const = 0;
  virtual std::vector<ModelAttribute> attributes() const = 0;

  // Every term for a user (strictly inside the building) and a UAV (outside it).
  virtual PathLossComponents components(const Vec3& user_m, const Vec3& uav_m) const = 0;
  virtual double path_loss_db(const Vec3& user_m, const Vec3& uav_m) const {
    return components(user_m, uav_m).pl_db;
  }

  // path_loss_db[n] = PL (dB) from the UAV at uav_m to user n, for all users.size() users;
  // path_loss_db.size() must be users.size(). No allocation.
  virtual void path_loss_row_db(const Vec3& uav_m, const UserColumns& users,
                                std::span<double> path_loss_db) const = 0;
};

// The paper's floor-aware outdoor-to-indoor model (eqs. 2-11), with optional interior walls.
// Attributes: channel.carrier_ghz, channel.g1, channel.g2, channel.g3,
// channel.interior_wall_loss_db, channel.floor_loss, building.size_m, building.floors,
// building.walls (the other ChannelParams fields belong to the link budget, not to this model).
class FloorAwareOutdoorIndoorLoss final : public PathLossModel {
 public:
  FloorAwareOutdoorIndoorLoss(Building building, ChannelParams params);

  std::string_view name() const override { return "floor_aware_outdoor_indoor"; }
  std::vector<ModelAttribute> attributes() const override;
  PathLossComponents components(const Vec3& user_m, const Vec3& uav_m) const override;
  void path_loss_row_db(const Vec3& uav_m, const UserColumns& users,
                        std::span<double> path_loss_db) const override;

  const Building& building() const { return building_; }
  const ChannelParams& params() const { return params_; }

 private:
  Building building_;
  ChannelParams params_;
  double free_space_offset_db_ = 0.0;  // 20 log10(f_GHz) + 32.4
};

// The model for a building and channel configuration (validates both).
std::unique_ptr<PathLossModel> make_path_loss_model(const Building& building,
                                                    const ChannelParams& params);

// ---------------------------------------------------------------------------------------------
// Link budget (eq. 15, SNR = P_r / sigma^2)

// Output buffers of one UAV's row; every non-empty span must have users.size() entries.
struct ChannelRow {
  std::span<double> path_loss_db;       // required
  std::span<double> received_power_mw;  // P_r,nm = P_I 10^(-PL/10), eq. (15)
  std::span<double> snr_db;             // P_I - PL - sigma^2 in dB
  std::span<double> snr_linear;         // P_r,nm / sigma^2
};

// From a row of path losses, fills the non-empty outputs among received_power_mw, snr_db and
// snr_linear (each of path_loss_db.size() entries). No allocation.
void link_budget_row(std::span<const double> path_loss_db, const ChannelParams& params,
                     std::span<double> received_power_mw, std::span<double> snr_db,
                     std::span<double> snr_linear);

// path_loss_row_db followed by link_budget_row.
void compute_channel_row(const PathLossModel& model, const ChannelParams& params, const Vec3& uav_m,
                         const UserColumns& users, const ChannelRow& row);

}  // namespace marl::uavbs
