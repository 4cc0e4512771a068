#pragma once
// The trainer owns the loop reset -> act -> step -> observe -> update, the run folder
// (config.toml, train.csv, eval.csv, summary.json, checkpoints/), periodic greedy evaluation on
// fixed evaluation seeds, checkpoints and --resume.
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

// Plays one episode. With `learning`, transitions go to the learner and due updates run. With
// `trace`, the environment's trace_record_json() after the reset and after every step is
// appended to it (nothing when the scenario writes no trace).
EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning, std::vector<std::string>* trace = nullptr);

// Greedy evaluation: episode i uses environment seed first_seed + i. With `first_episode_trace`,
// episode 0's trace records are collected into it (see run_episode).
std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes,
                                    std::vector<std::string>* first_episode_trace = nullptr);

// Whether `seed` is one of the evaluation seeds [eval_seed, eval_seed + eval_episodes).
bool is_evaluation_seed(std::uint64_t seed, const TrainerSettings& trainer);

// The environment seed of training episode `episode`: derive_seed(run_seed, episode), derived
// again (derive_seed(seed, k), k = 1, 2, ...) while it is an evaluation seed, so that per-episode
// layouts seen in training are never the held-out evaluation layouts. (The re-derivation
// almost never happens: the range holds eval_episodes of 2^64 seeds.)
std::uint64_t training_episode_seed(std::uint64_t run_seed, std::int64_t episode, const TrainerSettings& trainer);

// A per-step series over episodes, slot by slot: index k is the value after step k + 1.
struct SeriesSummary {
  int episodes = 0;  // episodes with a non-empty series
  std::vector<double> mean, std, ci95_low, ci95_high;  // 95% percentile bootstrap CI of the mean
};

// A series stretched to `length` steps: an episode that ended earlier keeps its final value
// (a cumulative count stays where the episode left it); a longer one is cut. Empty stays empty.
std::vector<double> aligned_series(const std::vector<double>& series, std::size_t length);

// Every EpisodeMetrics::series over episodes, each aligned to `length` steps (aligned_series) and
// summarised per slot; NaN values are left out of a slot's statistics.
std::map<std::string, SeriesSummary> summarize_series(const std::vector<EpisodeResult>& results, std::size_t length);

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
