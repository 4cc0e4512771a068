#pragma once
// Sweeps: a grid of runs from one TOML file.
//
//   [sweep]
//   name = "cpu"                                   # default: the file's stem
//   out_dir = "runs/sweeps"                        # the sweep folder is <out_dir>/<name>
//   configs = ["../uavbs/proposed_cpu.toml", "../uavbs/madqn_cpu.toml"]   # relative to this file
//   set = ["trainer.eval_episodes=5"]              # overrides for every run
//
//   [grid]                                         # every combination of these values
//   "scenario.channel.sinr_threshold_db" = [-4.4, 4.2, 10.0]
//   "run.seed" = [1, 2, 3]
//
// Every run is validated before any starts. Each run is an ordinary run folder under
// <sweep>/runs/, trained by a child `marl train` process: finished runs are skipped, started
// ones resumed, so a killed sweep loses no finished run and continues where it stopped. A
// finished run whose config no longer matches (its preset was edited) is moved to
// <run>.stale and trained again.

#include <filesystem>
#include <string>
#include <vector>

namespace marl {

struct SweepRun {
  std::string name;                    // folder name under <sweep>/runs/
  std::string config;                  // base config file
  std::vector<std::string> overrides;  // --set assignments (sweep.set, then the grid point)
  std::filesystem::path run_dir;
};

struct Sweep {
  std::string name;
  std::filesystem::path folder;
  std::vector<std::string> axes;  // grid keys, in file order of appearance (sorted)
  std::vector<SweepRun> runs;
};

// Parses and expands a sweep file; validates every run's config (errors name the run).
Sweep load_sweep(const std::string& path);

enum class RunStatus { Pending, Started, Finished };
RunStatus run_status(const std::filesystem::path& run_dir);

struct SweepOptions {
  int jobs = 1;
  std::string marl_binary = "/proc/self/exe";
  // Part of the runs this process executes: runs i with i % shard_count == shard_index (MPI
  // ranks); the others are left to other processes.
  int shard_index = 0;
  int shard_count = 1;
};

struct SweepOutcome {
  int skipped = 0, completed = 0, failed = 0;
  int retrained = 0;  // finished runs whose config no longer matched the sweep (kept as <run>.stale)
  std::vector<std::string> failures;  // "run: exit code" lines
};

// Runs the sweep's pending and started runs (in this process's shard) with up to `jobs`
// concurrent child processes; each child's output goes to <sweep>/logs/<run>.log.
SweepOutcome run_sweep(const Sweep& sweep, const SweepOptions& options);

// One CSV row per finished run (run name, grid values, final greedy evaluation means) written
// atomically to <sweep>/results.csv. Returns the number of rows.
int collect_sweep_results(const Sweep& sweep);

}  // namespace marl
