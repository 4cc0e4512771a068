// check-env: passes a correct scenario and catches each kind of contract violation.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "framework/cli/check_env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"

namespace marl {
namespace {

using ::testing::HasSubstr;

// A configurable environment that breaks the contract in one chosen way.
struct Flaws {
  bool no_truncation = false;
  bool accepts_illegal = false;
  bool leaks_state = false;
  bool ignores_seed = false;
  bool wrong_mask_size = false;
  // Declares two entity slots (obs [x, present_0 = 1, present_1 = 0], actions 1 and 2 address them).
  bool declares_entities = false;
  bool offers_empty_slot = false;    // ... and leaves the empty slot's action legal
  bool entity_outside_observation = false;  // ... with a feature stride that leaves the observation
};

class FlawedEnv final : public MultiAgentEnv {
 public:
  explicit FlawedEnv(Flaws flaws) : flaws_(flaws) {
    spec_.name = "flawed";
    spec_.num_agents = 2;
    spec_.obs_dim = flaws_.declares_entities ? 3 : 1;
    spec_.num_actions = 3;
    spec_.horizon = 4;
    if (flaws_.declares_entities) {
      EntitySet slots;
      slots.name = "slots";
      slots.max_count = 2;
      slots.features = {{"present", 1, flaws_.entity_outside_observation ? 5 : 1}};
      slots.presence_feature = 0;
      slots.first_action = 1;
      spec_.entities = slots;
    }
    observations_.assign(2 * spec_.obs_dim, 0.0f);
    rewards_.assign(2, 0.0f);
    masks_ = {1, 1, 0, 1, 1, 0};
    if (flaws_.offers_empty_slot) masks_ = {1, 1, 1, 1, 1, 1};
    if (flaws_.wrong_mask_size) masks_.pop_back();
  }
  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override {
    rng_.seed(flaws_.ignores_seed ? 0 : seed);
    if (!flaws_.leaks_state) counter_ = 0;
    step_ = 0;
    const auto value = static_cast<float>(rng_.uniform() + counter_);
    for (int agent = 0; agent < 2; ++agent) {
      observations_[agent * spec_.obs_dim] = value;
      if (flaws_.declares_entities) observations_[agent * spec_.obs_dim + 1] = 1.0f;  // slot 0 present, slot 1 empty
    }
    return view();
  }
  StepView step(std::span<const int> actions) override {
    if (!flaws_.accepts_illegal && !flaws_.wrong_mask_size) check_joint_action(spec_, masks_, actions, step_);
    ++step_;
    ++counter_;
    rewards_[0] = rewards_[1] = static_cast<float>(rng_.uniform());
    return view();
  }
  EpisodeMetrics metrics() const override { return {}; }

 private:
  StepView view() const {
    StepView v;
    v.observations = observations_;
    v.action_masks = masks_;
    v.rewards = rewards_;
    v.truncated = !flaws_.no_truncation && step_ >= spec_.horizon;
    v.step = step_;
    return v;
  }
  Flaws flaws_;
  EnvSpec spec_;
  Rng rng_;
  int step_ = 0, counter_ = 0;
  std::vector<float> observations_, rewards_;
  std::vector<std::uint8_t> masks_;
};

std::map<std::string, EnvCheck> run_checks(Flaws flaws) {
  std::map<std::string, EnvCheck> by_name;
  for (const auto& check : check_environment([&] { return std::make_unique<FlawedEnv>(flaws); }, 3, 1))
    by_name[check.name] = check;
  return by_name;
}

std::vector<std::string> failures(const std::map<std::string, EnvCheck>& checks) {
  std::vector<std::string> names;
  for (const auto& [name, check] : checks)
    if (check.outcome == EnvCheck::Outcome::Fail) names.push_back(name);
  return names;
}

TEST(CheckEnv, MatrixGamePasses) {
  const ScenarioInfo& info = registries().scenarios.get("matrix_game");
  const config::Params params = validate_scenario_table(info, {});
  const auto checks = check_environment([&] { return info.make(params, 1); }, 4, 1);
  for (const auto& check : checks) EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

TEST(CheckEnv, ACorrectEnvPassesEverything) {
  EXPECT_TRUE(failures(run_checks({})).empty());
}

TEST(CheckEnv, MissingTruncationIsCaught) {
  const auto checks = run_checks({.no_truncation = true});
  EXPECT_THAT(failures(checks), ::testing::Contains("shapes and legal actions"));
  EXPECT_THAT(checks.at("shapes and legal actions").detail, HasSubstr("not truncated at the horizon"));
}

TEST(CheckEnv, AcceptedIllegalActionIsCaught) {
  const auto checks = run_checks({.accepts_illegal = true});
  EXPECT_EQ(failures(checks), std::vector<std::string>{"illegal actions are rejected"});
  EXPECT_THAT(checks.at("illegal actions are rejected").detail, HasSubstr("was accepted"));
}

TEST(CheckEnv, StateLeakingAcrossResetIsCaught) {
  const auto checks = run_checks({.leaks_state = true});
  EXPECT_THAT(failures(checks), ::testing::Contains("determinism under the same seed"));
}

TEST(CheckEnv, IgnoredSeedIsCaught) {
  const auto checks = run_checks({.ignores_seed = true});
  EXPECT_EQ(failures(checks), std::vector<std::string>{"different seeds differ"});
}

TEST(CheckEnv, AConsistentEntityDeclarationPasses) {
  const auto checks = run_checks({.declares_entities = true});
  EXPECT_THAT(failures(checks), ::testing::IsEmpty());
  EXPECT_EQ(checks.at("entity declaration").outcome, EnvCheck::Outcome::Pass);
  EXPECT_THAT(checks.at("entity declaration").detail, HasSubstr("empty slots seen, none with a legal action"));
  EXPECT_EQ(run_checks({}).at("entity declaration").outcome, EnvCheck::Outcome::Skip);
}

TEST(CheckEnv, AnEmptySlotsLegalActionIsCaught) {
  const auto checks = run_checks({.declares_entities = true, .offers_empty_slot = true});
  EXPECT_EQ(checks.at("entity declaration").outcome, EnvCheck::Outcome::Fail);
  EXPECT_THAT(checks.at("entity declaration").detail, HasSubstr("may take action 2 (slots slot 1)"));
}

TEST(CheckEnv, AnEntityFeatureOutsideTheObservationIsCaught) {
  const auto checks = run_checks({.declares_entities = true, .entity_outside_observation = true});
  EXPECT_EQ(checks.at("entity declaration").outcome, EnvCheck::Outcome::Fail);
  EXPECT_THAT(checks.at("entity declaration").detail, HasSubstr("outside [0, 3)"));
}

TEST(CheckEnv, WrongShapesAreCaught) {
  const auto checks = run_checks({.wrong_mask_size = true});
  EXPECT_THAT(checks.at("shapes and legal actions").detail, HasSubstr("mask entries"));
}

}  // namespace
}  // namespace marl
