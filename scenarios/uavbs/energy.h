#pragma once
// Rotary-wing power model of the UAV-BSs (paper eqs. 18-20, Table IV; docs section 4).

#include <optional>
#include <string_view>

namespace marl::uavbs {

inline constexpr double kStandardGravity_m_s2 = 9.80665;

// Table IV (DJI Phantom 4 Pro v2.0).
struct RotorcraftParams {
  double profile_drag_coefficient = 0.012;    // delta
  double air_density_kg_m3 = 1.225;           // rho
  double rotor_solidity = 0.05;               // s
  double rotor_disc_area_m2 = 0.503;          // A
  double blade_angular_velocity_rad_s = 300;  // Omega
  double rotor_radius_m = 0.4;                // R
  double tip_speed_m_s = 120;                 // V_tip
  double fuselage_drag_ratio = 0.6;           // d0
  double mean_induced_velocity_m_s = 4.03;    // V_i (hovering)
  double induced_power_correction = 0.1;      // k
  double mass_kg = 1.375;                     // aircraft with battery and propellers (1,375 g)

  double weight_n() const { return mass_kg * kStandardGravity_m_s2; }  // W in eqs. (18), (19)
};

// Throws marl::Error when a parameter is not positive (k may be 0).
void validate_rotorcraft_params(const RotorcraftParams& params);

// Eq. (18): (delta / 8) rho s A Omega^3 R^3.
double blade_profile_power_w(const RotorcraftParams& params);
// Eq. (18): (1 + k) W^(3/2) / sqrt(2 rho A).
double induced_power_w(const RotorcraftParams& params);
// Eq. (18): P_h = blade profile + induced.
double hover_power_w(const RotorcraftParams& params);
// Eq. (19): P_p(V) = P0 (1 + 3 V^2 / V_tip^2) + P_i (sqrt(1 + V^4 / (4 V_i^4)) - V^2 / (2
// V_i^2))^(1/2)
//           + (1/2) d0 rho s A V^3; P_p(0) = P_h.
double propulsion_power_w(const RotorcraftParams& params, double speed_m_s);

// E0 = capacity (mAh) * voltage (V) * 3.6 J.
double battery_energy_j(double capacity_mah, double voltage_v);

// How a moving UAV is charged (energy.move_model).
//   paper:    P_p(V) for the whole slot (eq. 20 as written);
//   physical: P_p(V) for the flight time g / V, P_h for the rest of the slot.
enum class MoveEnergyModel { paper, physical };
std::string_view move_energy_model_name(MoveEnergyModel model);
std::optional<MoveEnergyModel> parse_move_energy_model(std::string_view name);

struct SlotEnergyParams {
  double slot_s = 30.0;      // episode.slot_s (delta_t)
  double grid_step_m = 5.0;  // uav.grid_step_m: distance of one move
  double speed_m_s = 20.0;   // flight speed V
  MoveEnergyModel move_model = MoveEnergyModel::paper;
};

// Throws marl::Error for a non-positive slot, step or speed.
void validate_slot_energy_params(const SlotEnergyParams& params);

// The energy of one slot (J), eq. (20) before clipping.
struct SlotEnergyCosts {
  double hover_j = 0.0;  // hovering or associating: P_h * delta_t
  double move_j = 0.0;   // one grid step, by the move model
};
SlotEnergyCosts slot_energy_costs(const RotorcraftParams& rotorcraft, const SlotEnergyParams& slot);

// Eq. (20): the remaining energy max(0, E - cost) and what was actually spent (min(E, cost)).
struct EnergyCharge {
  double remaining_j = 0.0;
  double spent_j = 0.0;
};
EnergyCharge charge_energy(double remaining_j, double cost_j);

}  // namespace marl::uavbs
