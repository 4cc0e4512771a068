#pragma once
// The multi-agent particle "simple spread" task (Lowe et al. 2017, the MPE suite), written from
// its published description: N agents and N landmarks in the plane, positions drawn uniformly
// in [-1, 1]^2, agents start at rest. Each step every agent picks one of 5 moves (no-op, left,
// right, down, up), which applies a unit direction times `sensitivity` (MPE: 5) as a force on a
// unit mass; velocity is damped by 0.25 and integrated with dt = 0.1. Agents (radius 0.15)
// that overlap also push each other apart with MPE's soft contact force. Every agent gets the
// shared reward  -sum_l min_a |p_a - q_l|  -  (number of colliding agent pairs); episodes are
// truncated after 25 steps.
//
// Observation of agent a: own velocity (2), own position (2), landmark positions relative to
// the agent (2N), other agents' positions relative to it (2(N-1)) in agent order. (MPE's
// communication channel, silent in this task, is left out.) The global state is the
// concatenation of all agents' observations.

#include <cstdint>
#include <vector>

#include "framework/core/env.h"

namespace marl::scenarios {

struct SpreadConfig {
  int agents = 3;
  int max_steps = 25;
  double damping = 0.25;
  double dt = 0.1;
  double sensitivity = 5.0;  // force per unit action (MPE's default agent acceleration)
  double agent_radius = 0.15;
  double collision_penalty = 1.0;
  bool contact_forces = true;
  double contact_force = 100.0;   // MPE: 1e2
  double contact_margin = 1e-3;   // MPE: 1e-3
};

struct Vec2 {
  double x = 0, y = 0;
};

struct SpreadState {
  std::vector<Vec2> agent_pos, agent_vel, landmark_pos;
};

// The 5 moves as unit directions: 0 no-op, 1 left (-x), 2 right (+x), 3 down (-y), 4 up (+y).
Vec2 spread_action_direction(int action);

// One physics step, a pure function: forces from the actions (and contacts), then
// v <- v * (1 - damping) + force * dt (unit mass), p <- p + v * dt.
SpreadState spread_physics_step(const SpreadState& state, const std::vector<int>& actions, const SpreadConfig& config);

// Number of agent pairs closer than two radii.
int spread_collisions(const SpreadState& state, const SpreadConfig& config);
// Sum over landmarks of the distance to the closest agent.
double spread_coverage_distance(const SpreadState& state);
// The shared reward of a state: -coverage distance - penalty * collisions.
double spread_reward(const SpreadState& state, const SpreadConfig& config);

class SpreadEnv final : public MultiAgentEnv {
 public:
  explicit SpreadEnv(SpreadConfig config);
  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override;
  StepView step(std::span<const int> actions) override;
  EpisodeMetrics metrics() const override;

  const SpreadState& state() const { return state_; }
  // Replaces the physical state (tests).
  void set_state(const SpreadState& state);
  const SpreadConfig& config() const { return config_; }

 private:
  void write_observations();
  StepView view() const;

  SpreadConfig config_;
  EnvSpec spec_;
  SpreadState state_;
  int step_ = 0;
  bool truncated_ = false;
  double reward_sum_ = 0, distance_sum_ = 0;
  int collision_sum_ = 0;
  StepBuffers buffers_;  // global state: buffers_.state
};

}  // namespace marl::scenarios
