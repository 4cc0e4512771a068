#include "scenarios/cartpole/cartpole.h"

#include <cmath>

#include "framework/config/bound_schema.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"

namespace marl::scenarios {

CartPoleState cartpole_step(const CartPoleState& s, bool push_right, const CartPoleConstants& c) {
  const double force = push_right ? c.force_n : -c.force_n;
  const double total_mass = c.cart_mass_kg + c.pole_mass_kg;
  const double pole_mass_length = c.pole_mass_kg * c.pole_half_length_m;
  const double cos_theta = std::cos(s.theta_rad);
  const double sin_theta = std::sin(s.theta_rad);
  const double temp = (force + pole_mass_length * s.theta_dot_radps * s.theta_dot_radps * sin_theta) / total_mass;
  const double theta_acc = (c.gravity_mps2 * sin_theta - cos_theta * temp) /
                           (c.pole_half_length_m * (4.0 / 3.0 - c.pole_mass_kg * cos_theta * cos_theta / total_mass));
  const double x_acc = temp - pole_mass_length * theta_acc * cos_theta / total_mass;
  // Explicit Euler: positions advance with the old velocities.
  CartPoleState next;
  next.x_m = s.x_m + c.tau_s * s.x_dot_mps;
  next.x_dot_mps = s.x_dot_mps + c.tau_s * x_acc;
  next.theta_rad = s.theta_rad + c.tau_s * s.theta_dot_radps;
  next.theta_dot_radps = s.theta_dot_radps + c.tau_s * theta_acc;
  return next;
}

bool cartpole_failed(const CartPoleState& s, const CartPoleConstants& c) {
  return s.x_m < -c.x_threshold_m || s.x_m > c.x_threshold_m || s.theta_rad < -c.theta_threshold_rad ||
         s.theta_rad > c.theta_threshold_rad;
}

CartPole::CartPole(int max_steps) {
  spec_.name = "cartpole";
  spec_.num_agents = 1;
  spec_.obs_dim = 4;
  spec_.num_actions = 2;
  spec_.horizon = max_steps;
  spec_.observation_fields = {{"x_m", 0, 1, "cart position"},
                              {"x_dot_mps", 1, 1, "cart velocity"},
                              {"theta_rad", 2, 1, "pole angle"},
                              {"theta_dot_radps", 3, 1, "pole angular velocity"}};
  spec_.action_names = {"push_left", "push_right"};
  buffers_.resize(spec_);
  std::fill(buffers_.masks.begin(), buffers_.masks.end(), 1);  // both pushes are always legal
}

StepView CartPole::view() const { return buffers_.view(step_, terminated_, truncated_); }

StepView CartPole::reset(std::uint64_t seed) {
  Rng rng(seed);
  // Gymnasium: every state variable uniform in [-0.05, 0.05].
  state_ = {rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)};
  step_ = 0;
  terminated_ = truncated_ = false;
  buffers_.rewards[0] = 0.0f;
  buffers_.observations = {static_cast<float>(state_.x_m), static_cast<float>(state_.x_dot_mps),
                   static_cast<float>(state_.theta_rad), static_cast<float>(state_.theta_dot_radps)};
  return view();
}

StepView CartPole::step(std::span<const int> actions) {
  if (terminated_ || truncated_) throw Error("cartpole: step() after the episode ended; call reset()");
  check_joint_action(spec_, buffers_.masks, actions, step_);
  state_ = cartpole_step(state_, actions[0] == 1, constants_);
  ++step_;
  terminated_ = cartpole_failed(state_, constants_);
  truncated_ = !terminated_ && step_ >= spec_.horizon;
  buffers_.rewards[0] = 1.0f;  // also on the step that fails, as in Gymnasium
  buffers_.observations = {static_cast<float>(state_.x_m), static_cast<float>(state_.x_dot_mps),
                   static_cast<float>(state_.theta_rad), static_cast<float>(state_.theta_dot_radps)};
  return view();
}

EpisodeMetrics CartPole::metrics() const {
  EpisodeMetrics metrics;
  metrics.scalars["balanced_steps"] = step_;
  return metrics;
}

namespace {

ScenarioInfo cartpole_info() {
  using namespace config;
  ScenarioInfo info;
  info.name = "cartpole";
  info.description = "CartPole-v1 (Gymnasium's dynamics, thresholds and 500-step truncation); one agent";
  struct Settings {
    int max_steps = 500;
  };
  static const BoundSchema<Settings> bound = [] {
    BoundSchema<Settings> s;
    s.bind("max_steps", &Settings::max_steps, "truncation horizon (CartPole-v1: 500)").range(1, 100000);
    return s;
  }();
  info.params = bound.schema();
  info.make = [](const Params& params, std::uint64_t) { return std::make_unique<CartPole>(bound.make(params).max_steps); };
  return info;
}

}  // namespace

MARL_REGISTER_SCENARIO(cartpole_info);

}  // namespace marl::scenarios
