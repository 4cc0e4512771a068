#pragma once
// CartPole-v1 exactly as Gymnasium defines it: the constants, the explicit Euler integration
// ("euler" kinematics, Gymnasium's default), the termination
// thresholds (|x| > 2.4 m, |theta| > 12 degrees), a reward of 1 for every step including the
// last, and truncation after 500 steps. One agent, two actions (0 push left, 1 push right).

#include <array>
#include <cstdint>
#include <vector>

#include "framework/config/params.h"
#include "framework/core/env.h"

namespace marl::scenarios {

struct CartPoleState {
  double x_m = 0, x_dot_mps = 0, theta_rad = 0, theta_dot_radps = 0;
};

struct CartPoleConstants {
  double gravity_mps2 = 9.8;
  double cart_mass_kg = 1.0;
  double pole_mass_kg = 0.1;
  double pole_half_length_m = 0.5;  // Gymnasium's `length` is half the pole's length
  double force_n = 10.0;
  double tau_s = 0.02;
  double x_threshold_m = 2.4;
  double theta_threshold_rad = 12.0 * 2.0 * 3.14159265358979323846 / 360.0;
};

// One Euler step of the cart-pole equations of motion (Barto, Sutton & Anderson, 1983, as
// Gymnasium writes them); `push_right` is action 1.
CartPoleState cartpole_step(const CartPoleState& state, bool push_right, const CartPoleConstants& constants);
bool cartpole_failed(const CartPoleState& state, const CartPoleConstants& constants);

class CartPole final : public MultiAgentEnv {
 public:
  explicit CartPole(int max_steps);
  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override;
  StepView step(std::span<const int> actions) override;
  EpisodeMetrics metrics() const override;

  const CartPoleState& state() const { return state_; }

 private:
  StepView view() const;
  EnvSpec spec_;
  CartPoleConstants constants_;
  CartPoleState state_;
  int step_ = 0;
  bool terminated_ = false, truncated_ = false;
  StepBuffers buffers_;
};

}  // namespace marl::scenarios
