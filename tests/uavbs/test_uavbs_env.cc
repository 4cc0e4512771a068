// The uavbs environment: slot resolution, masks, regions, energy, rewards, episodes, layouts,
// observations, metrics and the environment contract (scenarios/uavbs/MODEL.md 1, 4-8).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <fmt/format.h>
#include <memory>

#include "framework/cli/check_env.h"
#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_env.h"
#include "tests/framework/test_helpers.h"

// Heap allocations so far (alloc_counter.cc replaces operator new).
long heap_allocations();

namespace marl::uavbs {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

config::Params scenario_params(const std::vector<std::string>& sets) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table table;
  config::apply_overrides(table, sets);
  return validate_scenario_table(info, table);
}

std::unique_ptr<UavbsEnv> make_env(const std::vector<std::string>& sets, std::uint64_t run_seed = 1) {
  return std::make_unique<UavbsEnv>(UavbsConfig::from_params(scenario_params(sets)), run_seed);
}

// A scene from explicit user positions (a temporary layout file) and UAV start positions.
struct Scene {
  TempDir dir;
  std::unique_ptr<UavbsEnv> env;
  Scene(const std::string& users_csv, const std::string& starts, int uav_count, std::vector<std::string> sets = {}) {
    const auto file = dir.write("users.csv", "x,y,z\n" + users_csv);
    sets.push_back("users.layout_file=\"" + file.string() + "\"");
    sets.push_back("uav.start_positions=" + starts);
    sets.push_back("uav.count=" + std::to_string(uav_count));
    env = make_env(sets);
    env->reset(0);
  }
};

std::vector<int> legal_actions(const UavbsEnv& env, int agent) {
  std::vector<int> legal;
  const int A = env.spec().num_actions;
  for (int a = 0; a < A; ++a)
    if (env.action_masks()[agent * A + a]) legal.push_back(a);
  return legal;
}

TEST(UavbsEnv, SpecFollowsTheDefaults) {
  auto env = make_env({});
  const EnvSpec& spec = env->spec();
  EXPECT_EQ(spec.num_agents, 4);
  EXPECT_EQ(spec.obs_dim, 126);
  EXPECT_EQ(spec.num_actions, 47);
  EXPECT_EQ(spec.state_dim, 4 * 126);
  EXPECT_EQ(spec.horizon, 60);
  EXPECT_FALSE(spec.seed_dependent);  // fixed layout
  EXPECT_NEAR(env->battery_j(), 321206.4, 1e-6);
  EXPECT_NEAR(env->hover_energy_j(), 128.920 * 30, 0.05);
  EXPECT_NEAR(env->move_energy_j(), 170.330 * 30, 0.05);
  EXPECT_NEAR(env->sinr_threshold_db(), -4.4, 1e-12);
  const StepView view = env->reset(3);
  EXPECT_EQ(view.observations.size(), 4u * 126);
  EXPECT_EQ(view.state.size(), 4u * 126);
  EXPECT_EQ(env->user_count(), 40);
}

// One key sets Gamma: the former named key is retired (accepted only empty, as older run folders
// wrote it, and then changing nothing; a name is refused and pointed to the key); Gamma may not
// be below the sensing threshold.
TEST(UavbsEnv, OneKeySetsTheSinrThreshold) {
  EXPECT_NEAR(make_env({"channel.sinr_threshold_db=4.2"})->sinr_threshold_db(), 4.2, 1e-12);
  EXPECT_NEAR(make_env({"channel.sinr_threshold=\"\"", "channel.sinr_threshold_db=4.2"})->sinr_threshold_db(), 4.2,
              1e-12);
  EXPECT_THAT(error_of([] { make_env({"channel.sinr_threshold=\"16qam\""}); }),
              AllOf(HasSubstr("scenario.channel.sinr_threshold is retired"),
                    HasSubstr("set channel.sinr_threshold_db instead"), HasSubstr("4.2 (16qam, MCS 5)")));
  EXPECT_THAT(error_of([] { make_env({"channel.sinr_threshold_db=-10"}); }), HasSubstr("sensing_snr_db"));
}

// A check of several keys points at where the key it names was set, not at the key that happens
// to guard the check (it reported "default: scenario.uav.min_offset_m: uav.z_max_m: ...").
TEST(UavbsEnv, ACrossCheckPointsAtTheKeyItNames) {
  const std::string message = error_of([] { make_env({"uav.z_min_m=40", "uav.z_max_m=10"}); });
  EXPECT_THAT(message, HasSubstr("--set uav.z_max_m=10: scenario.uav.z_max_m: must be >= uav.z_min_m (40), got 10"));
  EXPECT_THAT(message, ::testing::Not(HasSubstr("min_offset_m")));
}

// Two UAVs request the same user: the higher SNR keeps the request; ties go to the lower index.
TEST(UavbsEnv, DuplicateRequestsKeepTheHigherSnr) {
  // East UAV 20 m from the facade, north UAV 5 m: the north one is closer and keeps the user.
  Scene scene("35,35,1\n", "[[60,35,2.5],[35,45,2.5]]", 2);
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_TRUE(env.is_candidate(1, 0));
  ASSERT_GT(env.snr_db(1, 0), env.snr_db(0, 0));
  env.step(std::vector<int>{7, 7});
  ASSERT_EQ(env.last_requests().size(), 1u);
  EXPECT_EQ(env.last_requests()[0].uav, 1);
  EXPECT_TRUE(env.last_requests()[0].success);
  EXPECT_EQ(env.served_by()[0], 1);
  EXPECT_TRUE(env.terminated());
  EXPECT_EQ(env.last_reward_terms()[1].individual, std::clamp(env.snr_db(1, 0) / 60.0, -1.0, 1.0));

  // Symmetric positions: equal SNR, the lower index keeps it.
  Scene tie("35,35,1\n", "[[45,35,2.5],[35,45,2.5]]", 2);
  ASSERT_EQ(tie.env->snr_db(0, 0), tie.env->snr_db(1, 0));
  tie.env->step(std::vector<int>{7, 7});
  ASSERT_EQ(tie.env->last_requests().size(), 1u);
  EXPECT_EQ(tie.env->last_requests()[0].uav, 0);
}

// User 0 near the east UAV but also heard well there from user 1 near the north-east corner:
// at the 64QAM threshold the east link fails under interference, the north link succeeds.
TEST(UavbsEnv, JointRuleIsAllOrNothingPerLinkIsNot) {
  const std::string users = "35,20,1\n39,39,1\n";
  const std::string starts = "[[45,20,2.5],[40,45,2.5]]";
  for (const std::string rule : {"joint", "per_link"}) {
    Scene scene(users, starts, 2, {"channel.sinr_threshold_db=10.0", "association.rule=" + rule});
    UavbsEnv& env = *scene.env;
    ASSERT_TRUE(env.is_candidate(0, 0));
    ASSERT_TRUE(env.is_candidate(1, 1));
    const std::vector<Link> links = {{0, 0}, {1, 1}};
    std::vector<double> sinr(2);
    link_sinr_db(env.received_power_view(), links, env.noise_mw(), sinr);
    ASSERT_LT(sinr[0], 10.0);
    ASSERT_GE(sinr[1], 10.0);
    env.step(std::vector<int>{7, 8});
    ASSERT_EQ(env.last_requests().size(), 2u);
    EXPECT_EQ(env.last_requests()[0].uav, 0);
    EXPECT_DOUBLE_EQ(env.last_requests()[0].sinr_db, sinr[0]);
    EXPECT_DOUBLE_EQ(env.last_requests()[1].sinr_db, sinr[1]);
    EXPECT_FALSE(env.last_requests()[0].success);
    if (rule == "joint") {
      EXPECT_FALSE(env.last_requests()[1].success);
      EXPECT_TRUE(env.last_served().empty());
      EXPECT_EQ(env.last_reward_terms()[0].common, 0.0);
    } else {
      EXPECT_TRUE(env.last_requests()[1].success);
      ASSERT_EQ(env.last_served().size(), 1u);
      EXPECT_EQ(env.last_served()[0], 1);
      EXPECT_EQ(env.last_reward_terms()[0].common, 1.0);
      EXPECT_EQ(env.last_reward_terms()[1].common, 1.0);
      ASSERT_EQ(env.associations().size(), 1u);
      EXPECT_EQ(env.associations()[0].mcs, mcs_for_sinr(sinr[1])->index);
      EXPECT_GT(env.associations()[0].rate_mbps, 0.0);
    }
    // A single request has no interferer: its SINR is its SNR.
    Scene alone(users, starts, 2, {"channel.sinr_threshold_db=10.0", "association.rule=" + rule,
                                   "dual.allow_hover_in_association=true"});
    alone.env->step(std::vector<int>{7, 0});
    ASSERT_EQ(alone.env->last_requests().size(), 1u);
    EXPECT_NEAR(alone.env->last_requests()[0].sinr_db, alone.env->snr_db(0, 0), 1e-9);
    EXPECT_TRUE(alone.env->last_requests()[0].success);
  }
}

TEST(UavbsEnv, DualMasksFollowTheCandidateSet) {
  // UAV 0 hears the user (association mode); UAV 1 does not at a 60 dB threshold... use a
  // high threshold and one near user so that only UAV 0 is in association mode.
  Scene scene("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
              {"channel.sinr_threshold_db=55", "users.max_count=5"});
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_FALSE(env.is_candidate(1, 0));
  ASSERT_FALSE(env.is_candidate(1, 1));
  EXPECT_EQ(env.spec().num_actions, 12);
  std::vector<int> expected0;
  for (int i = 0; i < 2; ++i)
    if (env.is_candidate(0, i)) expected0.push_back(7 + i);
  EXPECT_EQ(legal_actions(env, 0), expected0);
  EXPECT_EQ(legal_actions(env, 1), (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  // allow_hover_in_association adds hover to association mode.
  Scene hover("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
              {"channel.sinr_threshold_db=55", "users.max_count=5", "dual.allow_hover_in_association=true"});
  std::vector<int> with_hover = {0};
  with_hover.insert(with_hover.end(), expected0.begin(), expected0.end());
  EXPECT_EQ(legal_actions(*hover.env, 0), with_hover);
  // mask_out_of_region: UAV 1 sits on the top (z max) and outer (y max) edge of its region.
  Scene masked("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
               {"channel.sinr_threshold_db=55", "users.max_count=5", "uav.mask_out_of_region=true"});
  EXPECT_EQ(legal_actions(*masked.env, 1), (std::vector<int>{0, 1, 2, 4, 6}));
  // Masked actions are rejected.
  EXPECT_THROW(env.step(std::vector<int>{0, 0}), IllegalActionError);
}

TEST(UavbsEnv, FlatMasksAllowEveryExistingUserAndChargeZeta2) {
  Scene scene("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
              {"channel.sinr_threshold_db=55", "users.max_count=5", "action_space=flat"});
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_FALSE(env.is_candidate(0, 1));
  const std::vector<int> all = {0, 1, 2, 3, 4, 5, 6, 7, 8};  // slots 9..11 pad the 2 users
  EXPECT_EQ(legal_actions(env, 0), all);
  EXPECT_EQ(legal_actions(env, 1), all);
  // Agent 0 moves while in association mode (wrong mode); agent 1 requests a non-candidate:
  // dropped before resolution, zeta2.
  env.step(std::vector<int>{3, 7});
  EXPECT_TRUE(env.last_requests().empty());
  EXPECT_EQ(env.last_reward_terms()[0].zeta2, 1.0);
  EXPECT_EQ(env.last_reward_terms()[1].zeta2, 1.0);
  // A request outside C_m from agent 1 does not interfere with agent 0's request.
  env.reset(0);
  env.step(std::vector<int>{7, 8});
  ASSERT_EQ(env.last_requests().size(), 1u);
  EXPECT_TRUE(env.last_requests()[0].success);
  EXPECT_NEAR(env.last_requests()[0].sinr_db, env.snr_db(0, 0), 1e-9);
  EXPECT_EQ(env.last_reward_terms()[0].zeta2, 0.0);
  EXPECT_EQ(env.last_reward_terms()[1].zeta2, 1.0);
  // Requesting an already served user is a request outside C_m too.
  env.step(std::vector<int>{7, 0});
  EXPECT_EQ(env.last_reward_terms()[0].zeta2, 1.0);
  EXPECT_EQ(env.last_reward_terms()[1].zeta2, 0.0);  // hover in positioning mode is right
  // Dual space never charges zeta2.
  Scene dual("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
             {"channel.sinr_threshold_db=55", "users.max_count=5", "dual.allow_hover_in_association=true"});
  dual.env->step(std::vector<int>{0, 0});
  EXPECT_EQ(dual.env->last_reward_terms()[0].zeta2, 0.0);
}

TEST(UavbsEnv, OutOfRegionMovesStayAndCostZeta1) {
  // No candidates (threshold 60 dB): both agents position. UAV 0 at the facade-near corner.
  Scene scene("20,20,1\n", "[[45,0,2.5]]", 1, {"channel.sinr_threshold_db=60", "reward.zeta1=2.5"});
  UavbsEnv& env = *scene.env;
  ASSERT_EQ(legal_actions(env, 0), (std::vector<int>{0, 1, 2, 3, 4, 5, 6}));
  const StepView view = env.step(std::vector<int>{2});  // -x: towards the building, outside
  EXPECT_EQ(env.uav_positions_m()[0], Vec3(45, 0, 2.5));
  EXPECT_EQ(env.last_reward_terms()[0].zeta1, 2.5);
  EXPECT_DOUBLE_EQ(env.last_reward_terms()[0].energy, 1.0);  // charged as hovering
  EXPECT_NEAR(view.rewards[0], env.last_reward_terms()[0].individual - 2.5 - 0.1, 1e-6);
  for (int action : {4, 6}) {  // -y, -z: outside as well
    env.step(std::vector<int>{action});
    EXPECT_EQ(env.last_reward_terms()[0].zeta1, 2.5);
  }
  env.step(std::vector<int>{1});  // +x: inside
  EXPECT_EQ(env.uav_positions_m()[0], Vec3(50, 0, 2.5));
  EXPECT_EQ(env.last_reward_terms()[0].zeta1, 0.0);
  EXPECT_NEAR(env.last_reward_terms()[0].energy, 170.330 / 128.920, 1e-4);
  env.step(std::vector<int>{5});
  EXPECT_EQ(env.uav_positions_m()[0], Vec3(50, 0, 7.5));
  env.step(std::vector<int>{3});
  EXPECT_EQ(env.uav_positions_m()[0], Vec3(50, 5, 7.5));
  // The channel row of the UAV that moved is current.
  EXPECT_NEAR(env.path_loss_db()[0], env.path_loss_model().path_loss_db(Vec3(20, 20, 1), Vec3(50, 5, 7.5)), 1e-9);
}

TEST(UavbsEnv, ZeroEnergyGroundsTheUav) {
  // E0 = 1 mAh * 15.2 V = 54.72 J, less than one slot of hovering.
  Scene scene("39,20,1\n5,5,46\n", "[[45,20,2.5],[20,60,47.5]]", 2,
              {"channel.sinr_threshold_db=55", "uav.battery_mah=1", "dual.allow_hover_in_association=true"});
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  env.step(std::vector<int>{0, 1});
  EXPECT_EQ(env.energy_j()[0], 0.0);
  EXPECT_EQ(env.energy_j()[1], 0.0);
  EXPECT_NEAR(env.energy_spent_j()[0], 54.72, 1e-9);
  EXPECT_NEAR(env.last_reward_terms()[0].energy, 54.72 / env.hover_energy_j(), 1e-12);
  EXPECT_TRUE(env.grounded()[0]);
  EXPECT_TRUE(env.grounded()[1]);
  EXPECT_EQ(legal_actions(env, 0), std::vector<int>{0});  // even with a candidate user
  EXPECT_FALSE(env.is_candidate(0, 0));
  EXPECT_EQ(legal_actions(env, 1), std::vector<int>{0});
  const Vec3 before = env.uav_positions_m()[1];
  const StepView view = env.step(std::vector<int>{0, 0});
  EXPECT_NEAR(env.energy_spent_j()[0], 54.72, 1e-9);  // spends nothing more
  EXPECT_EQ(env.last_reward_terms()[0].energy, 0.0);
  EXPECT_EQ(env.uav_positions_m()[1], before);
  EXPECT_EQ(view.observations[3], 0.0f);
}


TEST(UavbsEnv, RewardCombinesEveryTerm) {
  // One UAV, two users: it serves user 0, then observes only user 1, three floors up: at
  // -5.0 dB observed (>= -6.4 dB) but no candidate (< -4.4 dB), so the UAV is in movement mode.
  Scene scene("39,20,1\n20,20,20\n", "[[45,20,2.5]]", 1,
              {"reward.w=[0.5, 2.0, 1.0, 1.0, 0.3]", "reward.time_penalty=0.25"});
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  const double d0 = std::clamp(env.snr_db(0, 0) / 60.0, -1.0, 1.0);
  const StepView view = env.step(std::vector<int>{7});
  ASSERT_EQ(env.last_served().size(), 1u);
  const RewardTerms& terms = env.last_reward_terms()[0];
  EXPECT_DOUBLE_EQ(terms.individual, d0);
  EXPECT_EQ(terms.common, 1.0);
  EXPECT_DOUBLE_EQ(terms.energy, 1.0);
  EXPECT_NEAR(view.rewards[0], 0.5 * d0 + 2.0 * 1.0 - 0.3 * 1.0 - 0.25, 1e-6);
  // Next slot: a move (+z, towards user 1's floor); the individual term is the largest D among
  // the observed unserved users after the move, here user 1's.
  ASSERT_FALSE(env.is_candidate(0, 1));
  ASSERT_EQ(legal_actions(env, 0).size(), 7u);  // the movements only
  const StepView next = env.step(std::vector<int>{5});
  ASSERT_TRUE(env.last_served().empty());
  EXPECT_DOUBLE_EQ(env.last_reward_terms()[0].individual, std::clamp(env.snr_db(0, 1) / 60.0, -1.0, 1.0));
  EXPECT_EQ(env.last_reward_terms()[0].common, 0.0);
  EXPECT_NEAR(next.rewards[0],
              0.5 * env.last_reward_terms()[0].individual + 2.0 * env.last_reward_terms()[0].common -
                  0.3 * env.last_reward_terms()[0].energy - 0.25,
              1e-6);
}

TEST(UavbsEnv, UnobservedUsersGiveZeroIndividualReward) {
  Scene scene("20,20,46\n", "[[60,0,2.5]]", 1, {"channel.sinr_threshold_db=60", "channel.sensing_snr_db=50"});
  UavbsEnv& env = *scene.env;
  ASSERT_LT(env.snr_db(0, 0), 50.0);
  env.step(std::vector<int>{0});
  EXPECT_EQ(env.last_reward_terms()[0].individual, 0.0);
  EXPECT_EQ(env.last_reward_terms()[0].common, 0.0);
}

// One UAV and one user: a step +x (farther away) gives the individual term gamma Phi(after) -
// Phi(before) with Phi = D of the user's SNR (gamma 0.9).
void expect_shaped_by_the_users_snr(UavbsEnv& env) {
  const double before = std::clamp(env.snr_db(0, 0) / 60.0, -1.0, 1.0);
  env.step(std::vector<int>{1});
  const double after = std::clamp(env.snr_db(0, 0) / 60.0, -1.0, 1.0);
  EXPECT_LT(after, before);
  EXPECT_NEAR(env.last_reward_terms()[0].individual, 0.9 * after - before, 1e-12);
}

TEST(UavbsEnv, PotentialShapingUsesTheDifferenceOfMaxima) {
  Scene scene("20,20,1\n", "[[45,20,2.5]]", 1,
              {"channel.sinr_threshold_db=60", "reward.shaping=potential", "reward.gamma=0.9"});
  expect_shaped_by_the_users_snr(*scene.env);
}

TEST(UavbsEnv, PotentialOverEveryUnservedUserIncludesUsersBelowTheSensingThreshold) {
  // A user the UAV does not observe (sensing threshold 50 dB): the paper's potential is 0 before
  // and after the move; over every unserved user it follows the user's SNR.
  const std::vector<std::string> sets{"channel.sinr_threshold_db=60", "channel.sensing_snr_db=50",
                                      "reward.shaping=potential", "reward.gamma=0.9"};
  Scene observed("20,20,1\n", "[[45,20,2.5]]", 1, sets);
  ASSERT_LT(observed.env->snr_db(0, 0), 50.0);
  observed.env->step(std::vector<int>{1});
  EXPECT_EQ(observed.env->last_reward_terms()[0].individual, 0.0);
  std::vector<std::string> unserved_sets = sets;
  unserved_sets.push_back("reward.potential_users=unserved");
  Scene unserved("20,20,1\n", "[[45,20,2.5]]", 1, unserved_sets);
  expect_shaped_by_the_users_snr(*unserved.env);
}

TEST(UavbsEnv, TerminatesWhenAllServedAndTruncatesAtTheHorizon) {
  Scene scene("39,20,1\n39,25,1\n", "[[45,20,2.5],[35,45,2.5]]", 2, {"association.rule=per_link"});
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_TRUE(env.is_candidate(1, 1));
  const StepView view = env.step(std::vector<int>{7, 8});
  ASSERT_EQ(env.last_served().size(), 2u);
  EXPECT_TRUE(view.terminated);
  EXPECT_FALSE(view.truncated);
  const EpisodeMetrics served = env.metrics();
  EXPECT_EQ(served.scalars.at("steps_to_full"), 1.0);
  EXPECT_EQ(served.scalars.at("connection_ratio"), 1.0);
  EXPECT_THROW(env.step(std::vector<int>{0, 0}), Error);
  // Truncation: nobody can be served at a 60 dB threshold.
  Scene never("20,20,1\n", "[[45,20,2.5]]", 1, {"channel.sinr_threshold_db=60", "episode.max_steps=3"});
  StepView last;
  for (int t = 0; t < 3; ++t) {
    EXPECT_FALSE(never.env->truncated());
    last = never.env->step(std::vector<int>{0});
  }
  EXPECT_TRUE(last.truncated);
  EXPECT_FALSE(last.terminated);
  EXPECT_EQ(last.step, 3);
  const EpisodeMetrics metrics = never.env->metrics();
  EXPECT_TRUE(std::isnan(metrics.scalars.at("steps_to_full")));
  EXPECT_EQ(metrics.scalars.at("served"), 0.0);
  EXPECT_EQ(metrics.series.at("served_cumulative"), (std::vector<double>{0, 0, 0}));
  EXPECT_NEAR(metrics.scalars.at("energy_j_uav0"), 3 * never.env->hover_energy_j(), 1e-6);
  EXPECT_NEAR(metrics.scalars.at("avg_power_w"), 3 * never.env->hover_energy_j() / (3 * 30.0), 1e-6);
  EXPECT_NEAR(metrics.scalars.at("avg_power_active_w"), never.env->hover_energy_j() / 30.0, 1e-6);
}

TEST(UavbsEnv, StepsToFullCountsTheSlotThatServedTheLastUser) {
  Scene scene("39,20,1\n39,25,1\n", "[[45,20,2.5]]", 1);
  UavbsEnv& env = *scene.env;
  int slots = 0;
  while (!env.terminated() && !env.truncated()) {
    const std::vector<int> legal = legal_actions(env, 0);
    env.step(std::vector<int>{legal.back()});
    ++slots;
    const EpisodeMetrics metrics = env.metrics();
    EXPECT_EQ(metrics.series.at("served_cumulative").size(), static_cast<std::size_t>(slots));
    EXPECT_EQ(metrics.scalars.at("connection_ratio"), metrics.scalars.at("served") / 2.0);
  }
  ASSERT_TRUE(env.terminated());
  EXPECT_EQ(env.metrics().scalars.at("steps_to_full"), slots);
  EXPECT_EQ(env.associations().size(), 2u);
  EXPECT_EQ(env.trajectory().size(), static_cast<std::size_t>(slots + 1));
  EXPECT_EQ(env.action_history().size(), static_cast<std::size_t>(slots));
}

TEST(UavbsEnv, FixedLayoutComesFromTheRunSeedPerEpisodeFromTheResetSeed) {
  auto fixed = make_env({"users.count=10"}, 7);
  fixed->reset(1);
  const std::vector<Vec3> first(fixed->user_positions_m().begin(), fixed->user_positions_m().end());
  const std::vector<Vec3> starts(fixed->uav_positions_m().begin(), fixed->uav_positions_m().end());
  fixed->reset(2);
  EXPECT_EQ(std::vector<Vec3>(fixed->user_positions_m().begin(), fixed->user_positions_m().end()), first);
  EXPECT_EQ(std::vector<Vec3>(fixed->uav_positions_m().begin(), fixed->uav_positions_m().end()), starts);
  auto other_run = make_env({"users.count=10"}, 8);
  other_run->reset(1);
  EXPECT_NE(std::vector<Vec3>(other_run->user_positions_m().begin(), other_run->user_positions_m().end()), first);

  auto episodic = make_env({"users.count=10", "users.layout=per_episode"}, 7);
  EXPECT_TRUE(episodic->spec().seed_dependent);
  episodic->reset(1);
  const std::vector<Vec3> a(episodic->user_positions_m().begin(), episodic->user_positions_m().end());
  episodic->reset(2);
  const std::vector<Vec3> b(episodic->user_positions_m().begin(), episodic->user_positions_m().end());
  episodic->reset(1);
  const std::vector<Vec3> c(episodic->user_positions_m().begin(), episodic->user_positions_m().end());
  EXPECT_NE(a, b);
  EXPECT_EQ(a, c);
  // Users on floors, inside the margins; UAVs at the start offset on the grid.
  for (const Vec3& u : a) {
    EXPECT_GE(u.x(), 0.5);
    EXPECT_LE(u.x(), 39.5);
    EXPECT_NEAR(std::fmod(u.z(), 5.0), 1.0, 1e-9);
  }
  for (int m = 0; m < 4; ++m) EXPECT_TRUE(episodic->regions()[m].is_on_grid(episodic->uav_positions_m()[m]));
  EXPECT_EQ(episodic->uav_positions_m()[0].x(), 50.0);
  EXPECT_EQ(episodic->uav_positions_m()[2].x(), -10.0);
}

TEST(UavbsEnv, LayoutFileAndStartPositionsAreValidated) {
  TempDir dir;
  auto with_file = [&](const std::string& contents) {
    const auto file = dir.write("layout.csv", contents);
    return error_of([&] { make_env({"users.layout_file=\"" + file.string() + "\""}); });
  };
  EXPECT_THAT(with_file("a,b,c\n1,1,1\n"), HasSubstr("layout.csv:1: the header"));
  EXPECT_THAT(with_file("x,y,z\n1,1,1\n2,x2,1\n"), HasSubstr("layout.csv:3: \"x2\" is not a number"));
  EXPECT_THAT(with_file("x,y,z\n1,1\n"), HasSubstr("layout.csv:2: expected 3 values"));
  EXPECT_THAT(with_file("x,y,z\n1,1,1\n41,1,1\n"), HasSubstr("user 1 (data row 2)"));
  EXPECT_THAT(with_file("x,y,z\n"), HasSubstr("no users"));
  std::string many = "x,y,z\n";
  for (int i = 0; i < 41; ++i) many += "10,10,1\n";
  EXPECT_THAT(with_file(many), HasSubstr("users.max_count"));
  EXPECT_THAT(error_of([] { make_env({"users.layout_file=\"/nonexistent/u.csv\""}); }), HasSubstr("cannot open"));
  // A good file: its rows are the users.
  const auto good = dir.write("good.csv", "x,y,z\n10,10,1\n30,30,16\n");
  auto env = make_env({"users.layout_file=\"" + good.string() + "\""});
  env->reset(5);
  ASSERT_EQ(env->user_count(), 2);
  EXPECT_EQ(env->user_positions_m()[1], Vec3(30, 30, 16));

  EXPECT_THAT(error_of([] { make_env({"users.count=41"}); }), HasSubstr("users.max_count"));
  EXPECT_THAT(error_of([] { make_env({"uav.count=2", "uav.start_positions=[[50,20,2.5]]"}); }),
              HasSubstr("1 positions for uav.count = 2"));
  EXPECT_THAT(error_of([] { make_env({"uav.count=1", "uav.start_positions=[[70,20,2.5]]"}); }),
              HasSubstr("outside its region"));
  EXPECT_THAT(error_of([] { make_env({"uav.count=1", "uav.start_positions=[[50,21,2.5]]"}); }),
              HasSubstr("not on the grid"));
  EXPECT_NO_THROW(make_env({"uav.count=1", "uav.start_positions=[[50,20,2.5]]"}));
}

TEST(UavbsEnv, ObservationLayoutAndNormalisation) {
  Scene scene("39,20,1\n20,20,46\n", "[[50,20,7.5],[20,60,47.5]]", 2,
              {"users.max_count=4", "episode.max_steps=10", "dual.allow_hover_in_association=true"});
  UavbsEnv& env = *scene.env;
  StepView view = env.reset(0);
  ASSERT_EQ(env.spec().obs_dim, 6 + 3 * 4);
  const float* o0 = view.observations.data();
  EXPECT_FLOAT_EQ(o0[0], (50.0f - 45.0f) / 15.0f);
  EXPECT_FLOAT_EQ(o0[1], 0.5f);
  EXPECT_FLOAT_EQ(o0[2], (7.5f - 2.5f) / 45.0f);
  EXPECT_FLOAT_EQ(o0[3], 1.0f);
  EXPECT_FLOAT_EQ(o0[4], 0.0f);
  EXPECT_FLOAT_EQ(o0[5], 0.0f);
  for (int n = 0; n < 2; ++n) {
    const double snr = env.snr_db(0, n);
    const bool observed = snr >= -6.4;
    EXPECT_FLOAT_EQ(o0[6 + 3 * n], observed ? static_cast<float>(std::clamp(snr / 60.0, -1.0, 1.0)) : 0.0f);
    EXPECT_EQ(o0[7 + 3 * n], observed ? 1.0f : 0.0f);
    EXPECT_EQ(o0[8 + 3 * n], snr >= -4.4 ? 1.0f : 0.0f);
  }
  for (int i = 6 + 3 * 2; i < 18; ++i) EXPECT_EQ(o0[i], 0.0f);  // padding slots
  const float* o1 = view.observations.data() + 18;
  EXPECT_FLOAT_EQ(o1[0], 20.0f / 40.0f);
  EXPECT_FLOAT_EQ(o1[1], 1.0f);
  EXPECT_FLOAT_EQ(o1[2], 1.0f);
  ASSERT_TRUE(env.is_candidate(0, 0));
  view = env.step(std::vector<int>{7, 0});
  ASSERT_EQ(env.served()[0], 1);
  EXPECT_FLOAT_EQ(view.observations[4], 0.1f);
  EXPECT_FLOAT_EQ(view.observations[5], 0.5f);  // served 1 of N = 2
  EXPECT_EQ(view.observations[6], 0.0f);         // served users are not observed
  EXPECT_EQ(view.observations[7], 0.0f);
  EXPECT_EQ(view.observations[8], 0.0f);
  EXPECT_LT(view.observations[3], 1.0f);
  EXPECT_EQ(std::vector<float>(view.state.begin(), view.state.end()),
            std::vector<float>(view.observations.begin(), view.observations.end()));
}

TEST(UavbsEnv, LeakageAndRequestHistoryObservationBlocks) {
  // The joint-rule scene: both requests at 64-QAM fail together (UAV 0's link is below 10 dB).
  const std::string users = "35,20,1\n39,39,1\n";
  const std::string starts = "[[45,20,2.5],[40,45,2.5]]";
  Scene scene(users, starts, 2,
              {"channel.sinr_threshold_db=10.0", "users.max_count=4", "observation.leakage=true",
               "observation.request_history=true"});
  UavbsEnv& env = *scene.env;
  const int D = 6 + 3 * 4, leakage = D, previous = D + 4;
  ASSERT_EQ(env.spec().obs_dim, D + 4 + 2 * 4);
  ASSERT_EQ(env.spec().observation_fields.size(), 7u);
  EXPECT_EQ(env.spec().observation_fields[5].name, "leakage");
  EXPECT_EQ(env.spec().observation_fields[6].name, "request_history");
  EXPECT_EQ(env.spec().observation_fields[6].offset, previous);
  StepView view = env.reset(0);
  auto obs = [&](int agent, int index) { return view.observations[static_cast<std::size_t>(agent) * env.spec().obs_dim + index]; };
  for (int n = 0; n < 2; ++n) {
    // Agent 0's leakage is the user's SNR at UAV 1, and the other way round.
    EXPECT_FLOAT_EQ(obs(0, leakage + n), static_cast<float>(std::clamp(env.snr_db(1, n) / 60.0, -1.0, 1.0)));
    EXPECT_FLOAT_EQ(obs(1, leakage + n), static_cast<float>(std::clamp(env.snr_db(0, n) / 60.0, -1.0, 1.0)));
  }
  EXPECT_NE(obs(0, leakage), obs(0, leakage + 1));
  for (int agent = 0; agent < 2; ++agent) {
    for (int i = 2; i < 4; ++i) EXPECT_EQ(obs(agent, leakage + i), 0.0f);  // padding slots
    for (int i = 0; i < 8; ++i) EXPECT_EQ(obs(agent, previous + i), 0.0f);  // nothing before the first slot
  }
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_TRUE(env.is_candidate(1, 1));
  view = env.step(std::vector<int>{7, 8});
  ASSERT_TRUE(env.last_served().empty());
  // Agent 0 sees that UAV 1 requested user 1 and that its own request for user 0 failed.
  EXPECT_EQ(obs(0, previous + 0), 0.0f);
  EXPECT_EQ(obs(0, previous + 1), 1.0f);
  EXPECT_EQ(obs(0, previous + 4 + 0), 1.0f);
  EXPECT_EQ(obs(0, previous + 4 + 1), 0.0f);
  EXPECT_EQ(obs(1, previous + 0), 1.0f);
  EXPECT_EQ(obs(1, previous + 1), 0.0f);
  EXPECT_EQ(obs(1, previous + 4 + 0), 0.0f);
  EXPECT_EQ(obs(1, previous + 4 + 1), 1.0f);
  // The same failure again changes nothing; then both request user 1: UAV 1 hears it better and
  // serves it (its marks clear), UAV 0 loses the duplicate, and its unsuccessful requests now
  // cover every user it could still serve, so its marks clear too.
  ASSERT_TRUE(env.is_candidate(0, 1));
  ASSERT_TRUE(env.is_candidate(1, 0));
  view = env.step(std::vector<int>{7, 8});
  EXPECT_EQ(obs(0, previous + 4 + 0), 1.0f);
  EXPECT_EQ(obs(1, previous + 4 + 1), 1.0f);
  ASSERT_GT(env.snr_db(1, 1), env.snr_db(0, 1));
  view = env.step(std::vector<int>{8, 8});
  ASSERT_EQ(std::vector<int>(env.last_served().begin(), env.last_served().end()), (std::vector<int>{1}));
  for (int agent = 0; agent < 2; ++agent)
    for (int i = 0; i < 4; ++i) EXPECT_EQ(obs(agent, previous + 4 + i), 0.0f) << agent << " " << i;
  EXPECT_EQ(obs(1, previous + 1), 1.0f);  // UAV 0 requested user 1 in this slot
  // A served user: no leakage (it no longer transmits), and a success is not a failure.
  Scene alone(users, starts, 2,
              {"channel.sinr_threshold_db=10.0", "users.max_count=4", "observation.leakage=true",
               "observation.request_history=true", "dual.allow_hover_in_association=true"});
  view = alone.env->step(std::vector<int>{0, 8});
  ASSERT_EQ(alone.env->served()[1], 1);
  const int stride = alone.env->spec().obs_dim;
  EXPECT_EQ(view.observations[leakage + 1], 0.0f);
  EXPECT_NE(view.observations[leakage + 0], 0.0f);
  EXPECT_EQ(view.observations[previous + 1], 1.0f);             // agent 0: UAV 1 requested user 1
  EXPECT_EQ(view.observations[stride + previous + 4 + 1], 0.0f);  // agent 1 served it
  // reset() clears the previous slot.
  view = alone.env->reset(0);
  for (int i = 0; i < 8; ++i) EXPECT_EQ(view.observations[previous + i], 0.0f);
}

TEST(UavbsEnv, DifferenceRewardCreditsTheRequestThatBrokeTheJointAssociation) {
  // The joint-rule scene: UAV 1's link alone would succeed at 64-QAM, UAV 0's alone too, but
  // together UAV 0's falls below 10 dB and neither is served.
  const std::string users = "35,20,1\n39,39,1\n", starts = "[[45,20,2.5],[40,45,2.5]]";
  const std::vector<std::string> sets = {"channel.sinr_threshold_db=10.0", "dual.allow_hover_in_association=true",
                                         "reward.w=[0,1,0,0,0]"};
  auto difference = sets;
  difference.push_back("reward.common=difference");
  Scene team(users, starts, 2, sets), credit(users, starts, 2, difference);
  for (Scene* scene : {&team, &credit}) {
    scene->env->step(std::vector<int>{7, 8});
    ASSERT_TRUE(scene->env->last_served().empty());
  }
  // Team: nobody served, 0 for both. Difference: without either request the other would have
  // been served, so each request cost the team one user.
  EXPECT_EQ(team.env->last_reward_terms()[0].common, 0.0);
  EXPECT_EQ(credit.env->last_reward_terms()[0].common, -1.0);
  EXPECT_EQ(credit.env->last_reward_terms()[1].common, -1.0);
  EXPECT_FLOAT_EQ(credit.env->last_rewards()[0], -1.0f);
  // One request alone succeeds: +1 to the UAV that served, 0 to the one that hovered (the team
  // reward gives both 1).
  Scene team_alone(users, starts, 2, sets), credit_alone(users, starts, 2, difference);
  for (Scene* scene : {&team_alone, &credit_alone}) {
    scene->env->step(std::vector<int>{7, 0});
    ASSERT_EQ(scene->env->last_served().size(), 1u);
  }
  EXPECT_EQ(team_alone.env->last_reward_terms()[1].common, 1.0);
  EXPECT_EQ(credit_alone.env->last_reward_terms()[0].common, 1.0);
  EXPECT_EQ(credit_alone.env->last_reward_terms()[1].common, 0.0);
  // The counterfactual changes no state: the two envs agree on everything but the common term.
  EXPECT_EQ(std::vector<std::uint8_t>(team.env->served().begin(), team.env->served().end()),
            std::vector<std::uint8_t>(credit.env->served().begin(), credit.env->served().end()));
  ASSERT_EQ(credit.env->last_requests().size(), 2u);
  EXPECT_DOUBLE_EQ(credit.env->last_requests()[0].sinr_db, team.env->last_requests()[0].sinr_db);
}

TEST(UavbsEnv, NoRepeatMasksTheUsersAUavFailedWithUntilTheyCoverItsCandidates) {
  // The joint-rule scene: both UAVs have both users as candidates; (7, 8) fails at 64-QAM.
  const std::string users = "35,20,1\n39,39,1\n", starts = "[[45,20,2.5],[40,45,2.5]]";
  Scene scene(users, starts, 2, {"channel.sinr_threshold_db=10.0", "dual.repeat_failed_requests=false"});
  UavbsEnv& env = *scene.env;
  ASSERT_EQ(legal_actions(env, 0), (std::vector<int>{7, 8}));
  env.step(std::vector<int>{7, 8});
  ASSERT_TRUE(env.last_served().empty());
  EXPECT_EQ(legal_actions(env, 0), (std::vector<int>{8}));
  EXPECT_EQ(legal_actions(env, 1), (std::vector<int>{7}));
  EXPECT_THROW(env.step(std::vector<int>{7, 7}), IllegalActionError);
  // The default repeats freely.
  Scene repeat(users, starts, 2, {"channel.sinr_threshold_db=10.0"});
  repeat.env->step(std::vector<int>{7, 8});
  EXPECT_EQ(legal_actions(*repeat.env, 0), (std::vector<int>{7, 8}));
  // Both swap users and fail again: each UAV has now failed with every candidate, so both
  // users are allowed again (the masks never empty a candidate set).
  std::vector<double> sinr(2);
  link_sinr_db(env.received_power_view(), std::vector<Link>{{0, 1}, {1, 0}}, env.noise_mw(), sinr);
  ASSERT_LT(std::min(sinr[0], sinr[1]), 10.0);
  env.step(std::vector<int>{8, 7});
  ASSERT_TRUE(env.last_served().empty());
  EXPECT_EQ(legal_actions(env, 0), (std::vector<int>{7, 8}));
  EXPECT_EQ(legal_actions(env, 1), (std::vector<int>{7, 8}));
  EXPECT_THAT(error_of([] { make_env({"action_space=flat", "dual.repeat_failed_requests=false"}); }),
              HasSubstr("dual.repeat_failed_requests"));
}

TEST(UavbsEnv, AllUavsModeMovesEveryUavWhenOneHasNoCandidate) {
  // UAV 0 has a candidate, UAV 1 none: per_uav puts UAV 0 in association mode, all_uavs moves both.
  const std::string users = "39,20,1\n5,5,46\n", starts = "[[45,20,2.5],[20,60,47.5]]";
  const std::vector<std::string> sets = {"channel.sinr_threshold_db=55", "users.max_count=5"};
  Scene per_uav(users, starts, 2, sets);
  ASSERT_TRUE(per_uav.env->is_candidate(0, 0));
  ASSERT_EQ(legal_actions(*per_uav.env, 0), (std::vector<int>{7}));
  auto all_sets = sets;
  all_sets.push_back("dual.association_mode=all_uavs");
  Scene all(users, starts, 2, all_sets);
  const std::vector<int> moves = {0, 1, 2, 3, 4, 5, 6};
  EXPECT_TRUE(all.env->is_candidate(0, 0));  // still a candidate, but every UAV moves
  EXPECT_EQ(legal_actions(*all.env, 0), moves);
  EXPECT_EQ(legal_actions(*all.env, 1), moves);
  // When every UAV has a candidate both rules put every UAV in association mode.
  Scene both("35,20,1\n39,39,1\n", "[[45,20,2.5],[40,45,2.5]]", 2, {"dual.association_mode=all_uavs"});
  for (int m = 0; m < 2; ++m)
    for (int action : legal_actions(*both.env, m)) EXPECT_GE(action, kMoveActionCount);
  // The rule belongs to the dual space.
  EXPECT_THAT(error_of([] { make_env({"action_space=flat", "dual.association_mode=all_uavs"}); }),
              HasSubstr("dual.association_mode"));
}

TEST(UavbsEnv, CheckEnvironmentPassesForDefaultAndWallsPresets) {
  for (const char* preset : {"configs/uavbs/default.toml", "configs/uavbs/walls.toml",
                             "configs/uavbs/layout_file.toml"}) {
    const Experiment experiment = load_experiment(preset, {"scenario.users.layout=per_episode"});
    const auto checks = check_environment(
        [&] { return experiment.scenario->make(experiment.scenario_params, experiment.seed); }, 3, 11);
    for (const auto& check : checks)
      EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << preset << ": " << check.name << ": " << check.detail;
  }
  const Experiment fixed = load_experiment("configs/uavbs/default.toml", {});
  for (const auto& check : check_environment([&] { return fixed.scenario->make(fixed.scenario_params, fixed.seed); }, 2, 3))
    EXPECT_NE(check.outcome, EnvCheck::Outcome::Fail) << check.name << ": " << check.detail;
}

TEST(UavbsEnv, PresetsLoad) {
  const std::vector<std::pair<std::string, double>> thresholds = {
      {"qpsk", -4.4}, {"16qam", 4.2}, {"64qam", 10.0}};
  for (const auto& [name, value] : thresholds) {
    const Experiment e = load_experiment("configs/uavbs/" + name + ".toml", {});
    EXPECT_EQ(UavbsConfig::from_params(e.scenario_params).sinr_threshold_db, value);
  }
  for (int n : {20, 24, 28, 32, 36, 40}) {
    const Experiment e = load_experiment(fmt::format("configs/uavbs/users{}.toml", n), {});
    EXPECT_EQ(UavbsConfig::from_params(e.scenario_params).users.count, n);
  }
  const Experiment walls = load_experiment("configs/uavbs/walls.toml", {});
  EXPECT_EQ(UavbsConfig::from_params(walls.scenario_params).building.walls.size(), 3u);
  const Experiment file = load_experiment("configs/uavbs/layout_file.toml", {});
  EXPECT_EQ(UavbsConfig::from_params(file.scenario_params).file_users_m.size(), 8u);
}

TEST(UavbsEnv, PhysicalMoveModelChargesFlightTimeOnly) {
  Scene scene("20,20,1\n", "[[45,20,2.5]]", 1, {"channel.sinr_threshold_db=60", "energy.move_model=physical"});
  scene.env->step(std::vector<int>{1});
  const double flight_s = 5.0 / 20.0;
  const double expected = 170.330 * flight_s + 128.920 * (30.0 - flight_s);
  EXPECT_NEAR(scene.env->energy_spent_j()[0], expected, 0.05);
  EXPECT_NEAR(scene.env->last_reward_terms()[0].energy, expected / scene.env->hover_energy_j(), 1e-4);
}

// ---- Reward, association records and energy against numbers worked by hand ------------------
//
// The reference pair of MODEL.md section 2.7: user (20, 20, 1), UAV 0 at (50, 20, 2.5):
// PL = 91.986384 dB, SNR = 140 - PL = 48.013616 dB (section 3.1), D = SNR / 60 = 0.80022693.
// The same user from (55, 20, 2.5), one +x step farther: exit point (40, 20, 1.857), d = 35.0321
// m, d_in = 20.0184 m, no floor crossed, PL = 93.319122 dB, SNR 46.680878 dB, D = 0.77801463.
// A user on floor 3, (20, 20, 16), from (50, 20, 2.5): the second row of section 2.7,
// PL = 132.276194 dB, SNR 7.723806 dB, D = 0.12873011. (Computed from eqs. 2-11 with an
// implementation outside the code, as scripts/uavbs_reference_values.py does.)
constexpr double kReferenceSnrDb = 48.013616;
constexpr double kReferenceD = kReferenceSnrDb / 60.0;
constexpr double kOneStepFartherD = 46.680878 / 60.0;
constexpr double kUpperFloorSnrDb = 7.723806;
constexpr double kUpperFloorD = kUpperFloorSnrDb / 60.0;
// Section 4.3 with the Table IV defaults: P_h = 128.920027 W, P_p(20 m/s) = 170.330189 W, 30 s
// slots, E0 = 5870 mAh * 15.2 V * 3.6 = 321206.4 J.
constexpr double kHoverSlotJ = 3867.600806;
constexpr double kMoveSlotJ = 5109.905681;
constexpr double kBatteryJ = 321206.4;

// Eq. (33) with weights that differ term by term, so that a term's sign or weight slipping onto
// another term changes the total: r = w1 r_m + w2 r_c - w3 zeta1 - w4 zeta2 - w5 p_e - w6 with
// w = [0.5, 2, 3, 5, 0.3], zeta1 = 0.7, zeta2 = 1.1, w6 = 0.25. Every expected total is the
// arithmetic of the comment above it.
TEST(UavbsEnv, EachSlotsRewardIsEquation33WithDistinctWeights) {
  const std::vector<std::string> weights = {"reward.w=[0.5, 2.0, 3.0, 5.0, 0.3]", "reward.zeta1=0.7",
                                            "reward.zeta2=1.1", "reward.time_penalty=0.25"};
  auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.begin(), weights.begin(), weights.end());
    return extra;
  };
  {
    // Serving the reference user: r_m = D, r_c = 1, p_e = 1 (a request is charged as hovering).
    // 0.5 * 0.80022693 + 2 * 1 - 0.3 * 1 - 0.25 = 1.85011347.
    Scene scene("20,20,1\n", "[[50,20,2.5]]", 1, with({}));
    ASSERT_NEAR(scene.env->snr_db(0, 0), kReferenceSnrDb, 1e-5);
    const StepView view = scene.env->step(std::vector<int>{7});
    ASSERT_EQ(scene.env->last_served().size(), 1u);
    const RewardTerms& terms = scene.env->last_reward_terms()[0];
    EXPECT_NEAR(terms.individual, kReferenceD, 1e-7);
    EXPECT_EQ(terms.common, 1.0);
    EXPECT_EQ(terms.zeta1, 0.0);
    EXPECT_EQ(terms.zeta2, 0.0);
    EXPECT_DOUBLE_EQ(terms.energy, 1.0);
    EXPECT_NEAR(view.rewards[0], 1.85011347, 1e-5);
  }
  {
    // Flat space, hovering while the user is a candidate: the wrong mode, zeta2 = 1.1; the user
    // stays unserved and observed, so r_m = Phi = D. 0.5 * 0.80022693 - 5 * 1.1 - 0.3 - 0.25
    // = -5.64988653.
    Scene scene("20,20,1\n", "[[50,20,2.5]]", 1, with({"action_space=flat"}));
    const StepView view = scene.env->step(std::vector<int>{kHover});
    const RewardTerms& terms = scene.env->last_reward_terms()[0];
    EXPECT_EQ(terms.zeta2, 1.1);
    EXPECT_EQ(terms.zeta1, 0.0);
    EXPECT_NEAR(terms.individual, kReferenceD, 1e-7);
    EXPECT_EQ(terms.common, 0.0);
    EXPECT_NEAR(view.rewards[0], -5.64988653, 1e-5);
  }
  {
    // No candidate (threshold 60 dB) and a -z move from the lowest height: out of the region, the
    // UAV stays and pays zeta1 = 0.7, charged as hovering. 0.5 * 0.80022693 - 3 * 0.7 - 0.3 - 0.25
    // = -2.24988653.
    Scene scene("20,20,1\n", "[[50,20,2.5]]", 1, with({"channel.sinr_threshold_db=60"}));
    const StepView view = scene.env->step(std::vector<int>{6});
    EXPECT_EQ(scene.env->uav_positions_m()[0], Vec3(50, 20, 2.5));
    const RewardTerms& terms = scene.env->last_reward_terms()[0];
    EXPECT_EQ(terms.zeta1, 0.7);
    EXPECT_EQ(terms.zeta2, 0.0);
    EXPECT_DOUBLE_EQ(terms.energy, 1.0);
    EXPECT_NEAR(view.rewards[0], -2.24988653, 1e-5);
    EXPECT_NEAR(scene.env->energy_j()[0], kBatteryJ - kHoverSlotJ, 1e-3);
  }
  {
    // A +x move inside the region: p_e = P_p / P_h = 170.330189 / 128.920027 = 1.32120814, the
    // slot costs 5109.905681 J, and r_m = Phi after the move = 0.77801463.
    // 0.5 * 0.77801463 - 0.3 * 1.32120814 - 0.25 = -0.25735513.
    Scene scene("20,20,1\n", "[[50,20,2.5]]", 1, with({"channel.sinr_threshold_db=60"}));
    const StepView view = scene.env->step(std::vector<int>{1});
    EXPECT_EQ(scene.env->uav_positions_m()[0], Vec3(55, 20, 2.5));
    const RewardTerms& terms = scene.env->last_reward_terms()[0];
    EXPECT_NEAR(terms.energy, 1.32120814, 1e-7);
    EXPECT_NEAR(terms.individual, kOneStepFartherD, 1e-7);
    EXPECT_EQ(terms.zeta1, 0.0);
    EXPECT_NEAR(view.rewards[0], -0.25735513, 1e-5);
    EXPECT_NEAR(scene.env->energy_spent_j()[0], kMoveSlotJ, 1e-3);
    EXPECT_NEAR(scene.env->energy_j()[0], kBatteryJ - kMoveSlotJ, 1e-3);
    // Observation entry 3 is E_m / E0 = 316096.494319 / 321206.4 = 0.98409152.
    EXPECT_NEAR(view.observations[3], 0.98409152, 1e-6);
  }
}

// Potential shaping (section 7.1) on the reference pair: one step -x from (55, 20, 2.5) to
// (50, 20, 2.5) gives gamma Phi(after) - Phi(before) = 0.9 * 0.80022693 - 0.77801463 = -0.05781039.
TEST(UavbsEnv, PotentialShapingOfTheReferencePairByHand) {
  Scene scene("20,20,1\n", "[[55,20,2.5]]", 1,
              {"channel.sinr_threshold_db=60", "reward.shaping=potential", "reward.gamma=0.9", "reward.w=[1,0,0,0,0]"});
  const StepView view = scene.env->step(std::vector<int>{2});
  EXPECT_NEAR(scene.env->last_reward_terms()[0].individual, -0.05781039, 1e-7);
  EXPECT_NEAR(view.rewards[0], -0.05781039, 1e-6);
}

// Every association records its slot, UAV, user, SINR, MCS (Table III) and data rate, and the
// episode's metrics average them (section 8). One UAV, so each SINR is its SNR: the reference
// user at 48.013616 dB is MCS 19 (from 17.6 dB), 64QAM at 873/1024: 6 * 873/1024 * 20 MHz =
// 102.3046875 Mbit/s; the floor-3 user at 7.723806 dB is MCS 8 (7.2 to 8.1 dB), 16QAM at 553/1024:
// 4 * 553/1024 * 20 MHz = 43.203125 Mbit/s.
TEST(UavbsEnv, AssociationsRecordTheReferenceLinksSinrMcsAndRate) {
  Scene scene("20,20,1\n20,20,16\n", "[[50,20,2.5]]", 1);
  UavbsEnv& env = *scene.env;
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_TRUE(env.is_candidate(0, 1));  // 7.72 dB >= Gamma = -4.4 dB
  env.step(std::vector<int>{7});
  env.step(std::vector<int>{8});
  ASSERT_TRUE(env.terminated());
  ASSERT_EQ(env.associations().size(), 2u);
  const Association& first = env.associations()[0];
  EXPECT_EQ(first.slot, 0);
  EXPECT_EQ(first.uav, 0);
  EXPECT_EQ(first.user, 0);
  EXPECT_NEAR(first.sinr_db, kReferenceSnrDb, 1e-5);
  EXPECT_EQ(first.mcs, 19);
  EXPECT_NEAR(first.rate_mbps, 102.3046875, 1e-9);
  const Association& second = env.associations()[1];
  EXPECT_EQ(second.slot, 1);
  EXPECT_EQ(second.user, 1);
  EXPECT_NEAR(second.sinr_db, kUpperFloorSnrDb, 1e-5);
  EXPECT_EQ(second.mcs, 8);
  EXPECT_NEAR(second.rate_mbps, 43.203125, 1e-9);

  const EpisodeMetrics metrics = env.metrics();
  const auto& s = metrics.scalars;
  EXPECT_NEAR(s.at("association_sinr_db_mean"), (48.013616 + 7.723806) / 2, 1e-5);
  EXPECT_NEAR(s.at("association_rate_mbps_mean"), (102.3046875 + 43.203125) / 2, 1e-9);
  EXPECT_EQ(s.at("served"), 2.0);
  EXPECT_EQ(s.at("served_by_uav0"), 2.0);
  EXPECT_EQ(s.at("steps_to_full"), 2.0);
  // Two requesting slots, each charged as hovering: 2 * 3867.600806 J; over the 60 x 30 s window
  // 7735.201612 / 1800 = 4.29733423 W; over the 2 active slots P_h = 128.920027 W.
  EXPECT_NEAR(s.at("energy_j_uav0"), 2 * kHoverSlotJ, 1e-3);
  EXPECT_NEAR(s.at("avg_power_w"), 4.29733423, 1e-6);
  EXPECT_NEAR(s.at("avg_power_active_w"), 128.920027, 1e-5);
  // Default weights [1, 1, 1, 1, 0.1]: (D + 1 - 0.1) per slot, 1.70022693 + 1.02873011.
  EXPECT_NEAR(s.at("reward_total_agent0"), 2.72895704, 1e-5);
}

// Eq. (17) in a slot: two UAVs request at once and each user interferes at the other UAV through
// its own path loss to that UAV (eq. 16). Users u0 = (20, 20, 1), u1 = (20, 20, 16); UAV 0 east at
// (50, 20, 2.5), UAV 1 north at (20, 50, 17.5). Path losses (dB) by eqs. 2-11: u0 -> UAV 0 91.986384,
// u1 -> UAV 0 132.276194, u0 -> UAV 1 130.805598, u1 -> UAV 1 91.986384. With P_I = 20 dBm and
// sigma^2 = -120 dBm: SINR(UAV 0, u0) = 10 log10(10^-7.1986 / (10^-11.2276 + 10^-12)) = 39.612051 dB
// and SINR(UAV 1, u1) = 38.325554 dB. Reading the interferer's loss at its own UAV instead would
// swap the two values.
TEST(UavbsEnv, SimultaneousRequestsInterfereThroughTheInterferersPathLossToTheOtherUav) {
  Scene scene("20,20,1\n20,20,16\n", "[[50,20,2.5],[20,50,17.5]]", 2, {"association.rule=per_link"});
  UavbsEnv& env = *scene.env;
  EXPECT_NEAR(env.path_loss_db()[0 * 2 + 1], 132.276194, 1e-5);
  EXPECT_NEAR(env.path_loss_db()[1 * 2 + 0], 130.805598, 1e-5);
  ASSERT_TRUE(env.is_candidate(0, 0));
  ASSERT_TRUE(env.is_candidate(1, 1));
  env.step(std::vector<int>{7, 8});
  ASSERT_EQ(env.last_requests().size(), 2u);
  EXPECT_EQ(env.last_requests()[0].uav, 0);
  EXPECT_NEAR(env.last_requests()[0].sinr_db, 39.612051, 1e-5);
  EXPECT_EQ(env.last_requests()[1].uav, 1);
  EXPECT_NEAR(env.last_requests()[1].sinr_db, 38.325554, 1e-5);
  EXPECT_TRUE(env.last_requests()[0].success);
  EXPECT_TRUE(env.last_requests()[1].success);
}

TEST(UavbsEnv, StepDoesNotAllocate) {
  const long at_start = heap_allocations();
  make_env({});
  ASSERT_GT(heap_allocations(), at_start);  // the counter sees the library's allocations
  for (const char* space : {"dual", "flat"}) {
    auto env = make_env({std::string("action_space=") + space, "association.rule=per_link"});
    StepView view = env->reset(1);
    Rng rng(5);
    const int M = env->spec().num_agents, A = env->spec().num_actions;
    std::vector<int> joint(M), legal;
    legal.reserve(A);
    long during_steps = 0;
    int steps = 0;
    while (!view.terminated && !view.truncated) {
      for (int m = 0; m < M; ++m) {
        legal.clear();
        for (int a = 0; a < A; ++a)
          if (view.action_masks[m * A + a]) legal.push_back(a);
        joint[m] = legal[rng.uniform_int(legal.size())];
      }
      const long before = heap_allocations();
      view = env->step(joint);
      during_steps += heap_allocations() - before;
      ++steps;
    }
    EXPECT_GT(steps, 0);
    EXPECT_EQ(during_steps, 0) << space << ": allocations in " << steps << " steps";
  }
}

}  // namespace
}  // namespace marl::uavbs
