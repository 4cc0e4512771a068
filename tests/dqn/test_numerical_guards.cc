// Numerical guards of the value-based learners (dqn, vdn, qmix) and dqn's inference cost: a non-finite loss,
// Q-value or transition stops training with an error naming the step, the episode and the
// agent, writes failure.json, and leaves the newest checkpoint from before the fault, from which
// --resume continues (and meets the same fault again: training is deterministic).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <fmt/format.h>

#include <array>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "algorithms/dqn/dqn_learner.h"
#include "framework/config/loader.h"
#include "framework/core/io.h"
#include "framework/train/table_file.h"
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

// Two DQN agents on the poisoned scenario, 5 steps per episode, a checkpoint every 2 episodes.
// The replay holds the last 32 transitions and each update samples 32, so a poisoned
// transition is sampled within a few updates.
std::string dqn_config(const std::string& poison, int episode, int step, const std::string& algo_extra = "",
                       const std::string& scenario_extra = "") {
  return "[run]\nseed = 5\n"
         "[trainer]\nepisodes = 12\neval_every = 4\neval_episodes = 2\ncheckpoint_every = 2\nkeep_checkpoints = 10\n"
         "progress = \"none\"\nthreads = 1\ntensorboard = false\n"
         "[scenario]\nname = \"poisoned\"\nagents = 2\nsteps = 5\npoison = \"" +
         poison + "\"\npoison_episode = " + std::to_string(episode) + "\npoison_step = " + std::to_string(step) +
         "\npoison_agent = 1\n" + scenario_extra +
         "[algo]\nname = \"dqn\"\nnetwork.hidden = [16]\nbatch_size = 32\nreplay.capacity = 32\nreplay.warmup = 8\n"
         "learning_rate = 1e-3\n" +
         algo_extra;
}

class DqnGuards : public ::testing::Test {
 protected:
  void SetUp() override { testing::register_poisoned_scenario(); }
};

TEST_F(DqnGuards, AnOverflowingLossStopsTrainingAndKeepsTheLastGoodCheckpoint) {
  TempDir dir;
  const auto config = dir.write("dqn.toml", dqn_config("huge_reward", 7, 3));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38 in episode 7";
  const NumericalFault& fault = seen->fault;
  // The reward is finite; its squared TD error (9e76) is not, in float.
  EXPECT_EQ(fault.where, "update");
  EXPECT_EQ(fault.quantity, "loss");
  EXPECT_EQ(fault.agent, 1);
  EXPECT_THAT(fault.episode, AnyOf(7, 8));
  EXPECT_GE(fault.total_step, 6 * 5 + 3);
  EXPECT_EQ(fault.episode_step, fault.total_step - (fault.episode - 1) * 5);
  EXPECT_GT(fault.update, 0);
  EXPECT_FALSE(std::isfinite(fault.values.at("loss")));
  EXPECT_FALSE(std::isfinite(fault.values.at("agent_loss")));
  EXPECT_THAT(seen->message, HasSubstr("non-finite loss for agent 1 at update " + std::to_string(fault.update)));
  EXPECT_THAT(seen->message, HasSubstr("step " + std::to_string(fault.total_step) + ", episode " +
                                       std::to_string(fault.episode)));
  EXPECT_THAT(seen->message, HasSubstr("failure.json"));

  // No checkpoint after the fault: the newest is the last one of the episodes before it.
  const auto checkpoints = checkpoint_episodes(run);
  ASSERT_FALSE(checkpoints.empty());
  EXPECT_EQ(checkpoints.back(), (fault.episode - 1) / 2 * 2);
  EXPECT_THAT(seen->message, HasSubstr(fmt::format("episode_{:09}.ckpt", checkpoints.back())));
  EXPECT_FALSE(fs::exists(run / "summary.json"));

  const auto record = nlohmann::json::parse(read_text_file(run / "failure.json"));
  EXPECT_EQ(record["phase"], "training");
  EXPECT_EQ(record["quantity"], "loss");
  EXPECT_EQ(record["where"], "update");
  EXPECT_EQ(record["agent"], 1);
  EXPECT_EQ(record["total_step"], fault.total_step);
  EXPECT_EQ(record["update"], fault.update);
  EXPECT_EQ(record["episode"], fault.episode);
  EXPECT_EQ(record["values"]["loss"], "inf");
  EXPECT_TRUE(record["values"]["grad_norm"].is_number() || record["values"]["grad_norm"].is_string());
  EXPECT_THAT(record["last_checkpoint"].get<std::string>(), HasSubstr(fmt::format("episode_{:09}.ckpt", checkpoints.back())));

  // --resume continues from that checkpoint and, deterministically, meets the same fault.
  const auto again = train_until_fault(config, run, /*resume=*/true);
  ASSERT_TRUE(again) << "the resumed run finished";
  EXPECT_EQ(again->fault.total_step, fault.total_step);
  EXPECT_EQ(again->fault.update, fault.update);
  EXPECT_EQ(again->fault.episode, fault.episode);
  EXPECT_EQ(again->fault.agent, fault.agent);
  EXPECT_EQ(checkpoint_episodes(run), checkpoints);
  // The kept checkpoint is usable: a greedy evaluation from it gives finite returns.
  const Experiment experiment = load_run_experiment(run);
  auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  LearnerContext context;
  context.seed = 1;
  auto learner = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, context);
  EXPECT_EQ(load_latest_checkpoint(run, *learner), checkpoints.back());
  for (const auto& result : evaluate(*env, *learner, 1000, 2)) EXPECT_TRUE(std::isfinite(result.return_mean));
}

// Value decomposition trains one team value: agent 1's reward of 3e38 enters the team reward
// (the mean), whose squared TD error overflows. The loss is the team's, so the fault names no
// agent; the run stops before the optimiser steps, keeps its last checkpoint, and --resume meets
// the same fault.
TEST_F(DqnGuards, VdnAndQmixStopAtTheOverflowingTeamLoss) {
  for (const std::string algorithm : {"vdn", "qmix"}) {
    SCOPED_TRACE(algorithm);
    TempDir dir;
    std::string text = dqn_config("huge_reward", 7, 3, "team_reward = \"mean\"\n");
    text.replace(text.find("name = \"dqn\""), std::string("name = \"dqn\"").size(), "name = \"" + algorithm + "\"");
    const auto config = dir.write(algorithm + ".toml", text);
    const fs::path run = dir.path() / "run";
    const auto seen = train_until_fault(config, run);
    ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38 in episode 7";
    EXPECT_EQ(seen->fault.where, "update");
    EXPECT_EQ(seen->fault.quantity, "loss");
    EXPECT_EQ(seen->fault.agent, -1);
    EXPECT_THAT(seen->fault.episode, AnyOf(7, 8));
    EXPECT_FALSE(std::isfinite(seen->fault.values.at("loss")));
    EXPECT_THAT(seen->message, HasSubstr("non-finite loss (not attributable to one agent) at update"));
    const auto checkpoints = checkpoint_episodes(run);
    ASSERT_FALSE(checkpoints.empty());
    EXPECT_EQ(checkpoints.back(), (seen->fault.episode - 1) / 2 * 2);
    const auto again = train_until_fault(config, run, /*resume=*/true);
    ASSERT_TRUE(again);
    EXPECT_EQ(again->fault.total_step, seen->fault.total_step);
    EXPECT_EQ(again->fault.update, seen->fault.update);
  }
}

// The native backend (network.backend = "native", its own loss and gradient code) guards its
// updates the same way: the overflowing loss is named, with its agent, before any step.
TEST_F(DqnGuards, TheNativeBackendNamesTheOverflowingLossToo) {
  TempDir dir;
  const auto config = dir.write("dqn.toml", dqn_config("huge_reward", 7, 3, "network.backend = \"native\"\n"));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although agent 1 got a reward of 3e38 in episode 7";
  EXPECT_EQ(seen->fault.where, "update");
  EXPECT_EQ(seen->fault.quantity, "loss");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_FALSE(std::isfinite(seen->fault.values.at("agent_loss")));
  EXPECT_TRUE(fs::exists(run / "failure.json"));
  EXPECT_FALSE(fs::exists(run / "summary.json"));
}

TEST_F(DqnGuards, ANanRewardIsCaughtWhenObservedAtItsExactStep) {
  TempDir dir;
  const auto config = dir.write("dqn.toml", dqn_config("nan_reward", 7, 3));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen);
  const NumericalFault& fault = seen->fault;
  EXPECT_EQ(fault.where, "observe");
  EXPECT_EQ(fault.quantity, "reward");
  EXPECT_EQ(fault.agent, 1);
  EXPECT_EQ(fault.total_step, 6 * 5 + 3);
  EXPECT_EQ(fault.episode, 7);
  EXPECT_EQ(fault.episode_step, 3);
  EXPECT_EQ(fault.update, -1);
  EXPECT_THAT(seen->message, HasSubstr("non-finite reward for agent 1 in observe (step 33, episode 7, step 3 of the episode)"));
  EXPECT_EQ(checkpoint_episodes(run).back(), 6);
  const auto record = nlohmann::json::parse(read_text_file(run / "failure.json"));
  EXPECT_EQ(record["values"]["reward"], "nan");
  EXPECT_EQ(record["episode_step"], 3);
  // Nothing of the poisoned episode reached the run's files: train.csv ends at the checkpoint.
  EXPECT_EQ(TableFile::read_all(run / "train.csv").size(), 6u);
}

TEST_F(DqnGuards, ANanObservationIsCaughtByTheGreedyAct) {
  TempDir dir;
  // No exploration, so every agent's Q-values are computed and checked at every act.
  const auto config = dir.write(
      "dqn.toml", dqn_config("nan_observation", 3, 0,
                             "epsilon.schedule = \"linear\"\nepsilon.start = 0.0\nepsilon.end = 0.0\n"));
  const auto seen = train_until_fault(config, dir.path() / "run");
  ASSERT_TRUE(seen);
  EXPECT_EQ(seen->fault.where, "act");
  EXPECT_EQ(seen->fault.quantity, "q_value");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.total_step, 2 * 5 + 1);
  EXPECT_EQ(seen->fault.episode, 3);
  EXPECT_EQ(seen->fault.episode_step, 1);
  EXPECT_THAT(seen->message, HasSubstr("non-finite q_value for agent 1 in act (step 11, episode 3, step 1 of the episode)"));
}

TEST_F(DqnGuards, AFaultInAnEvaluationWritesFailureJsonAndKeepsTheCheckpointBeforeIt) {
  TempDir dir;
  // The second episode of every evaluation (seed eval_seed + 1) has a NaN reset observation;
  // the first evaluation runs after training episode 4, before that episode's checkpoint.
  const auto config = dir.write("dqn.toml", dqn_config("nan_observation", 0, 0, "", "poison_seed = 1000001\n"));
  const fs::path run = dir.path() / "run";
  const auto seen = train_until_fault(config, run);
  ASSERT_TRUE(seen) << "training finished although evaluation episode 2 observes NaN";
  EXPECT_EQ(seen->fault.where, "greedy act");
  EXPECT_EQ(seen->fault.quantity, "q_value");
  EXPECT_EQ(seen->fault.agent, 1);
  EXPECT_EQ(seen->fault.total_step, -1);  // a greedy act is not a training step
  EXPECT_EQ(seen->fault.episode_step, 1);
  EXPECT_THAT(seen->message, HasSubstr("non-finite q_value for agent 1 in greedy act (step 1 of the episode) "
                                       "during the evaluation after training episode 4; seen: q[0]=nan"));
  EXPECT_THAT(seen->message, HasSubstr("episode_000000002.ckpt"));
  EXPECT_EQ(checkpoint_episodes(run), (std::vector<std::int64_t>{2}));
  const auto record = nlohmann::json::parse(read_text_file(run / "failure.json"));
  EXPECT_EQ(record["phase"], "evaluation");
  EXPECT_EQ(record["message"], describe_numerical_fault(seen->fault));
  EXPECT_EQ(record["train_episodes_done"], 4);
  EXPECT_TRUE(record["total_step"].is_null());
  EXPECT_EQ(record["agent"], 1);
  EXPECT_FALSE(fs::exists(run / "summary.json"));
}

// `marl train` prints the message and exits non-zero, on a built-in scenario: a matrix game
// whose payoff 3e38 is finite but overflows the squared TD error.
TEST(DqnGuardsCli, MarlTrainExitsNonZeroNamingTheFault) {
  TempDir dir;
  const auto config = dir.write(
      "overflow.toml",
      "[run]\nseed = 1\n[trainer]\nepisodes = 300\neval_every = 100\neval_episodes = 1\ncheckpoint_every = 0\n"
      "progress = \"none\"\nthreads = 1\ntensorboard = false\n"
      "[scenario]\nname = \"matrix_game\"\nsteps = 1\npayoff = [[3e38, 0.0], [0.0, 1.0]]\n"
      "[algo]\nname = \"dqn\"\ngamma = 0.0\nnetwork.hidden = [8]\nbatch_size = 8\nreplay.kind = \"uniform\"\n"
      "replay.capacity = 64\nreplay.warmup = 8\n");
  const fs::path run = dir.path() / "run";
  const std::string command =
      std::string(MARL_BINARY_PATH) + " train " + config.string() + " --out " + run.string() + " 2>&1";
  std::string output;
  FILE* pipe = ::popen(command.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::array<char, 4096> buffer;
  while (std::fgets(buffer.data(), buffer.size(), pipe)) output += buffer.data();
  const int status = ::pclose(pipe);
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), 1) << output;
  EXPECT_THAT(output, HasSubstr("marl: error: non-finite loss for agent "));
  EXPECT_THAT(output, HasSubstr(" at update "));
  EXPECT_THAT(output, HasSubstr("(step "));
  EXPECT_THAT(output, HasSubstr("no checkpoint was written before the fault"));
  EXPECT_TRUE(fs::exists(run / "failure.json")) << output;
}

// FLOPs and parameters of the networks the learner built, against the hand count of the
// convention in framework/nn/mlp_shape.h.
std::unique_ptr<Learner> small_dqn(bool shared) {
  EnvSpec spec;
  spec.name = "small";
  spec.num_agents = 2;
  spec.obs_dim = 4;
  spec.num_actions = 3;
  config::Table table;
  config::apply_overrides(table, {"network.hidden=[8, 6]", std::string("network.share_parameters=") + (shared ? "true" : "false")});
  LearnerContext context;
  context.seed = 3;
  return algorithms::make_dqn_learner(spec, algorithms::DqnConfig::from_params(config::validate_section("algo", algorithms::dqn_schema(), table)),
                                      context);
}

TEST(DqnInferenceCost, CountsTheOnlineQNetworksFromTheirLayerShapes) {
  // Per agent 4 -> 8 -> 6 -> 3: weights 2*(4*8 + 8*6 + 6*3) = 196, biases 8 + 6 + 3 = 17,
  // activations 8 + 6 = 14; two agents. Parameters (4*8 + 8) + (8*6 + 6) + (6*3 + 3) = 115 each.
  const InferenceCost own = small_dqn(false)->inference_cost();
  EXPECT_EQ(own.flops_per_step, 2 * (196 + 17 + 14));
  EXPECT_EQ(own.parameters, 2 * 115);
  EXPECT_EQ(own.networks, "q_network 2 x 4-8-6-3");
  // One shared network with the one-hot agent id: input 4 + 2, run once per agent.
  const InferenceCost shared = small_dqn(true)->inference_cost();
  EXPECT_EQ(shared.flops_per_step, 2 * (2 * (6 * 8 + 8 * 6 + 6 * 3) + 17 + 14));
  EXPECT_EQ(shared.parameters, (6 * 8 + 8) + (8 * 6 + 6) + (6 * 3 + 3));
  EXPECT_EQ(shared.networks, "q_network 1 x 6-8-6-3");
}

}  // namespace
}  // namespace marl
