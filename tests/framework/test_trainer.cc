// The trainer: run folder contents, evaluation, resume equivalence.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <csignal>
#include <cstring>
#include <nlohmann/json.hpp>
#include <sstream>
#include <unistd.h>

#include "framework/core/archive.h"
#include "framework/core/io.h"
#include "framework/core/learner.h"
#include "framework/core/registry.h"
#include "framework/core/stop_signal.h"
#include "framework/nn/native_mlp.h"
#include "framework/train/run_folder.h"
#include "framework/train/statistics.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;
using marl::testing::without_wall_clock;

// A noisy repeated climbing game: rewards depend on the environment seed and the actions on the
// exploration stream, so any slip in seeding or resume shows up in the numbers.
std::string noisy_config(int episodes) {
  return "[run]\nseed = 3\n[trainer]\nepisodes = " + std::to_string(episodes) +
         "\neval_every = 50\neval_episodes = 4\ncheckpoint_every = 50\nprogress = \"none\"\n"
         "[scenario]\nname = \"matrix_game\"\nsteps = 5\nnoise_std = 1.0\n[algo]\nname = \"random\"\n";
}

TEST(Trainer, WritesCompleteRunFolder) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(120));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer trainer(load_experiment(config.string(), {}), options);
  const TrainOutcome outcome = trainer.run();
  EXPECT_TRUE(outcome.finished);
  EXPECT_EQ(outcome.episodes_done, 120);
  for (const char* file : {"config.toml", "train.csv", "eval.csv", "summary.json", "eval_history.json"})
    EXPECT_TRUE(fs::exists(options.run_dir / file)) << file;
  EXPECT_EQ(TableFile::read(options.run_dir / "train.csv", 120).size(), 120u);
  // Evaluations after episodes 50, 100 and the last one, 4 episodes each.
  EXPECT_EQ(TableFile::read(options.run_dir / "eval.csv", 12).size(), 12u);
  const auto summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
  EXPECT_EQ(summary["episodes"], 120);
  EXPECT_TRUE(summary["finished"].get<bool>());
  EXPECT_EQ(summary["final_eval"]["steps"]["mean"], 5.0);
  EXPECT_TRUE(fs::exists(options.run_dir / "checkpoints" / "episode_000000120.ckpt"));
  // The resolved config reloads to the same experiment.
  const Experiment reloaded = load_run_experiment(options.run_dir);
  EXPECT_EQ(reloaded.trainer.episodes, 120);
  EXPECT_EQ(reloaded.run_name, "noisy");
}

TEST(Trainer, RefusesToOverwriteARun) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(10));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {}), options).run();
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {}), options); }), HasSubstr("already holds a run"));
}

// One writer per run folder (FolderLock on <run>/.lock), in one process too (a population's
// runs, a library user's two trainers): a second trainer of the folder is refused, naming it and
// the holder, until the first is gone; a folder holding only its lock is still a new run's.
TEST(Trainer, ASecondTrainerOfTheSameFolderIsRefusedUntilTheFirstIsGone) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(10));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  auto first = std::make_unique<Trainer>(load_experiment(config.string(), {}), options);
  EXPECT_TRUE(fs::exists(options.run_dir / ".lock"));
  TrainOptions resume = options;
  resume.resume = true;
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {}), resume); }),
              HasSubstr(options.run_dir.string() + " is in use: training (marl train) by PID " + std::to_string(::getpid())));
  EXPECT_TRUE(first->run().finished);
  first.reset();
  // --resume of a folder that does not exist is refused without creating it.
  TrainOptions missing = resume;
  missing.run_dir = dir.path() / "mistyped";
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {}), missing); }), HasSubstr("does not exist"));
  EXPECT_FALSE(fs::exists(missing.run_dir));
  resume.stop_after_episodes = 0;
  EXPECT_NO_THROW(Trainer(load_experiment(config.string(), {"trainer.episodes=12"}), resume).run());
}

TEST(Trainer, ResumeAfterAKillMatchesAnUninterruptedRun) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(230));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}), straight).run();

  // A run that stops after 130 episodes, whose last checkpoint (130) is then lost, as if it had
  // been killed after episode 130 with the newest complete checkpoint at episode 100.
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 130;
  EXPECT_FALSE(Trainer(load_experiment(config.string(), {}), interrupted).run().finished);
  fs::remove(interrupted.run_dir / "checkpoints" / "episode_000000130.ckpt");
  ASSERT_TRUE(fs::exists(interrupted.run_dir / "checkpoints" / "episode_000000100.ckpt"));

  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  const TrainOutcome outcome = Trainer(load_experiment(config.string(), {}), interrupted).run();
  EXPECT_TRUE(outcome.finished);
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
  EXPECT_EQ(read_text_file(straight.run_dir / "eval.csv"), read_text_file(interrupted.run_dir / "eval.csv"));
  const auto a = nlohmann::json::parse(read_text_file(straight.run_dir / "summary.json"));
  const auto b = nlohmann::json::parse(read_text_file(interrupted.run_dir / "summary.json"));
  EXPECT_EQ(a["final_eval"], b["final_eval"]);
  EXPECT_EQ(a["train_return_last_tenth"], b["train_return_last_tenth"]);
}

// Exact resume for every registered learner (the baselines that plan on a TaskUtilityView
// excepted: the noisy matrix game offers none), made small (test_helpers.h): a run stopped after
// 70 episodes and resumed from the checkpoint before its newest (which is lost, as if killed)
// ends with the training and evaluation records of a run that was never stopped.
TEST(Trainer, EveryLearnerResumesToTheUninterruptedResult) {
  int learners = 0;
  for (const auto& [name, algorithm] : registries().algorithms.entries()) {
    if (name == "cbba" || name == "planner") continue;
    SCOPED_TRACE(name);
    TempDir dir;
    const auto config = dir.write("noisy.toml", noisy_config(100));
    std::vector<std::string> sets = {"trainer.eval_every=30", "trainer.checkpoint_every=30", "algo.name=\"" + name + "\""};
    for (const auto& set : marl::testing::small_learner_overrides(algorithm.params)) sets.push_back("algo." + set);
    TrainOptions straight;
    straight.run_dir = dir.path() / "straight";
    Trainer(load_experiment(config.string(), sets), straight).run();
    TrainOptions interrupted;
    interrupted.run_dir = dir.path() / "interrupted";
    interrupted.stop_after_episodes = 70;
    Trainer(load_experiment(config.string(), sets), interrupted).run();
    // The newest checkpoint is lost, as if killed (a learner that collects several episodes per
    // round stops at the round's end and checkpoints at round ends).
    const auto saved = list_checkpoints(interrupted.run_dir);
    ASSERT_GE(saved.size(), 2u);
    fs::remove(saved.front().second);
    interrupted.resume = true;
    interrupted.stop_after_episodes = -1;
    EXPECT_TRUE(Trainer(load_experiment(config.string(), sets), interrupted).run().finished);
    EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
    EXPECT_EQ(read_text_file(straight.run_dir / "eval.csv"), read_text_file(interrupted.run_dir / "eval.csv"));
    // The absolute metric's best policy, kept as an acting copy or as the whole learner.
    EXPECT_EQ(read_text_file(straight.run_dir / "absolute" / "eval.csv"),
              read_text_file(interrupted.run_dir / "absolute" / "eval.csv"));
    ++learners;
  }
  EXPECT_GE(learners, 6);  // random, dqn, iac, maddpg, vdn, qmix, ...
}

// Checkpoints of the previous format (version 2, without the inference timings) still load:
// the fuzzers' seed checkpoint is one (the climbing game with the random learner, 4 episodes).
TEST(Trainer, ReadsCheckpointsOfTheOlderFormatVersion) {
  TempDir dir;
  const fs::path seed_checkpoint = "tests/fuzz/corpus/fuzz_archive/climbing_random_episode_4.ckpt";
  const std::string bytes = read_text_file(seed_checkpoint);
  ASSERT_GE(bytes.size(), 12u);
  std::uint32_t version = 0;
  std::memcpy(&version, bytes.data() + 8, sizeof version);
  ASSERT_EQ(version, 2u) << "the seed checkpoint was rewritten in another format";
  ASSERT_LT(version, kArchiveFormatVersion);
  ASSERT_GE(version, kOldestReadableArchiveVersion);
  fs::create_directories(dir.path() / "run" / "checkpoints");
  fs::copy_file(seed_checkpoint, dir.path() / "run" / "checkpoints" / "episode_000000004.ckpt");
  const Experiment experiment = load_experiment("configs/matrix_game/climbing.toml", {});
  auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  auto learner = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, LearnerContext{});
  EXPECT_EQ(load_latest_checkpoint(dir.path() / "run", *learner), 4);
  // A version this build does not know is refused with both versions named.
  std::string newer = bytes;
  const std::uint32_t unknown = kArchiveFormatVersion + 1;
  std::memcpy(newer.data() + 8, &unknown, sizeof unknown);
  write_file_atomically(dir.path() / "run" / "checkpoints" / "episode_000000004.ckpt", newer);
  EXPECT_THAT(error_of([&] { load_latest_checkpoint(dir.path() / "run", *learner); }),
              HasSubstr("format version " + std::to_string(unknown) + " is not supported (this build reads versions 2 to " +
                        std::to_string(kArchiveFormatVersion) + ")"));
}

// The random learner of the climbing game, for checkpoints whose learner section is not under test.
std::unique_ptr<Learner> climbing_random_learner() {
  const Experiment experiment = load_experiment("configs/matrix_game/climbing.toml", {});
  auto env = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  return make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, LearnerContext{});
}

// Every field of the trainer's progress comes back from a checkpoint as it was written: each is
// set to a distinct literal here, so a field written but not read (or read into another) shows.
// The resume tests cannot see all of them: they compare train.csv without its wall clock, and
// last_eval only feeds the progress display.
TEST(RunFolder, ACheckpointRestoresEveryProgressFieldItWrote) {
  TempDir dir;
  const fs::path run = dir.path() / "run";
  fs::create_directories(run / "checkpoints");
  Rng explore(99);
  explore.uniform();
  explore.normal();  // leaves a spare normal deviate in the state
  TrainerCheckpoint written;
  written.episodes_done = 12;
  written.total_steps = 61;
  written.explore_rng = explore.state();
  written.train_rows = 13;
  written.eval_rows = 8;
  written.wall_s = 41.25;
  written.last_eval = "eval return 7.000";
  written.last_eval_summary = R"({"return":{"mean":7.0}})";
  written.inference_latency = R"({"acts_timed":12,"latency_us_median":3.5,"latency_us_p90":4.0,"threads":1})";
  const auto learner = climbing_random_learner();
  write_checkpoint(run, written, *learner, 3);
  const fs::path path = run / "checkpoints" / "episode_000000012.ckpt";
  ASSERT_TRUE(fs::exists(path));
  const TrainerCheckpoint read = read_checkpoint(path, *climbing_random_learner());
  EXPECT_EQ(read.episodes_done, 12);
  EXPECT_EQ(read.total_steps, 61);
  EXPECT_TRUE(read.explore_rng == explore.state());
  EXPECT_TRUE(read.explore_rng.has_spare_normal);
  EXPECT_EQ(read.train_rows, 13u);
  EXPECT_EQ(read.eval_rows, 8u);
  EXPECT_EQ(read.wall_s, 41.25);
  EXPECT_EQ(read.last_eval, "eval return 7.000");
  EXPECT_EQ(read.last_eval_summary, R"({"return":{"mean":7.0}})");
  EXPECT_EQ(read.inference_latency, R"({"acts_timed":12,"latency_us_median":3.5,"latency_us_p90":4.0,"threads":1})");
  // The restored generator continues the original's stream (the spare normal first).
  Rng continued(0);
  continued.set_state(read.explore_rng);
  EXPECT_EQ(continued.normal(), explore.normal());
  EXPECT_EQ(continued.uniform(), explore.uniform());
}

// write_checkpoint keeps exactly the newest `keep` checkpoints: after episodes 1 to 5 with keep 2,
// only 5 and 4 are left, newest first.
TEST(RunFolder, WritingACheckpointKeepsExactlyTheNewestFew) {
  TempDir dir;
  const fs::path run = dir.path() / "run";
  fs::create_directories(run / "checkpoints");
  const auto learner = climbing_random_learner();
  for (std::int64_t episode = 1; episode <= 5; ++episode) {
    TrainerCheckpoint progress;
    progress.episodes_done = episode;
    progress.total_steps = episode;
    write_checkpoint(run, progress, *learner, 2);
  }
  const auto kept = list_checkpoints(run);
  ASSERT_EQ(kept.size(), 2u);
  EXPECT_EQ(kept[0].first, 5);
  EXPECT_EQ(kept[1].first, 4);
  EXPECT_EQ(kept[0].second.filename(), "episode_000000005.ckpt");
}

// A stop request (SIGINT or SIGTERM: stop_signal.h) ends the run between episodes with the
// episodes so far checkpointed and written; the outcome names the signal, and --resume, once the
// request is cleared, ends like a run that was never stopped.
TEST(Trainer, AStopRequestCheckpointsTheEpisodesSoFarAndResumesToTheUninterruptedResult) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(60));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}), straight).run();

  TrainOptions stopped;
  stopped.run_dir = dir.path() / "stopped";
  stopped.stop_after_episodes = 7;
  Trainer(load_experiment(config.string(), {}), stopped).run();  // 7 episodes, checkpointed at 7
  stopped.resume = true;
  stopped.stop_after_episodes = -1;
  // Cleared however the block is left, so that no later test inherits the request.
  struct ClearStopRequest {
    ~ClearStopRequest() { request_stop(0); }
  };
  TrainOutcome outcome;
  {
    const ClearStopRequest clear;
    request_stop(SIGTERM);
    outcome = Trainer(load_experiment(config.string(), {}), stopped).run();
  }
  ASSERT_EQ(stop_requested(), 0);
  EXPECT_FALSE(outcome.finished);
  EXPECT_EQ(outcome.stop_signal, SIGTERM);
  EXPECT_EQ(outcome.episodes_done, 7);  // the request is seen before the next episode starts
  EXPECT_EQ(list_checkpoints(stopped.run_dir).front().first, 7);
  const auto summary = nlohmann::json::parse(read_text_file(stopped.run_dir / "summary.json"));
  EXPECT_FALSE(summary["finished"].get<bool>());
  EXPECT_EQ(summary["episodes"], 7);
  EXPECT_EQ(TableFile::read(stopped.run_dir / "train.csv", 7).size(), 7u);
  EXPECT_TRUE(Trainer(load_experiment(config.string(), {}), stopped).run().finished);
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(stopped.run_dir / "train.csv"));
  EXPECT_EQ(read_text_file(straight.run_dir / "eval.csv"), read_text_file(stopped.run_dir / "eval.csv"));
}

TEST(Trainer, ResumeSkipsACorruptedNewestCheckpoint) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(150));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}), straight).run();
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 100;
  Trainer(load_experiment(config.string(), {}), interrupted).run();
  write_file_atomically(interrupted.run_dir / "checkpoints" / "episode_000000100.ckpt", std::string("garbage"));
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  Trainer(load_experiment(config.string(), {}), interrupted).run();
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
}

// A checkpoint whose archive is sound but whose learner section breaks off (here in the replay
// buffer, after the networks, the optimiser and the counters were read) leaves the learner
// half-loaded: the trainer rebuilds it before it falls back. With no older checkpoint the run
// starts over, and ends exactly like a run that was never interrupted.
TEST(Trainer, AHalfLoadedLearnerIsRebuiltBeforeTheRunStartsOver) {
  TempDir dir;
  const std::string config = "configs/tests/penalty_dqn.toml";
  const std::vector<std::string> sets = {"trainer.episodes=60", "trainer.eval_every=20", "trainer.checkpoint_every=30",
                                         "algo.replay.warmup=16", "algo.replay.capacity=100"};
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config, sets), straight).run();
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 30;
  Trainer(load_experiment(config, sets), interrupted).run();
  const fs::path checkpoint = interrupted.run_dir / "checkpoints" / "episode_000000030.ckpt";
  std::vector<std::uint8_t> payload = read_archive_file(checkpoint);
  payload.resize(payload.size() - 8);
  write_archive_file(checkpoint, payload);
  ASSERT_EQ(list_checkpoints(interrupted.run_dir).size(), 1u);
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  ::testing::internal::CaptureStderr();
  Trainer(load_experiment(config, sets), interrupted).run();
  EXPECT_THAT(::testing::internal::GetCapturedStderr(), HasSubstr("skipping unreadable checkpoint"));
  EXPECT_EQ(without_wall_clock(straight.run_dir / "train.csv"), without_wall_clock(interrupted.run_dir / "train.csv"));
  EXPECT_EQ(read_text_file(straight.run_dir / "eval.csv"), read_text_file(interrupted.run_dir / "eval.csv"));
}

// check_transition_finite, which every learner's observe() calls: each quantity of a
// transition is checked, and the fault names the quantity, the agent and the entry.
TEST(ObserveGuard, NamesTheQuantityTheAgentAndTheEntryOfANonFiniteValue) {
  // Two agents, observations of 3 entries, a global state of 4.
  std::vector<float> observations(6, 0.5f), next_observations(6, 0.5f), state(4, 1.0f), next_state(4, 1.0f);
  std::vector<float> rewards{1.0f, 2.0f};
  const std::vector<std::uint8_t> masks(4, 1);
  const std::vector<int> actions{0, 1};
  auto transition = [&] {
    return TransitionView{observations, masks, state, actions, rewards, next_observations, masks, next_state, false, false};
  };
  EXPECT_NO_THROW(check_transition_finite(transition(), 7));
  auto fault_of = [&]() -> NumericalFault {
    try {
      check_transition_finite(transition(), 7);
    } catch (const NumericalError& error) {
      return error.fault();
    }
    ADD_FAILURE() << "no NumericalError";
    return {};
  };
  const float nan = std::nanf(""), inf = INFINITY;
  struct Case {
    std::vector<float>* values;
    std::size_t index;
    float value;
    std::string quantity, name;
    int agent;
  };
  for (const Case& c : std::vector<Case>{{&rewards, 1, nan, "reward", "reward", 1},
                                         {&observations, 5, inf, "observation", "observation[2]", 1},
                                         {&next_observations, 1, nan, "next_observation", "next_observation[1]", 0},
                                         {&state, 3, -inf, "state", "state[3]", -1},
                                         {&next_state, 0, nan, "next_state", "next_state[0]", -1}}) {
    const float kept = (*c.values)[c.index];
    (*c.values)[c.index] = c.value;
    const NumericalFault fault = fault_of();
    (*c.values)[c.index] = kept;
    EXPECT_EQ(fault.quantity, c.quantity);
    EXPECT_EQ(fault.where, "observe");
    EXPECT_EQ(fault.agent, c.agent) << c.name;
    EXPECT_EQ(fault.total_step, 7);
    EXPECT_EQ(fault.values.count(c.name), 1u) << c.name;
  }
}

TEST(Trainer, ResumeRefusesAChangedExperimentButAllowsMoreEpisodes) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(60));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {}), options).run();
  options.resume = true;
  EXPECT_THAT(error_of([&] { Trainer(load_experiment(config.string(), {"scenario.noise_std=2.0"}), options); }),
              HasSubstr("the config differs"));
  const TrainOutcome outcome = Trainer(load_experiment(config.string(), {"trainer.episodes=80"}), options).run();
  EXPECT_EQ(outcome.episodes_done, 80);
  EXPECT_EQ(TableFile::read(options.run_dir / "train.csv", 80).size(), 80u);
}

TEST(Trainer, EvaluationIsReproducibleAndIndependentOfTraining) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(10));
  const Experiment e = load_experiment(config.string(), {});
  auto env = e.scenario->make(e.scenario_params, e.seed);
  auto learner = make_learner(*e.algorithm, env->spec(), e.algo_params, LearnerContext{});
  const auto first = evaluate(*env, *learner, 100, 5);
  Rng rng(1);
  run_episode(*env, *learner, ActMode::Explore, rng, 77, true);
  const auto second = evaluate(*env, *learner, 100, 5);
  ASSERT_EQ(first.size(), 5u);
  for (std::size_t i = 0; i < first.size(); ++i) {
    EXPECT_EQ(first[i].agent_returns, second[i].agent_returns);
    EXPECT_EQ(first[i].seed, 100 + i);
  }
}

// The absolute metric (trainer.absolute_metric_factor): the policy of the evaluation with the
// highest mean return, re-evaluated at the end on 10 x eval_episodes episodes from eval_seed.
// DQN on the penalty game (configs/tests/penalty_dqn.toml), seed 1, evaluated every 10 of 120
// episodes: its evaluations give 10 up to episode 90 and 0 from episode 100 on, so the best
// (the earliest of the ties: the untrained policy's, train_episode 0) is not the final policy.
const std::vector<std::string> kAbsoluteMetricRun = {"run.seed=1", "trainer.episodes=120", "trainer.eval_every=10",
                                                     "trainer.checkpoint_every=30"};

// eval.csv's rows of one evaluation (train_episode column dropped), or absolute/eval.csv's first `count`.
std::vector<std::string> evaluation_rows(const fs::path& file, const std::string& train_episode, std::size_t count) {
  std::vector<std::string> rows;
  std::istringstream in(read_text_file(file));
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line) && rows.size() < count)
    if (line.substr(0, line.find(',')) == train_episode) rows.push_back(line.substr(line.find(',') + 1));
  return rows;
}

TEST(AbsoluteMetric, TheBestEvaluationsPolicyIsReevaluatedOnTenTimesItsEpisodes) {
  TempDir dir;
  const std::string config = "configs/tests/penalty_dqn.toml";
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config, kAbsoluteMetricRun), options).run();
  // The best evaluation by mean return, the earliest on a tie.
  const auto history = nlohmann::json::parse(read_text_file(options.run_dir / "eval_history.json"));
  std::int64_t best = -1;
  double best_return = 0.0;
  for (const auto& evaluation : history)
    if (best < 0 || evaluation["return"].get<double>() > best_return) {
      best = evaluation["train_episode"].get<std::int64_t>();
      best_return = evaluation["return"].get<double>();
    }
  ASSERT_NE(best, 120) << "the fixture's best evaluation is its last: choose another seed";
  const auto summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
  const auto& absolute = summary.at("absolute_metric");
  EXPECT_EQ(absolute.at("train_episode").get<std::int64_t>(), best);
  EXPECT_EQ(absolute.at("selection_return").get<double>(), best_return);
  EXPECT_EQ(absolute.at("episodes").get<int>(), 50);
  EXPECT_EQ(absolute.at("first_seed").get<std::uint64_t>(), 1000000u);
  EXPECT_EQ(absolute.at("metrics").at("return").at("count").get<double>(), 50.0);
  EXPECT_EQ(absolute.at("metrics").at("return").at("mean").get<double>(), best_return);
  EXPECT_NE(summary.at("final_eval").at("return").at("mean").get<double>(), best_return);
  // Its first 5 episodes are that evaluation's, episode for episode (same seeds, same policy).
  const auto reevaluated = evaluation_rows(options.run_dir / "absolute" / "eval.csv", std::to_string(best), 50);
  ASSERT_EQ(reevaluated.size(), 50u);
  const auto original = evaluation_rows(options.run_dir / "eval.csv", std::to_string(best), 5);
  ASSERT_EQ(original.size(), 5u);
  for (std::size_t i = 0; i < 5; ++i) EXPECT_EQ(reevaluated[i], original[i]) << i;
  EXPECT_THAT(reevaluated[49], ::testing::StartsWith("49,1000049,"));
}

TEST(AbsoluteMetric, AResumedRunEndsWithTheSameAbsoluteMetric) {
  TempDir dir;
  const std::string config = "configs/tests/penalty_dqn.toml";
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config, kAbsoluteMetricRun), straight).run();
  // Stopped at 70 and resumed from the checkpoint at 60 (the one at 70 lost, as if killed).
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 70;
  Trainer(load_experiment(config, kAbsoluteMetricRun), interrupted).run();
  ASSERT_TRUE(fs::exists(interrupted.run_dir / "checkpoints" / "best_policy.bin"));
  const auto saved = list_checkpoints(interrupted.run_dir);
  ASSERT_GE(saved.size(), 2u);
  fs::remove(saved.front().second);
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  Trainer(load_experiment(config, kAbsoluteMetricRun), interrupted).run();
  EXPECT_EQ(read_text_file(straight.run_dir / "absolute" / "eval.csv"), read_text_file(interrupted.run_dir / "absolute" / "eval.csv"));
  const auto a = nlohmann::json::parse(read_text_file(straight.run_dir / "summary.json"));
  const auto b = nlohmann::json::parse(read_text_file(interrupted.run_dir / "summary.json"));
  EXPECT_EQ(a.at("absolute_metric"), b.at("absolute_metric"));
}

// A run trained before the absolute metric existed (its config.toml has no
// absolute_metric_factor) still resumes, and gets the absolute metric of its evaluations after
// the resume.
TEST(AbsoluteMetric, ARunFromBeforeTheKeyResumes) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(60));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  options.stop_after_episodes = 50;
  Trainer(load_experiment(config.string(), {}), options).run();
  const fs::path stored = options.run_dir / "config.toml";
  std::string text = read_text_file(stored);
  const auto line = text.find("absolute_metric_factor = 10\n");
  ASSERT_NE(line, std::string::npos) << text;
  text.erase(line, std::string("absolute_metric_factor = 10\n").size());
  write_file_atomically(stored, text);
  fs::remove(options.run_dir / "checkpoints" / "best_policy.bin");
  options.resume = true;
  options.stop_after_episodes = -1;
  EXPECT_TRUE(Trainer(load_experiment(config.string(), {}), options).run().finished);
  const auto summary = nlohmann::json::parse(read_text_file(options.run_dir / "summary.json"));
  EXPECT_EQ(summary.at("absolute_metric").at("train_episode").get<std::int64_t>(), 60);
}

// summary.json names the BLAS kernels the run's products used (OpenBLAS chooses them per CPU
// at load time; OPENBLAS_CORETYPE overrides the choice), since results depend on them, and in a
// build with libxsmm the instruction set of the native backend's kernels (LIBXSMM_TARGET
// overrides libxsmm's choice).
TEST(Trainer, TheSummaryNamesTheBlasKernels) {
  TempDir dir;
  const auto config = dir.write("dqn.toml", "extends = \"" + fs::absolute("configs/tests/penalty_dqn.toml").string() +
                                                "\"\n[trainer]\nepisodes = 20\n");
  const auto ran = marl::testing::run_command("OPENBLAS_CORETYPE=Sandybridge LIBXSMM_TARGET=hsw " +
                                              std::string(MARL_BINARY_PATH) + " train " + config.string() + " --out " +
                                              (dir.path() / "run").string());
  ASSERT_EQ(ran.exit_code, 0) << ran.output;
  const auto summary = nlohmann::json::parse(read_text_file(dir.path() / "run" / "summary.json"));
  EXPECT_EQ(summary.at("blas").at("core").get<std::string>(), "Sandybridge");
  EXPECT_THAT(summary.at("blas").at("library").get<std::string>(), HasSubstr("OpenBLAS"));
  if (nn::libxsmm_built()) EXPECT_EQ(summary.at("blas").at("libxsmm_target").get<std::string>(), "hsw");
  else EXPECT_FALSE(summary.at("blas").contains("libxsmm_target"));
}

TEST(AbsoluteMetric, AFactorOfZeroMeasuresNothing) {
  TempDir dir;
  const auto config = dir.write("noisy.toml", noisy_config(40));
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), {"trainer.absolute_metric_factor=0"}), options).run();
  EXPECT_FALSE(fs::exists(options.run_dir / "absolute"));
  EXPECT_FALSE(fs::exists(options.run_dir / "checkpoints" / "best_policy.bin"));
  EXPECT_FALSE(nlohmann::json::parse(read_text_file(options.run_dir / "summary.json")).contains("absolute_metric"));
  EXPECT_THAT(error_of([&] { load_experiment(config.string(), {"trainer.absolute_metric_factor=1001"}); }),
              HasSubstr("absolute_metric_factor"));
}

TEST(Trainer, SummarizeSkipsUndefinedValues) {
  std::vector<EpisodeResult> results(3);
  results[0].metrics.scalars["steps_to_full"] = 4;
  results[1].metrics.scalars["steps_to_full"] = NAN;
  results[2].metrics.scalars["steps_to_full"] = 6;
  const auto summary = summarize(results);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("mean"), 5.0);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("defined"), 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(summary.at("steps_to_full").at("std"), std::sqrt(2.0));
}

// ---- Evaluation protocol: held-out seeds, per-slot series, the summary's evaluation block ----

// Every reset of every environment a run builds: (instance, seed); instance 0 is the trainer's
// training environment, 1 its evaluation environment.
struct ResetLog {
  int instances = 0;
  std::vector<std::pair<int, std::uint64_t>> resets;
  std::vector<std::uint64_t> seeds_of(int instance) const {
    std::vector<std::uint64_t> seeds;
    for (const auto& [id, seed] : resets)
      if (id == instance) seeds.push_back(seed);
    return seeds;
  }
};

// One agent, two actions; an episode lasts 1 + seed % horizon steps, so episodes of different
// lengths meet in the per-slot statistics. Series "cumulative" is the step count after each
// step; the trace record says the step and the seed.
class SeedRecorderEnv final : public MultiAgentEnv {
 public:
  SeedRecorderEnv(std::shared_ptr<ResetLog> log, int horizon, bool seed_dependent)
      : log_(std::move(log)), id_(log_->instances++) {
    spec_.name = "seed_recorder";
    spec_.horizon = horizon;
    spec_.num_actions = 2;
    spec_.seed_dependent = seed_dependent;
  }
  const EnvSpec& spec() const override { return spec_; }
  StepView reset(std::uint64_t seed) override {
    log_->resets.emplace_back(id_, seed);
    seed_ = seed;
    length_ = 1 + static_cast<int>(spec_.seed_dependent ? seed % spec_.horizon : 0);
    step_ = 0;
    cumulative_.clear();
    reward_[0] = 0.0f;
    return view(false);
  }
  StepView step(std::span<const int> actions) override {
    check_joint_action(spec_, masks_, actions, step_);
    ++step_;
    cumulative_.push_back(step_);
    reward_[0] = static_cast<float>(actions[0]);
    return view(step_ >= length_);
  }
  EpisodeMetrics metrics() const override {
    EpisodeMetrics metrics;
    metrics.scalars["length"] = length_;
    metrics.series["cumulative"] = cumulative_;
    return metrics;
  }
  std::string trace_record_json() const override {
    return nlohmann::json{{"t", step_}, {"seed", seed_}}.dump();
  }

 private:
  StepView view(bool terminated) const {
    StepView view;
    view.observations = observation_;
    view.action_masks = masks_;
    view.rewards = reward_;
    view.terminated = terminated;
    view.step = step_;
    return view;
  }
  std::shared_ptr<ResetLog> log_;
  int id_;
  EnvSpec spec_;
  std::uint64_t seed_ = 0;
  int length_ = 1, step_ = 0;
  std::vector<double> cumulative_;
  std::vector<float> observation_{0.0f}, reward_{0.0f};
  std::vector<std::uint8_t> masks_{1, 1};
};

// Registries with the seed recorder (logging into `log`) and the random learner.
std::unique_ptr<Registries> recorder_registries(std::shared_ptr<ResetLog> log) {
  auto local = std::make_unique<Registries>();
  ScenarioInfo info;
  info.name = "seed_recorder";
  info.description = "test scenario that records its reset seeds";
  info.params = {config::param_int("horizon", 4, "steps").range(1, 100),
                 config::param_bool("seed_dependent", true, "episodes differ by seed")};
  info.make = [log](const config::Params& params, std::uint64_t) -> std::unique_ptr<MultiAgentEnv> {
    return std::make_unique<SeedRecorderEnv>(log, static_cast<int>(params.get_int("horizon")),
                                             params.get_bool("seed_dependent"));
  };
  local->scenarios.add(info);
  local->algorithms.add(registries().algorithms.get("random"));
  return local;
}

std::string recorder_config(int episodes, const std::string& trainer_extra) {
  return "[run]\nseed = 3\n[trainer]\nepisodes = " + std::to_string(episodes) +
         "\neval_every = 3\neval_episodes = 3\neval_seed = 100\ncheckpoint_every = 3\nprogress = \"none\"\n"
         "tensorboard = false\n" + trainer_extra + "\n[scenario]\nname = \"seed_recorder\"\n[algo]\nname = \"random\"\n";
}

TEST(Evaluation, SeriesAreAlignedPerSlotAndAnEndedEpisodeKeepsItsFinalValue) {
  EXPECT_EQ(aligned_series({1, 2}, 4), (std::vector<double>{1, 2, 2, 2}));
  EXPECT_EQ(aligned_series({1, 2, 3}, 2), (std::vector<double>{1, 2}));
  EXPECT_TRUE(aligned_series({}, 3).empty());

  // Episodes of 3, 2 and 1 steps, one with an undefined value, one without the series.
  std::vector<EpisodeResult> results(4);
  results[0].metrics.series["served"] = {1, 2, 3};
  results[1].metrics.series["served"] = {2, 4};
  results[2].metrics.series["served"] = {0};
  results[3].metrics.series["served"] = {};
  results[0].metrics.series["flat"] = {5};
  results[1].metrics.series["flat"] = {5, NAN};
  const auto summary = summarize_series(results, 4);
  const SeriesSummary& served = summary.at("served");
  EXPECT_EQ(served.episodes, 3);
  // Aligned: [1, 2, 3, 3], [2, 4, 4, 4], [0, 0, 0, 0].
  ASSERT_EQ(served.mean.size(), 4u);
  EXPECT_DOUBLE_EQ(served.mean[0], 1.0);
  EXPECT_DOUBLE_EQ(served.mean[1], 2.0);
  EXPECT_DOUBLE_EQ(served.mean[2], 7.0 / 3.0);
  EXPECT_DOUBLE_EQ(served.mean[3], 7.0 / 3.0);
  EXPECT_DOUBLE_EQ(served.std[0], 1.0);
  EXPECT_DOUBLE_EQ(served.std[1], 2.0);
  EXPECT_DOUBLE_EQ(served.std[2], std::sqrt(39.0 / 9.0));
  const std::vector<std::vector<double>> slots = {{1, 2, 0}, {2, 4, 0}, {3, 4, 0}, {3, 4, 0}};
  for (std::size_t k = 0; k < slots.size(); ++k) {
    const ConfidenceInterval ci = bootstrap_mean_ci(slots[k], 0.95, 2000);
    EXPECT_DOUBLE_EQ(served.ci95_low[k], ci.low) << k;
    EXPECT_DOUBLE_EQ(served.ci95_high[k], ci.high) << k;
    EXPECT_LT(served.ci95_low[k], served.mean[k]) << k;
    EXPECT_GT(served.ci95_high[k], served.mean[k]) << k;
  }
  // Slot 2 of "flat": the second episode's NaN is left out; every value is 5, so is the CI.
  const SeriesSummary& flat = summary.at("flat");
  EXPECT_EQ(flat.episodes, 2);
  EXPECT_DOUBLE_EQ(flat.mean[1], 5.0);
  EXPECT_DOUBLE_EQ(flat.ci95_low[1], 5.0);
  EXPECT_DOUBLE_EQ(flat.ci95_high[1], 5.0);
  EXPECT_DOUBLE_EQ(flat.std[1], 0.0);
}

TEST(Evaluation, TrainingSeedsNeverHitTheEvaluationSeeds) {
  // An episode whose natural seed derive_seed(3, e) is a valid eval_seed (below 2^63).
  std::int64_t colliding = -1;
  for (std::int64_t e = 0; e < 64 && colliding < 0; ++e)
    if (derive_seed(3, static_cast<std::uint64_t>(e)) <= static_cast<std::uint64_t>(INT64_MAX)) colliding = e;
  ASSERT_GE(colliding, 0);
  const std::uint64_t natural = derive_seed(3, static_cast<std::uint64_t>(colliding));
  TrainerSettings settings;
  settings.eval_seed = natural;
  settings.eval_episodes = 2;
  // The evaluations use 2 seeds, the absolute metric's re-evaluation 10 x 2 (the default factor).
  EXPECT_EQ(evaluation_seed_count(settings), 20u);
  EXPECT_TRUE(is_evaluation_seed(natural, settings));
  EXPECT_TRUE(is_evaluation_seed(natural + 19, settings));
  EXPECT_FALSE(is_evaluation_seed(natural + 20, settings));
  EXPECT_FALSE(is_evaluation_seed(natural - 1, settings));
  TrainerSettings without_absolute = settings;
  without_absolute.absolute_metric_factor = 0;
  EXPECT_EQ(evaluation_seed_count(without_absolute), 2u);
  EXPECT_TRUE(is_evaluation_seed(natural + 1, without_absolute));
  EXPECT_FALSE(is_evaluation_seed(natural + 2, without_absolute));
  TrainerSettings saturated = settings;
  saturated.eval_episodes = INT64_MAX / 2;
  EXPECT_EQ(evaluation_seed_count(saturated), static_cast<std::uint64_t>(INT64_MAX));
  const std::uint64_t moved = training_episode_seed(3, colliding, settings);
  EXPECT_NE(moved, natural);
  EXPECT_FALSE(is_evaluation_seed(moved, settings));
  // Other episodes keep their seeds; a range holding half of all seeds is still avoided.
  EXPECT_EQ(training_episode_seed(3, colliding + 1, settings), derive_seed(3, static_cast<std::uint64_t>(colliding + 1)));
  TrainerSettings half;
  half.eval_seed = 0;
  half.eval_episodes = INT64_MAX;
  for (std::int64_t e = 0; e < 200; ++e)
    EXPECT_FALSE(is_evaluation_seed(training_episode_seed(7, e, half), half)) << e;

  // A whole run: the training environment never resets on an evaluation seed, the evaluation
  // environment only on them.
  TempDir dir;
  auto log = std::make_shared<ResetLog>();
  const auto local = recorder_registries(log);
  const auto config = dir.write("recorder.toml", recorder_config(static_cast<int>(colliding) + 3, ""));
  const std::vector<std::string> sets = {"trainer.eval_seed=" + std::to_string(natural), "trainer.eval_episodes=2"};
  TrainOptions options;
  options.run_dir = dir.path() / "run";
  Trainer(load_experiment(config.string(), sets, *local), options).run();
  const auto training = log->seeds_of(0), evaluation = log->seeds_of(1);
  ASSERT_EQ(training.size(), static_cast<std::size_t>(colliding + 3));
  for (std::size_t e = 0; e < training.size(); ++e) {
    EXPECT_FALSE(is_evaluation_seed(training[e], settings)) << e;
    if (static_cast<std::int64_t>(e) != colliding) {
      EXPECT_EQ(training[e], derive_seed(3, e)) << e;
    }
  }
  EXPECT_EQ(training[colliding], moved);
  ASSERT_FALSE(evaluation.empty());
  for (std::uint64_t seed : evaluation) EXPECT_TRUE(is_evaluation_seed(seed, settings));
}

TEST(Evaluation, SummaryCarriesTheProtocolTheSeriesAndTheTrace) {
  TempDir dir;
  auto log = std::make_shared<ResetLog>();
  const auto local = recorder_registries(log);
  const auto config = dir.write("recorder.toml", recorder_config(6, "eval_at_start = true"));
  TrainOptions straight;
  straight.run_dir = dir.path() / "straight";
  Trainer(load_experiment(config.string(), {}, *local), straight).run();
  const auto summary = nlohmann::json::parse(read_text_file(straight.run_dir / "summary.json"));

  const auto& evaluation = summary["evaluation"];
  EXPECT_EQ(evaluation["protocol"], "held_out_seeds");
  // A scenario that does not describe its protocol gets the trainer's words, which name none.
  EXPECT_EQ(evaluation["description"],
            "greedy episodes on evaluation seeds that no training episode uses: generalisation to unseen episodes");
  EXPECT_EQ(evaluation["seeds"], nlohmann::json::array({100, 101, 102}));
  EXPECT_EQ(evaluation["episodes"], 3);
  EXPECT_EQ(evaluation["train_episode"], 6);
  EXPECT_TRUE(evaluation["seeds_disjoint_from_training"].get<bool>());
  EXPECT_TRUE(evaluation["at_start"].get<bool>());
  EXPECT_EQ(evaluation["horizon"], 4);

  // Evaluation seeds 100, 101, 102 last 1, 2 and 3 steps: [1 1 1 1], [1 2 2 2], [1 2 3 3].
  const auto& series = summary["final_eval_series"]["cumulative"];
  EXPECT_EQ(series["episodes"], 3);
  EXPECT_EQ(series["slot"], nlohmann::json::array({1, 2, 3, 4}));
  ASSERT_EQ(series["mean"].size(), 4u);
  EXPECT_DOUBLE_EQ(series["mean"][0].get<double>(), 1.0);
  EXPECT_DOUBLE_EQ(series["mean"][1].get<double>(), 5.0 / 3.0);
  EXPECT_DOUBLE_EQ(series["mean"][2].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(series["mean"][3].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(series["ci95_low"][0].get<double>(), 1.0);
  EXPECT_LE(series["ci95_low"][3].get<double>(), 2.0);
  EXPECT_GE(series["ci95_high"][3].get<double>(), 2.0);
  EXPECT_EQ(summary["final_eval"]["length"]["mean"], 2.0);

  // eval_at_start: evaluations at 0 (untrained), 3 and 6, each with its series.
  const auto history = nlohmann::json::parse(read_text_file(straight.run_dir / "eval_history.json"));
  ASSERT_EQ(history.size(), 3u);
  EXPECT_EQ(history[0]["train_episode"], 0);
  EXPECT_EQ(history[2]["series"], summary["final_eval_series"]);
  const TableFile rows = TableFile::read_all(straight.run_dir / "eval_series.csv");
  ASSERT_EQ(rows.size(), 9u);  // 3 evaluations x 3 episodes
  EXPECT_THAT(rows.columns(), ::testing::ElementsAre("train_episode", "eval_episode", "seed", "series", "slot_1",
                                                     "slot_2", "slot_3", "slot_4"));
  EXPECT_EQ(rows.rows()[8].at("series"), "cumulative");
  EXPECT_EQ(rows.rows()[8].at("seed"), "102");
  EXPECT_EQ(rows.rows()[8].at("slot_4"), "3");
  EXPECT_EQ(rows.rows()[6].at("slot_4"), "1");

  // The first episode of the final evaluation, record by record: the reset, then one step.
  const auto trace = nlohmann::json::parse(read_text_file(straight.run_dir / "eval_trace.json"));
  EXPECT_EQ(trace["scenario"], "seed_recorder");
  EXPECT_EQ(trace["train_episode"], 6);
  EXPECT_EQ(trace["seed"], 100);
  EXPECT_EQ(trace["records"], nlohmann::json::parse(R"([{"t": 0, "seed": 100}, {"t": 1, "seed": 100}])"));

  // A resumed run writes the same evaluation outputs.
  TrainOptions interrupted;
  interrupted.run_dir = dir.path() / "interrupted";
  interrupted.stop_after_episodes = 4;
  Trainer(load_experiment(config.string(), {}, *local), interrupted).run();
  fs::remove(interrupted.run_dir / "checkpoints" / "episode_000000004.ckpt");
  interrupted.resume = true;
  interrupted.stop_after_episodes = -1;
  Trainer(load_experiment(config.string(), {}, *local), interrupted).run();
  EXPECT_EQ(read_text_file(straight.run_dir / "eval_series.csv"), read_text_file(interrupted.run_dir / "eval_series.csv"));
  EXPECT_EQ(read_text_file(straight.run_dir / "eval_trace.json"), read_text_file(interrupted.run_dir / "eval_trace.json"));
  const auto resumed = nlohmann::json::parse(read_text_file(interrupted.run_dir / "summary.json"));
  EXPECT_EQ(resumed["final_eval_series"], summary["final_eval_series"]);
  EXPECT_EQ(resumed["evaluation"], summary["evaluation"]);

  // A scenario whose episodes do not depend on the seed is evaluated on its own environment.
  TrainOptions fixed;
  fixed.run_dir = dir.path() / "fixed";
  Trainer(load_experiment(config.string(), {"scenario.seed_dependent=false"}, *local), fixed).run();
  const auto fixed_summary = nlohmann::json::parse(read_text_file(fixed.run_dir / "summary.json"));
  EXPECT_EQ(fixed_summary["evaluation"]["protocol"], "fixed");
  EXPECT_FALSE(fixed_summary["evaluation"]["episodes_depend_on_seed"].get<bool>());
}

TEST(TableFile, AddsLateColumnsAndRoundTrips) {
  TempDir dir;
  TableFile table({"episode"});
  table.add_row({{"episode", 1}, {"return", 0.1}});
  table.add_row({{"episode", 2}, {"return", 1.0 / 3.0}, {"loss", 2.5}});
  table.add_row({{"episode", 3}, {"return", NAN}});
  EXPECT_EQ(table.to_csv(), "episode,return,loss\n1,0.1,\n2,0.3333333333333333,2.5\n3,,\n");
  table.write(dir.path() / "t.csv");
  const TableFile back = TableFile::read(dir.path() / "t.csv", 2);
  EXPECT_EQ(back.size(), 2u);
  EXPECT_EQ(back.rows()[1].at("return"), "0.3333333333333333");
  EXPECT_THAT(error_of([&] { TableFile::read(dir.path() / "t.csv", 4); }), HasSubstr("has 3 rows, the checkpoint expects 4"));
}

}  // namespace
}  // namespace marl
