#pragma once
// A population: `marl train CONFIG --seeds 1-8` trains the experiment once per seed, all in this
// process. Run k is an ordinary Trainer run of the experiment with run.seed = seeds[k], in the
// folder <root>/seed_<seed>, where root is --out or <run.out_dir>/<run.name>: the folder a
// separate `marl train CONFIG --set run.seed=S --out <root>/seed_S` would write, with the same
// files (config.toml, train.csv, eval.csv, summary.json, checkpoints/), so each resumes with
// --resume and compares with `marl compare` and `marl report` as any run does.
//
// The runs train concurrently, one thread each; each run's own computation gets
// max(1, cores / K) threads, at most its trainer.threads. They share nothing but the process:
// each has its own environments, learner, replay and random streams, so each run folder holds,
// number for number, what the separate run of its seed writes (Population.*, with the torch and
// the native backend). Memory grows with K: every run keeps its own replay.
//
// Why not one batched network over the K x M agents of all runs: built and measured (8 seeds of
// proposed_cpu with the native backend, 100 episodes, 2 cores), computing the runs' forward and
// backward passes as one batched network took 18.5 s, the independent runs 9.1 s. The batched
// passes make every run wait for the slowest at each update, and 32 members' weights and
// activations (about 10 MB) overflow a core's cache between the phases; the native kernels
// already removed the per-operation overhead that batching would have amortised.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "framework/train/trainer.h"

namespace marl {

// "1-8", "3", "1,4,9", "1-3,7": ascending or not, each seed once (marl::Error naming the text
// and what is allowed otherwise).
std::vector<std::uint64_t> parse_seed_list(const std::string& text);

struct PopulationOptions {
  std::filesystem::path root;  // empty: <run.out_dir>/<run.name>
  bool resume = false;
  std::int64_t stop_after_episodes = -1;
  int cores = 0;  // cores the runs share; 0: every core this process may use
};

struct PopulationRun {
  std::uint64_t seed = 0;
  std::filesystem::path run_dir;
  TrainOutcome outcome;
  std::string error;  // non-empty: the run failed with this message (the others carried on)
};

// Validates every run's experiment first (nothing starts if one is invalid), then trains them.
// A failing run does not stop the others; its error is reported in its PopulationRun.
std::vector<PopulationRun> train_population(const std::string& config, const std::vector<std::string>& overrides,
                                            const std::vector<std::uint64_t>& seeds, const PopulationOptions& options);

}  // namespace marl
