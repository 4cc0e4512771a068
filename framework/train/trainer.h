#pragma once
// The trainer owns the loop reset -> act -> step -> observe -> update, the run folder
// (config.toml, train.csv, eval.csv, summary.json, checkpoints/), periodic greedy evaluation on
// fixed evaluation seeds, checkpoints and --resume.
//
// One writer per run folder: the trainer holds <run>/.lock (FolderLock) from construction on, so
// a second trainer of the same folder, in this process or another, is refused at once. A stop
// request (SIGINT, SIGTERM: stop_signal.h) ends run() after the episode (or round) in progress,
// with a checkpoint, as --stop-after does.
//
// Determinism: episode e of a run uses the environment seed training_episode_seed(run.seed, e)
// (derive_seed(run.seed, e), never one of the evaluation seeds); the exploration stream is one
// Rng owned here and saved in every checkpoint; evaluation episode i uses seed eval_seed + i and
// its own stream, so evaluating never perturbs training.
//
// Evaluation protocol (summary.json "evaluation"): a scenario whose episodes depend on the seed
// (EnvSpec::seed_dependent) is evaluated on held-out seeds, disjoint from every training
// episode's seed by construction; one that does not (a layout fixed per run) is evaluated on the
// run's own environment, and confidence across conditions comes from the training seeds (marl
// compare, marl report, scripts/plot.py). The scenario may describe its protocol in its own
// words (EnvSpec::evaluation_protocol).

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/train/episode.h"
#include "framework/train/evaluation_summary.h"
#include "framework/train/experiment.h"
#include "framework/train/run_folder.h"

namespace marl {

// What the learner of a run is told (its seed stream derives from the run seed): the trainer's,
// and `marl eval` / `marl export`'s when they rebuild a run's learner from its checkpoint.
LearnerContext run_learner_context(const Experiment& experiment, int threads);

struct TrainOptions {
  std::filesystem::path run_dir;  // empty: <out_dir>/<run name>
  bool resume = false;
  // Stop after this many episodes in this invocation (tests of resume; -1: no limit).
  std::int64_t stop_after_episodes = -1;
  // No progress display (the runs of a population report together).
  bool quiet = false;
  // Compute threads of this run's own work instead of trainer.threads (a population's runs use
  // one each: the runs themselves are the parallelism). Not part of the experiment.
  std::optional<int> compute_threads;
};

struct TrainOutcome {
  std::filesystem::path run_dir;
  std::int64_t episodes_done = 0;
  bool finished = false;
  // SIGINT or SIGTERM stopped it between episodes (framework/core/stop_signal.h), checkpointed
  // and resumable; 0 otherwise.
  int stop_signal = 0;
};

class Trainer {
 public:
  Trainer(Experiment experiment, TrainOptions options);
  ~Trainer();
  TrainOutcome run();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace marl
