// matrix_game with other_games: the QMIX paper's two-step game (configs/matrix_game/two_step.toml)
// step by step, and its configuration errors.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/cli/check_env.h"
#include "framework/config/loader.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<MultiAgentEnv> two_step_game(const std::vector<std::string>& sets = {}) {
  const Experiment experiment = load_experiment("configs/matrix_game/two_step.toml", sets);
  return experiment.scenario->make(experiment.scenario_params, 1);
}

TEST(MatrixGame, TheTwoStepGameOpensWithAChoiceThatPaysNothingAndEndsInATerminalState) {
  const auto env = two_step_game();
  const EnvSpec& spec = env->spec();
  EXPECT_EQ(spec.horizon, 2);
  EXPECT_EQ(spec.num_actions, 2);
  EXPECT_EQ(spec.state_dim, 3);  // one-hot: choosing, game 0, game 1
  EXPECT_EQ(spec.obs_dim, 5);    // bias, time and the same one-hot
  for (const int game : {0, 1}) {
    StepView view = env->reset(1);
    EXPECT_EQ(std::vector<float>(view.state.begin(), view.state.end()), (std::vector<float>{1, 0, 0}));
    const std::vector<int> choice{game, 1};
    view = env->step(choice);
    EXPECT_EQ(view.rewards[0], 0.0f);
    EXPECT_FALSE(view.terminated || view.truncated);
    EXPECT_EQ(view.state[1 + game], 1.0f);
    EXPECT_EQ(view.observation(1)[3 + game], 1.0f);
    const std::vector<int> play{1, 1};
    view = env->step(play);
    EXPECT_EQ(view.rewards[0], game == 0 ? 7.0f : 8.0f);
    EXPECT_EQ(view.rewards[1], view.rewards[0]);
    EXPECT_TRUE(view.terminated);
    EXPECT_FALSE(view.truncated);
    const EpisodeMetrics metrics = env->metrics();
    EXPECT_EQ(metrics.scalars.at("game"), game);
    EXPECT_EQ(metrics.scalars.at("optimal_rate"), game == 1 ? 1.0 : 0.0);  // 8 is the best payoff of all games
  }
  // Game 1 pays 1 off the diagonal.
  env->reset(2);
  env->step(std::vector<int>{1, 0});
  EXPECT_EQ(env->step(std::vector<int>{0, 1}).rewards[0], 1.0f);
  const auto checks = check_environment([] { return two_step_game(); }, 3, 7);
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

TEST(MatrixGame, TheChoiceStepMasksTheGamesThatDoNotExist) {
  // Three games of different sizes: agent 0 chooses among 3; then game 2's 1 x 3 table masks rows.
  const auto env = two_step_game({"scenario.other_games=[{payoff=[[0.0,1.0],[1.0,8.0]]},{payoff=[[5.0,5.0,9.0]]}]"});
  EXPECT_EQ(env->spec().num_actions, 3);
  StepView view = env->reset(1);
  EXPECT_EQ(std::vector<std::uint8_t>(view.mask(0).begin(), view.mask(0).end()), (std::vector<std::uint8_t>{1, 1, 1}));
  view = env->step(std::vector<int>{2, 0});
  EXPECT_EQ(std::vector<std::uint8_t>(view.mask(0).begin(), view.mask(0).end()), (std::vector<std::uint8_t>{1, 0, 0}));
  EXPECT_EQ(std::vector<std::uint8_t>(view.mask(1).begin(), view.mask(1).end()), (std::vector<std::uint8_t>{1, 1, 1}));
  EXPECT_EQ(env->step(std::vector<int>{0, 2}).rewards[0], 9.0f);
}

TEST(MatrixGame, ARaggedOtherGameIsRefusedNamingIt) {
  EXPECT_THAT(marl::testing::error_of([] { two_step_game({"scenario.other_games=[{payoff=[[1.0,2.0],[3.0]]}]"}); }),
              HasSubstr("scenario.other_games: game 1: every row needs the same, non-zero number of columns"));
}

}  // namespace
}  // namespace marl
