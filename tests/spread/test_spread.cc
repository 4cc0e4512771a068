// The spread scenario: physics, reward, observation layout and the environment contract.

#include <gtest/gtest.h>

#include <cmath>

#include "framework/cli/check_env.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/spread/spread.h"

namespace marl {
namespace {

using scenarios::SpreadConfig;
using scenarios::SpreadEnv;
using scenarios::SpreadState;

SpreadState two_agents(scenarios::Vec2 a, scenarios::Vec2 b) {
  SpreadState s;
  s.agent_pos = {a, b};
  s.agent_vel = {{0, 0}, {0, 0}};
  s.landmark_pos = {{0, 0}, {0.5, 0.5}};
  return s;
}

TEST(Spread, MovesAreForcesOnAUnitMassWithDampingAndEuler) {
  SpreadConfig c;
  SpreadState s = two_agents({-0.5, -0.5}, {0.5, 0.5});
  // From rest, "right" for agent 0, "up" for agent 1: v = 5 * 0.1 = 0.5, p += 0.5 * 0.1.
  SpreadState n = scenarios::spread_physics_step(s, {2, 4}, c);
  EXPECT_NEAR(n.agent_vel[0].x, 0.5, 1e-12);
  EXPECT_NEAR(n.agent_vel[0].y, 0.0, 1e-12);
  EXPECT_NEAR(n.agent_pos[0].x, -0.45, 1e-12);
  EXPECT_NEAR(n.agent_vel[1].y, 0.5, 1e-12);
  EXPECT_NEAR(n.agent_pos[1].y, 0.55, 1e-12);
  // No-op: the velocity decays by 1 - 0.25 and the particle coasts.
  SpreadState m = scenarios::spread_physics_step(n, {0, 0}, c);
  EXPECT_NEAR(m.agent_vel[0].x, 0.375, 1e-12);
  EXPECT_NEAR(m.agent_pos[0].x, -0.45 + 0.0375, 1e-12);
  // Left and down are the opposite directions.
  SpreadState l = scenarios::spread_physics_step(s, {1, 3}, c);
  EXPECT_NEAR(l.agent_vel[0].x, -0.5, 1e-12);
  EXPECT_NEAR(l.agent_vel[1].y, -0.5, 1e-12);
  // The input is untouched (a pure function).
  EXPECT_EQ(s.agent_pos[0].x, -0.5);
  EXPECT_EQ(s.agent_vel[0].x, 0.0);
}

TEST(Spread, OverlappingAgentsArePushedApart) {
  SpreadConfig c;
  SpreadState s = two_agents({0.0, 0.0}, {0.1, 0.0});
  SpreadState n = scenarios::spread_physics_step(s, {0, 0}, c);
  EXPECT_LT(n.agent_vel[0].x, 0.0);
  EXPECT_GT(n.agent_vel[1].x, 0.0);
  EXPECT_NEAR(n.agent_vel[0].x, -n.agent_vel[1].x, 1e-12);
  c.contact_forces = false;
  SpreadState f = scenarios::spread_physics_step(s, {0, 0}, c);
  EXPECT_EQ(f.agent_vel[0].x, 0.0);
}

// MPE's soft contact by hand (k = contact_margin 1e-3, dist_min = 2 * agent_radius = 0.3, force
// 100, dt 0.1, from rest): the force on each agent is 100 * k * softplus(-(dist - dist_min) / k)
// along the line between the centres, and v = force * dt.
//   dist 0.1:    z = 200 (> 30: softplus(z) = z), penetration 0.2, force 20, v = 2.0, dx = 0.2;
//   dist 0.2999: z = 0.1, penetration 1e-3 * ln(1 + e^0.1) = 7.443967e-4, force 0.07443967,
//                v = 0.007443967.
TEST(Spread, ContactForceIsMpesSoftPenetrationWorkedByHand) {
  SpreadConfig c;
  SpreadState deep = two_agents({0.0, 0.0}, {0.1, 0.0});
  SpreadState n = scenarios::spread_physics_step(deep, {0, 0}, c);
  EXPECT_NEAR(n.agent_vel[0].x, -2.0, 1e-9);
  EXPECT_NEAR(n.agent_vel[1].x, 2.0, 1e-9);
  EXPECT_NEAR(n.agent_pos[0].x, -0.2, 1e-9);
  EXPECT_NEAR(n.agent_pos[1].x, 0.3, 1e-9);
  EXPECT_EQ(n.agent_vel[0].y, 0.0);
  // Along a diagonal the same magnitude splits over the axes: 3-4-5 offset of length 0.1.
  SpreadState diagonal = two_agents({0.0, 0.0}, {0.06, 0.08});
  SpreadState d = scenarios::spread_physics_step(diagonal, {0, 0}, c);
  EXPECT_NEAR(d.agent_vel[0].x, -2.0 * 0.6, 1e-9);
  EXPECT_NEAR(d.agent_vel[0].y, -2.0 * 0.8, 1e-9);
  SpreadState grazing = two_agents({0.0, 0.0}, {0.2999, 0.0});
  SpreadState g = scenarios::spread_physics_step(grazing, {0, 0}, c);
  EXPECT_NEAR(g.agent_vel[0].x, -0.007443967, 1e-9);
  EXPECT_NEAR(g.agent_vel[1].x, 0.007443967, 1e-9);
  // The contact adds to the action's force: "right" (5 * 0.1 = 0.5) against the push (-2.0).
  SpreadState pushed = scenarios::spread_physics_step(deep, {2, 0}, c);
  EXPECT_NEAR(pushed.agent_vel[0].x, 0.5 - 2.0, 1e-9);
}

TEST(Spread, RewardIsMinusCoverageDistanceMinusOnePerCollidingPair) {
  SpreadConfig c;
  // Each agent on a landmark, far apart: reward 0.
  EXPECT_NEAR(scenarios::spread_reward(two_agents({0, 0}, {0.5, 0.5}), c), 0.0, 1e-12);
  // Both at the first landmark, overlapping: distance sqrt(0.5) to the other landmark, one collision.
  SpreadState s = two_agents({0, 0}, {0.1, 0});
  EXPECT_EQ(scenarios::spread_collisions(s, c), 1);
  const double d = std::hypot(0.4, 0.5);
  EXPECT_NEAR(scenarios::spread_reward(s, c), -(0.0 + d) - 1.0, 1e-12);
  // Three agents in one spot: three colliding pairs.
  SpreadState t;
  t.agent_pos = {{0, 0}, {0, 0.01}, {0.01, 0}};
  t.agent_vel.assign(3, {});
  t.landmark_pos = {{0, 0}, {0, 0}, {0, 0}};
  EXPECT_EQ(scenarios::spread_collisions(t, c), 3);
}

TEST(Spread, ObservationsAreVelocityPositionRelativeLandmarksAndOthersStateIsTheirConcatenation) {
  SpreadConfig c;
  c.agents = 2;
  SpreadEnv env(c);
  ASSERT_EQ(env.spec().obs_dim, 4 + 4 + 2);
  ASSERT_EQ(env.spec().state_dim, 2 * env.spec().obs_dim);
  ASSERT_EQ(env.spec().num_actions, 5);
  SpreadState s = two_agents({0.2, -0.3}, {-0.6, 0.4});
  s.agent_vel[0] = {0.1, 0.2};
  const std::vector<int> noop = {0, 0};
  env.reset(1);
  env.set_state(s);
  const StepView v = env.step(noop);
  const SpreadState& now = env.state();
  const float* o = v.observations.data();
  EXPECT_FLOAT_EQ(o[0], static_cast<float>(now.agent_vel[0].x));
  EXPECT_FLOAT_EQ(o[1], static_cast<float>(now.agent_vel[0].y));
  EXPECT_FLOAT_EQ(o[2], static_cast<float>(now.agent_pos[0].x));
  EXPECT_FLOAT_EQ(o[3], static_cast<float>(now.agent_pos[0].y));
  EXPECT_FLOAT_EQ(o[4], static_cast<float>(now.landmark_pos[0].x - now.agent_pos[0].x));
  EXPECT_FLOAT_EQ(o[7], static_cast<float>(now.landmark_pos[1].y - now.agent_pos[0].y));
  EXPECT_FLOAT_EQ(o[8], static_cast<float>(now.agent_pos[1].x - now.agent_pos[0].x));
  EXPECT_FLOAT_EQ(o[9], static_cast<float>(now.agent_pos[1].y - now.agent_pos[0].y));
  const float* o1 = o + env.spec().obs_dim;
  EXPECT_FLOAT_EQ(o1[8], static_cast<float>(now.agent_pos[0].x - now.agent_pos[1].x));
  ASSERT_EQ(v.state.size(), v.observations.size());
  for (std::size_t i = 0; i < v.state.size(); ++i) EXPECT_EQ(v.state[i], v.observations[i]);
  // Shared reward for every agent.
  EXPECT_FLOAT_EQ(v.rewards[0], static_cast<float>(scenarios::spread_reward(now, c)));
  EXPECT_EQ(v.rewards[0], v.rewards[1]);
}

TEST(Spread, EpisodesStartInTheSquareAtRestAndAreTruncatedAfter25Steps) {
  SpreadEnv env(SpreadConfig{});
  env.reset(7);
  for (const auto& p : env.state().agent_pos) {
    EXPECT_LE(std::abs(p.x), 1.0);
    EXPECT_LE(std::abs(p.y), 1.0);
  }
  for (const auto& v : env.state().agent_vel) EXPECT_EQ(v.x, 0.0);
  const std::vector<int> actions = {1, 2, 3};
  StepView v;
  for (int t = 0; t < 25; ++t) {
    v = env.step(actions);
    EXPECT_EQ(v.truncated, t == 24);
    EXPECT_FALSE(v.terminated);
  }
}

TEST(Spread, PassesCheckEnv) {
  const auto& info = registries().scenarios.get("spread");
  const config::Params params = validate_scenario_table(info, config::Table{});
  const auto checks = check_environment([&] { return info.make(params, 1); }, 5, 3);
  ASSERT_FALSE(checks.empty());
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

}  // namespace
}  // namespace marl
