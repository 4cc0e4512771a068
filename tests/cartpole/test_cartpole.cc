// The cartpole scenario (CartPole-v1): Gymnasium's Euler step, the failure thresholds, a reward
// of 1 on every step, truncation at max_steps, seeded resets and the environment contract. (DQN
// learning it: DqnLearning.CartPoleFinalGreedyReturnExceeds100, tests/dqn/.)

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "framework/cli/check_env.h"
#include "framework/core/error.h"
#include "scenarios/cartpole/cartpole.h"

namespace marl {
namespace {

using scenarios::CartPole;
using scenarios::CartPoleConstants;
using scenarios::CartPoleState;

TEST(CartPole, OneStepIsGymnasiumsExplicitEulerUpdate) {
  const CartPoleConstants c;
  // From rest, pushed right: Gymnasium's CartPole-v1 gives [0, 0.19512195, 0, -0.29268293].
  const CartPoleState right = scenarios::cartpole_step({}, true, c);
  EXPECT_DOUBLE_EQ(right.x_m, 0.0);
  EXPECT_NEAR(right.x_dot_mps, 0.19512195, 1e-8);
  EXPECT_DOUBLE_EQ(right.theta_rad, 0.0);
  EXPECT_NEAR(right.theta_dot_radps, -0.29268293, 1e-8);
  // Pushed left: the mirror image.
  const CartPoleState left = scenarios::cartpole_step({}, false, c);
  EXPECT_NEAR(left.x_dot_mps, -right.x_dot_mps, 1e-15);
  EXPECT_NEAR(left.theta_dot_radps, -right.theta_dot_radps, 1e-15);
  // Positions advance with the old velocities (explicit Euler, tau = 0.02 s).
  const CartPoleState moving = scenarios::cartpole_step({0.1, 1.0, 0.02, 0.5}, true, c);
  EXPECT_DOUBLE_EQ(moving.x_m, 0.1 + 0.02 * 1.0);
  EXPECT_DOUBLE_EQ(moving.theta_rad, 0.02 + 0.02 * 0.5);
}

TEST(CartPole, FailsPastTwoPointFourMetresOrTwelveDegrees) {
  const CartPoleConstants c;
  EXPECT_FALSE(scenarios::cartpole_failed({2.4, 0, 0, 0}, c));
  EXPECT_FALSE(scenarios::cartpole_failed({-2.4, 0, 0.2, 0}, c));
  EXPECT_TRUE(scenarios::cartpole_failed({2.41, 0, 0, 0}, c));
  EXPECT_TRUE(scenarios::cartpole_failed({-2.41, 0, 0, 0}, c));
  const double twelve_degrees = 12.0 * M_PI / 180.0;
  EXPECT_FALSE(scenarios::cartpole_failed({0, 0, twelve_degrees - 1e-9, 0}, c));
  EXPECT_TRUE(scenarios::cartpole_failed({0, 0, twelve_degrees + 1e-9, 0}, c));
  EXPECT_TRUE(scenarios::cartpole_failed({0, 0, -twelve_degrees - 1e-9, 0}, c));
}

TEST(CartPole, ResetsAreSeededAndStartWithinFiveHundredthsOfRest) {
  CartPole env(500);
  const StepView first = env.reset(7);
  const std::vector<float> observation(first.observations.begin(), first.observations.end());
  ASSERT_EQ(observation.size(), 4u);
  for (float value : observation) {
    EXPECT_GE(value, -0.05f);
    EXPECT_LE(value, 0.05f);
  }
  EXPECT_EQ(first.rewards[0], 0.0f);
  EXPECT_FALSE(first.terminated || first.truncated);
  const StepView again = env.reset(7);
  EXPECT_EQ(std::vector<float>(again.observations.begin(), again.observations.end()), observation);
  const StepView other = env.reset(8);
  EXPECT_NE(std::vector<float>(other.observations.begin(), other.observations.end()), observation);
}

TEST(CartPole, EveryStepRewardsOneAndEpisodesAreTruncatedAtMaxSteps) {
  // Alternate pushes keep the pole up for 10 steps: truncated, not terminated, 1 per step.
  CartPole env(10);
  env.reset(3);
  StepView view;
  for (int t = 0; t < 10; ++t) {
    const std::vector<int> action{t % 2};
    view = env.step(action);
    EXPECT_EQ(view.rewards[0], 1.0f) << t;
    if (t < 9) EXPECT_FALSE(view.terminated || view.truncated) << t;
  }
  EXPECT_TRUE(view.truncated);
  EXPECT_FALSE(view.terminated);
  EXPECT_EQ(env.metrics().scalars.at("balanced_steps"), 10.0);
  try {
    env.step(std::vector<int>{0});
    ADD_FAILURE() << "a step after the end was accepted";
  } catch (const Error& error) {
    EXPECT_THAT(error.what(), ::testing::HasSubstr("cartpole: step() after the episode ended"));
  }
}

TEST(CartPole, AlwaysPushingRightFailsWithARewardOnTheLastStep) {
  CartPole env(500);
  env.reset(1);
  StepView view;
  int steps = 0;
  while (!(view.terminated || view.truncated) && steps < 500) {
    view = env.step(std::vector<int>{1});
    ++steps;
    EXPECT_EQ(view.rewards[0], 1.0f) << steps;
  }
  EXPECT_TRUE(view.terminated);
  EXPECT_FALSE(view.truncated);
  EXPECT_LT(steps, 50);
  EXPECT_TRUE(scenarios::cartpole_failed(env.state(), CartPoleConstants{}));
  EXPECT_EQ(env.metrics().scalars.at("balanced_steps"), steps);
}

TEST(CartPole, PassesCheckEnv) {
  const auto checks = check_environment([] { return std::make_unique<CartPole>(500); }, 10, 1);
  ASSERT_FALSE(checks.empty());
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

}  // namespace
}  // namespace marl
