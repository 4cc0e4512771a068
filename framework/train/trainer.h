#pragma once
// The trainer owns the loop reset -> act -> step -> observe -> update, the run folder
// (config.toml, train.csv, eval.csv, summary.json, checkpoints/), periodic greedy evaluation on
// fixed evaluation seeds, checkpoints and --resume.
//
// Determinism: episode e of a run uses the environment seed derive_seed(run.seed, e); the
// exploration stream is one Rng owned here and saved in every checkpoint; evaluation episode i
// uses seed eval_seed + i and its own stream, so evaluating never perturbs training.

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/train/experiment.h"

namespace marl {

struct EpisodeResult {
  std::uint64_t seed = 0;
  int steps = 0;
  std::vector<double> agent_returns;
  double return_mean = 0.0;
  EpisodeMetrics metrics;
  Stats update_means;  // mean of each update statistic over the episode's updates
  int updates = 0;
};

// Plays one episode. With `learning`, transitions go to the learner and due updates run.
EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning);

// Greedy evaluation: episode i uses environment seed first_seed + i.
std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes);

// Mean, standard deviation, min and max of every scalar metric (and "return", "steps") over
// episodes; NaN values (a metric undefined in that episode) are left out of the statistics, and
// "<metric>_defined" gives the fraction of episodes where it was defined.
std::map<std::string, std::map<std::string, double>> summarize(const std::vector<EpisodeResult>& results);

struct TrainOptions {
  std::filesystem::path run_dir;  // empty: <out_dir>/<run name>
  bool resume = false;
  // Stop after this many episodes in this invocation (tests of resume; -1: no limit).
  std::int64_t stop_after_episodes = -1;
};

struct TrainOutcome {
  std::filesystem::path run_dir;
  std::int64_t episodes_done = 0;
  bool finished = false;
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

// Builds the experiment's learner and loads the newest valid checkpoint of a run folder
// (for `marl eval`). Returns the episode count of that checkpoint.
std::int64_t load_latest_checkpoint(const std::filesystem::path& run_dir, Learner& learner);

// Where two resolved configs differ ("stored: 'x = 1', now: 'x = 2'"), ignoring the keys that
// do not change results (progress display, threads) and, if asked, trainer.episodes; nothing
// when they describe the same experiment.
std::optional<std::string> experiment_difference(const config::Table& stored, const config::Table& current,
                                                 bool ignore_episodes);

// The resolved config of a run folder.
Experiment load_run_experiment(const std::filesystem::path& run_dir);

}  // namespace marl
