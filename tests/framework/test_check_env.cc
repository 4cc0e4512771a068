// check-env: passes a correct scenario and catches each kind of contract violation.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <optional>

#include "framework/cli/check_env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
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
  // The determinism and seed checks compare exactly: their tolerance is zero, so these flaws move
  // one value by the smallest step a float takes (one unit in the last place).
  bool leaks_one_ulp = false;                   // every episode after the environment's first sees its observations one step higher
  bool later_instances_pay_one_ulp_more = false;  // environments built after the first pay one step more
  bool has_state = false;                       // state_dim 1: the observations' value
  bool later_instances_state_one_ulp = false;   // ... one step higher in environments built after the first
  int one_ulp_seed_bit = -1;                    // ignores its seed, but pays one step more under seeds with this bit set
  int truncation_shift = 0;                     // truncates at horizon + truncation_shift
  std::optional<double> metric = std::nullopt;  // the episode's one scalar metric, "score"
  std::optional<float> first_step_observation = std::nullopt;  // agent 0's observation from step 1 on
  std::optional<float> first_step_state = std::nullopt;        // the state from step 1 on (with has_state)
  int instance = 0;                             // which of the environments check_environment built (0: the first)
};

class FlawedEnv final : public MultiAgentEnv {
 public:
  explicit FlawedEnv(Flaws flaws) : flaws_(flaws) {
    spec_.name = "flawed";
    spec_.num_agents = 2;
    spec_.obs_dim = flaws_.declares_entities ? 3 : 1;
    spec_.num_actions = 3;
    spec_.horizon = 4;
    spec_.state_dim = flaws_.has_state ? 1 : 0;
    state_.assign(static_cast<std::size_t>(spec_.state_dim), 0.0f);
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
    rng_.seed(flaws_.ignores_seed || flaws_.one_ulp_seed_bit >= 0 ? 0 : seed);
    pays_one_ulp_more_ = (flaws_.later_instances_pay_one_ulp_more && flaws_.instance > 0) ||
                         (flaws_.one_ulp_seed_bit >= 0 && ((seed >> flaws_.one_ulp_seed_bit) & 1) != 0);
    if (!flaws_.leaks_state) counter_ = 0;
    step_ = 0;
    ++resets_;
    auto value = static_cast<float>(rng_.uniform() + counter_);
    if (flaws_.leaks_one_ulp && resets_ > 1) value = one_ulp_higher(value);
    if (flaws_.has_state)
      state_[0] = flaws_.later_instances_state_one_ulp && flaws_.instance > 0 ? one_ulp_higher(value) : value;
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
    if (pays_one_ulp_more_) rewards_[1] = one_ulp_higher(rewards_[1]);
    if (flaws_.first_step_observation) observations_[0] = *flaws_.first_step_observation;
    if (flaws_.first_step_state) state_[0] = *flaws_.first_step_state;
    return view();
  }
  EpisodeMetrics metrics() const override {
    EpisodeMetrics metrics;
    if (flaws_.metric) metrics.scalars["score"] = *flaws_.metric;
    return metrics;
  }

 private:
  StepView view() const {
    StepView v;
    v.observations = observations_;
    v.action_masks = masks_;
    v.rewards = rewards_;
    v.state = state_;
    v.truncated = !flaws_.no_truncation && step_ >= spec_.horizon + flaws_.truncation_shift;
    v.step = step_;
    return v;
  }
  static float one_ulp_higher(float value) { return std::nextafter(value, std::numeric_limits<float>::infinity()); }
  Flaws flaws_;
  EnvSpec spec_;
  Rng rng_;
  int step_ = 0, counter_ = 0, resets_ = 0;
  bool pays_one_ulp_more_ = false;
  std::vector<float> observations_, rewards_, state_;
  std::vector<std::uint8_t> masks_;
};

std::map<std::string, EnvCheck> run_checks(Flaws flaws) {
  std::map<std::string, EnvCheck> by_name;
  int built = 0;
  const auto make = [&] {
    Flaws numbered = flaws;
    numbered.instance = built++;
    return std::make_unique<FlawedEnv>(numbered);
  };
  for (const auto& check : check_environment(make, 3, 1))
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

// ---------------------------------------------------------------------------------------------
// The boundaries of each check: the smallest violation fails, the largest admissible value passes.

TEST(CheckEnv, AOneUlpLeakAcrossResetIsCaught) {
  const auto checks = run_checks({.leaks_one_ulp = true});
  EXPECT_EQ(failures(checks), std::vector<std::string>{"determinism under the same seed"});
  EXPECT_THAT(checks.at("determinism under the same seed").detail, HasSubstr("state leaks across reset"));
}

TEST(CheckEnv, AOneUlpDifferenceBetweenTwoEnvironmentsIsCaughtInRewardsAndInTheState) {
  const auto reward = run_checks({.later_instances_pay_one_ulp_more = true});
  EXPECT_EQ(failures(reward), std::vector<std::string>{"determinism under the same seed"});
  EXPECT_THAT(reward.at("determinism under the same seed").detail,
              HasSubstr("episode 0 differs between two environments with the same seeds"));
  const auto state = run_checks({.has_state = true, .later_instances_state_one_ulp = true});
  EXPECT_EQ(failures(state), std::vector<std::string>{"determinism under the same seed"});
  EXPECT_TRUE(failures(run_checks({.has_state = true})).empty()) << "the same state in every environment passes";
}

// check-env plays episode e under derive_seed(seed, e) and compares the others with episode 0:
// a bit on which the first two seeds differ makes their episodes differ in one reward, by one
// float step.
TEST(CheckEnv, SeedsThatChangeOneRewardByOneUlpDiffer) {
  const std::uint64_t first = derive_seed(1, 0), second = derive_seed(1, 1);
  int bit = 0;
  while (((first ^ second) >> bit & 1) == 0) ++bit;
  const auto checks = run_checks({.one_ulp_seed_bit = bit});
  EXPECT_TRUE(failures(checks).empty());
  EXPECT_EQ(checks.at("different seeds differ").outcome, EnvCheck::Outcome::Pass);
  EXPECT_EQ(checks.at("different seeds differ").detail, "different environment seeds give different episodes");
}

TEST(CheckEnv, TruncationOneStepOffTheHorizonIsCaught) {
  const auto early = run_checks({.truncation_shift = -1});
  EXPECT_THAT(failures(early), ::testing::Contains("shapes and legal actions"));
  EXPECT_THAT(early.at("shapes and legal actions").detail, HasSubstr("truncated at step 3 before the horizon 4"));
  const auto late = run_checks({.truncation_shift = 1});
  EXPECT_THAT(failures(late), ::testing::Contains("shapes and legal actions"));
  EXPECT_THAT(late.at("shapes and legal actions").detail, HasSubstr("not truncated at the horizon (step 4 of 4)"));
  EXPECT_EQ(run_checks({.truncation_shift = 0}).at("shapes and legal actions").outcome, EnvCheck::Outcome::Pass);
}

TEST(CheckEnv, TheLargestFiniteValuesPassAndInfinitiesAreCaught) {
  // Metrics: any finite value, and NaN (a metric an episode never reached, as uavbs reports).
  for (const double value : {std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(),
                             std::numeric_limits<double>::quiet_NaN()})
    EXPECT_EQ(run_checks({.metric = value}).at("episode metrics").outcome, EnvCheck::Outcome::Pass) << value;
  for (const double value : {std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity()}) {
    const auto checks = run_checks({.metric = value});
    EXPECT_EQ(checks.at("episode metrics").outcome, EnvCheck::Outcome::Fail) << value;
    EXPECT_EQ(checks.at("episode metrics").detail, "metric score is infinite");
  }
  // Observations: the largest float passes, an infinity does not.
  EXPECT_TRUE(failures(run_checks({.first_step_observation = std::numeric_limits<float>::max()})).empty());
  const auto infinite = run_checks({.first_step_observation = std::numeric_limits<float>::infinity()});
  EXPECT_THAT(failures(infinite), ::testing::Contains("shapes and legal actions"));
  EXPECT_EQ(infinite.at("shapes and legal actions").detail, "step 1: non-finite observation");
  // The state: a NaN there is named as such, not reported as a failure of determinism (NaN != NaN).
  EXPECT_TRUE(failures(run_checks({.has_state = true, .first_step_state = std::numeric_limits<float>::max()})).empty());
  const auto nan_state = run_checks({.has_state = true, .first_step_state = std::numeric_limits<float>::quiet_NaN()});
  EXPECT_EQ(nan_state.at("shapes and legal actions").outcome, EnvCheck::Outcome::Fail);
  EXPECT_EQ(nan_state.at("shapes and legal actions").detail, "step 1: non-finite state");
}

}  // namespace
}  // namespace marl
