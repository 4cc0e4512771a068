#include "scenarios/uavbs/energy.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>

#include "framework/core/error.h"

namespace marl::uavbs {

namespace {

void require_positive(double value, const char* name) {
  if (!(value > 0.0) || !std::isfinite(value)) {
    std::ostringstream message;
    message << name << ": must be a positive number, got " << value;
    throw Error(message.str());
  }
}

}  // namespace

void validate_rotorcraft_params(const RotorcraftParams& params) {
  require_positive(params.profile_drag_coefficient, "energy.profile_drag_coefficient");
  require_positive(params.air_density_kg_m3, "energy.air_density_kg_m3");
  require_positive(params.rotor_solidity, "energy.rotor_solidity");
  require_positive(params.rotor_disc_area_m2, "energy.rotor_disc_area_m2");
  require_positive(params.blade_angular_velocity_rad_s, "energy.blade_angular_velocity_rad_s");
  require_positive(params.rotor_radius_m, "energy.rotor_radius_m");
  require_positive(params.tip_speed_m_s, "energy.tip_speed_m_s");
  require_positive(params.fuselage_drag_ratio, "energy.fuselage_drag_ratio");
  require_positive(params.mean_induced_velocity_m_s, "energy.mean_induced_velocity_m_s");
  require_positive(params.mass_kg, "energy.mass_kg");
  if (!(params.induced_power_correction >= 0.0)) {
    throw Error("energy.induced_power_correction: must be >= 0");
  }
}

double blade_profile_power_w(const RotorcraftParams& p) {
  const double omega_r = p.blade_angular_velocity_rad_s * p.rotor_radius_m;
  return p.profile_drag_coefficient / 8.0 * p.air_density_kg_m3 * p.rotor_solidity *
         p.rotor_disc_area_m2 * omega_r * omega_r * omega_r;  // eq. (18)
}

double induced_power_w(const RotorcraftParams& p) {
  const double weight = p.weight_n();
  return (1.0 + p.induced_power_correction) * weight * std::sqrt(weight) /
         std::sqrt(2.0 * p.air_density_kg_m3 * p.rotor_disc_area_m2);  // eq. (18)
}

double hover_power_w(const RotorcraftParams& p) {
  return blade_profile_power_w(p) + induced_power_w(p);
}

double propulsion_power_w(const RotorcraftParams& p, double speed_m_s) {
  const double v2 = speed_m_s * speed_m_s;
  const double tip2 = p.tip_speed_m_s * p.tip_speed_m_s;
  const double induced2 = p.mean_induced_velocity_m_s * p.mean_induced_velocity_m_s;
  const double blade_profile = blade_profile_power_w(p) * (1.0 + 3.0 * v2 / tip2);
  const double induced =
      induced_power_w(p) *
      std::sqrt(std::sqrt(1.0 + v2 * v2 / (4.0 * induced2 * induced2)) - v2 / (2.0 * induced2));
  const double parasite = 0.5 * p.fuselage_drag_ratio * p.air_density_kg_m3 * p.rotor_solidity *
                          p.rotor_disc_area_m2 * v2 * std::abs(speed_m_s);
  return blade_profile + induced + parasite;  // eq. (19)
}

double battery_energy_j(double capacity_mah, double voltage_v) {
  return capacity_mah * voltage_v * 3.6;  // mAh * V = 3.6 J
}

std::string_view move_energy_model_name(MoveEnergyModel model) {
  switch (model) {
    case MoveEnergyModel::paper:
      return "paper";
    case MoveEnergyModel::physical:
      return "physical";
  }
  return "unknown";
}

std::optional<MoveEnergyModel> parse_move_energy_model(std::string_view name) {
  if (name == "paper") return MoveEnergyModel::paper;
  if (name == "physical") return MoveEnergyModel::physical;
  return std::nullopt;
}

void validate_slot_energy_params(const SlotEnergyParams& params) {
  require_positive(params.slot_s, "episode.slot_s");
  require_positive(params.grid_step_m, "uav.grid_step_m");
  require_positive(params.speed_m_s, "uav.speed_m_s");
}

SlotEnergyCosts slot_energy_costs(const RotorcraftParams& rotorcraft,
                                  const SlotEnergyParams& slot) {
  const double hover_w = hover_power_w(rotorcraft);
  const double flight_w = propulsion_power_w(rotorcraft, slot.speed_m_s);
  SlotEnergyCosts costs;
  costs.hover_j = hover_w * slot.slot_s;
  switch (slot.move_model) {
    case MoveEnergyModel::paper:
      costs.move_j = flight_w * slot.slot_s;
      break;
    case MoveEnergyModel::physical: {
      const double flight_s = std::min(slot.slot_s, slot.grid_step_m / slot.speed_m_s);
      costs.move_j = flight_w * flight_s + hover_w * (slot.slot_s - flight_s);
      break;
    }
  }
  return costs;
}

EnergyCharge charge_energy(double remaining_j, double cost_j) {
  const double available = std::max(0.0, remaining_j);
  const double spent = std::min(available, std::max(0.0, cost_j));
  return {available - spent, spent};  // eq. (20): max(0, E - cost)
}

}  // namespace marl::uavbs
