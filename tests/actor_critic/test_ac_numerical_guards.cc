// Numerical guards of the actor-critic learners (iac, maddpg, ippo, mappo) and their inference cost: a
// non-finite loss, value, policy logit or transition stops training with an error naming the
// step, the episode and the agent, writes failure.json and keeps the newest checkpoint from
// before the fault, from which --resume continues.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <nlohmann/json.hpp>

#include "algorithms/iac/iac_learner.h"
#include "algorithms/maddpg/maddpg_learner.h"
#include "framework/config/loader.h"
#include "framework/core/io.h"
#include "tests/learner_checks/poisoned_scenario.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::AnyOf;
using ::testing::HasSubstr;
using marl::testing::checkpoint_episodes;
using marl::testing::TempDir;
using marl::testing::train_until_fault;

// Two agents, 5 steps per episode, a checkpoint every 2 episodes, small networks.
std::string config_text(const std::string& algo, const std::string& poison, int episode, int step) {
  std::string text = "[run]\nseed = 9\n"
                     "[trainer]\nepisodes = 12\neval_every = 4\neval_episodes = 2\ncheckpoint_every = 2\n"
                     "keep_checkpoints = 10\nprogress = \"none\"\nthreads = 1\ntensorboard = false\n"
                     "[scenario]\nname = \"poisoned\"\nagents = 2\nsteps = 5\npoison = \"" +
                     poison + "\"\npoison_episode = " + std::to_string(episode) +
                     "\npoison_step = " + std::to_string(step) + "\npoison_agent = 1\n"
                     "[algo]\nname = \"" + algo + "\"\nactor.hidden = [16]\ncritic.hidden = [16]\n";
  // MADDPG: the replay holds the last 32 transitions and each update samples 32 of them.
  if (algo == "maddpg") text += "batch_size = 32\nreplay.capacity = 32\nreplay.warmup = 8\n";
  // IPPO and MAPPO: rounds of two episodes side by side, one update after each.
  if (algo == "ippo" || algo == "mappo") text += "num_envs = 2\n";
  return text;
}

// What every fault must leave behind: failure.json with the fault's fields, no checkpoint
// after it, and a run that --resume continues from that checkpoint to the same fault.
void expect_fault_handled(const fs::path& config, const fs::path& run, const testing::FaultSeen& seen) {
  const NumericalFault& fault = seen.fault;
  const auto checkpoints = checkpoint_episodes(run);
  ASSERT_FALSE(checkpoints.empty());
  EXPECT_EQ(checkpoints.back(), (fault.episode - 1) / 2 * 2);
  const auto record = nlohmann::json::parse(read_text_file(run / "failure.json"));
  EXPECT_EQ(record["quantity"], fault.quantity);
  EXPECT_EQ(record["agent"], fault.agent);
  EXPECT_EQ(record["total_step"], fault.total_step);
  EXPECT_EQ(record["episode"], fault.episode);
  EXPECT_THAT(record["last_checkpoint"].get<std::string>(), HasSubstr(fmt::format("episode_{:09}.ckpt", checkpoints.back())));
  EXPECT_THAT(seen.message, HasSubstr("for agent " + std::to_string(fault.agent)));
  EXPECT_THAT(seen.message, HasSubstr("step " + std::to_string(fault.total_step) + ", episode " + std::to_string(fault.episode)));
  const auto again = train_until_fault(config, run, /*resume=*/true);
  ASSERT_TRUE(again) << "the resumed run finished";
  EXPECT_EQ(again->fault.total_step, fault.total_step);
  EXPECT_EQ(again->fault.quantity, fault.quantity);
  EXPECT_EQ(again->fault.agent, fault.agent);
  EXPECT_EQ(checkpoint_episodes(run), checkpoints);
}

class ActorCriticGuards : public ::testing::Test {
 protected:
  void SetUp() override { testing::register_poisoned_scenario(); }
};

TEST_F(ActorCriticGuards, IacStopsAtTheUpdateOfThePoisonedEpisode) {
  TempDir dir;
  const auto config = dir.write("iac.toml", config_text("iac", "huge_reward", 7, 3));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38";
  // One on-policy update per episode, at its end: the 7th, after 7 * 5 steps.
  EXPECT_EQ(seen->fault.where, "update");
  EXPECT_THAT(seen->fault.quantity, AnyOf("actor_loss", "critic_loss"));
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.update, 7);
  EXPECT_EQ(seen->fault.total_step, 35);
  EXPECT_EQ(seen->fault.episode, 7);
  EXPECT_EQ(seen->fault.episode_step, 5);
  EXPECT_THAT(seen->message, HasSubstr("at update 7 (step 35, episode 7, step 5 of the episode)"));
  expect_fault_handled(config, run, *seen);
}

TEST_F(ActorCriticGuards, IacCatchesANanObservationInItsPolicy) {
  TempDir dir;
  const auto config = dir.write("iac.toml", config_text("iac", "nan_observation", 5, 0));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen);
  EXPECT_EQ(seen->fault.where, "act");
  EXPECT_EQ(seen->fault.quantity, "policy_logit");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.total_step, 4 * 5 + 1);
  EXPECT_EQ(seen->fault.episode_step, 1);
  expect_fault_handled(config, run, *seen);
}

TEST_F(ActorCriticGuards, MaddpgStopsAtTheCriticUpdate) {
  TempDir dir;
  const auto config = dir.write("maddpg.toml", config_text("maddpg", "huge_reward", 7, 3));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38";
  // Agent 1's critic target is 3e38: its squared error overflows.
  EXPECT_EQ(seen->fault.where, "update");
  EXPECT_EQ(seen->fault.quantity, "critic_loss");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_THAT(seen->fault.episode, AnyOf(7, 8));
  EXPECT_GE(seen->fault.total_step, 6 * 5 + 3);
  EXPECT_GT(seen->fault.update, 0);
  EXPECT_FALSE(std::isfinite(seen->fault.values.at("critic_loss")));
  expect_fault_handled(config, run, *seen);
}

TEST_F(ActorCriticGuards, MaddpgCatchesANanRewardWhenObserved) {
  TempDir dir;
  const auto config = dir.write("maddpg.toml", config_text("maddpg", "nan_reward", 3, 2));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen);
  EXPECT_EQ(seen->fault.where, "observe");
  EXPECT_EQ(seen->fault.quantity, "reward");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.total_step, 2 * 5 + 2);
  EXPECT_EQ(seen->fault.episode, 3);
  EXPECT_EQ(seen->fault.episode_step, 2);
  expect_fault_handled(config, run, *seen);
}

// Only the actors act: the critics (and MADDPG's target networks) are not counted.
EnvSpec small_spec() {
  EnvSpec spec;
  spec.name = "small";
  spec.num_agents = 2;
  spec.obs_dim = 4;
  spec.num_actions = 3;
  return spec;
}

config::Params small_params(const config::Schema& schema) {
  config::Table table;
  config::apply_overrides(table, {"actor.hidden=[8, 6]", "critic.hidden=[32, 32]"});
  return config::validate_section("algo", schema, table);
}

// A round of episodes played side by side: the fault names the episode of the copy that saw it.
// Episode 6 is the second copy of the round 5-6; its first observation is NaN, so its first act
// faults after copy 0's first step of the round (4 * 5 + 1 steps before).
TEST_F(ActorCriticGuards, MappoNamesTheEpisodeOfTheCopyWhoseObservationWasNan) {
  TempDir dir;
  const auto config = dir.write("mappo.toml", config_text("mappo", "nan_observation", 6, 0));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen);
  EXPECT_EQ(seen->fault.where, "act");
  EXPECT_EQ(seen->fault.quantity, "policy_logit");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.episode, 6);
  EXPECT_EQ(seen->fault.episode_step, 1);
  EXPECT_EQ(seen->fault.total_step, 4 * 5 + 2);
  expect_fault_handled(config, run, *seen);
}

// A reward of 3e38 in episode 7 (the first copy of the round 7-8) overflows the update after
// the round: the rollout-wide standardisation of the advantages fails for every agent, and the
// fault names agent 1, whose advantages are the huge ones, the round's last episode, and that it
// came after the round.
TEST_F(ActorCriticGuards, MappoStopsAtTheUpdateAfterThePoisonedRound) {
  TempDir dir;
  const auto config = dir.write("mappo.toml", config_text("mappo", "huge_reward", 7, 3));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38";
  EXPECT_EQ(seen->fault.where, "update");
  EXPECT_EQ(seen->fault.quantity, "advantage");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_GT(seen->fault.values.at("advantage_abs_max"), 1e37);
  EXPECT_EQ(seen->fault.episode, 8);
  EXPECT_EQ(seen->fault.episode_step, -1);
  EXPECT_EQ(seen->fault.total_step, 8 * 5);
  EXPECT_THAT(seen->message, HasSubstr("after the round of training episodes 7 to 8, played side by side"));
  expect_fault_handled(config, run, *seen);
}

// A NaN reward in episode 7 (the first copy of the round 7-8) is refused when observed.
TEST_F(ActorCriticGuards, IppoCatchesANanRewardInItsCopyWhenObserved) {
  TempDir dir;
  const auto config = dir.write("ippo.toml", config_text("ippo", "nan_reward", 7, 2));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen);
  EXPECT_EQ(seen->fault.where, "observe");
  EXPECT_EQ(seen->fault.quantity, "reward");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.episode, 7);
  EXPECT_EQ(seen->fault.episode_step, 2);  // poison_step counts steps from 1, as episode_step does
  expect_fault_handled(config, run, *seen);
}

TEST(ActorCriticInferenceCost, CountsTheActorsOnly) {
  LearnerContext context;
  context.seed = 4;
  // Per agent 4 -> 8 -> 6 -> 3: 2*(4*8 + 8*6 + 6*3) + (8 + 6 + 3) + (8 + 6) = 227 FLOPs and
  // (4*8 + 8) + (8*6 + 6) + (6*3 + 3) = 115 parameters.
  const auto iac = algorithms::make_iac_learner(small_spec(), algorithms::IacConfig::from_params(small_params(algorithms::iac_schema())), context);
  EXPECT_EQ(iac->inference_cost().flops_per_step, 2 * 227);
  EXPECT_EQ(iac->inference_cost().parameters, 2 * 115);
  EXPECT_EQ(iac->inference_cost().networks, "actor 2 x 4-8-6-3");
  const auto maddpg = algorithms::make_maddpg_learner(
      small_spec(), algorithms::MaddpgConfig::from_params(small_params(algorithms::maddpg_schema())), context);
  EXPECT_EQ(maddpg->inference_cost().flops_per_step, 2 * 227);
  EXPECT_EQ(maddpg->inference_cost().parameters, 2 * 115);
  EXPECT_EQ(maddpg->inference_cost().networks, "actor 2 x 4-8-6-3");
}

}  // namespace
}  // namespace marl
