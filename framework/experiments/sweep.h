#pragma once
// Sweeps: a grid of runs from one TOML file.
//
//   [sweep]
//   name = "cpu"                                   # default: the file's stem
//   out_dir = "runs/sweeps"                        # the sweep folder is <out_dir>/<name>
//                                                  # (`marl sweep --out DIR` makes it DIR)
//   configs = ["../uavbs/proposed_cpu.toml", "../uavbs/madqn_cpu.toml"]   # relative to this file
//   set = ["trainer.eval_episodes=5"]              # overrides for every run
//
//   [grid]                                         # every combination of these values
//   "scenario.channel.sinr_threshold_db" = [-4.4, 4.2, 10.0]
//   "run.seed" = [1, 2, 3]
//
//   [report]                                       # optional: the keys written replace those of
//   columns = ["scenario.channel.sinr_threshold_db"]   # the scenario's declaration
//   [[report.tables]]                                  # (framework/core/report_spec.h)
//   title = "Connection percentage"
//   metrics = ["connection_ratio"]
//   scale = 100.0
//   [[report.scores]]                                  # marl report --aggregate (docs/statistics.md)
//   name = "return"
//   metric = "return"
//
// Every run is validated before any starts. Each run is an ordinary run folder under
// <sweep>/runs/, trained by a child `marl train` process: finished runs are skipped, started
// ones resumed, so a killed sweep loses no finished run and continues where it stopped. A
// finished run whose config no longer matches (its preset was edited) is moved to
// <run>.stale and trained again.
//
// Under `mpirun -np K marl sweep ...` the runs are spread across the ranks (sweep_mpi.h): rank
// 0 plans the sweep as below and hands the runs out one at a time; every rank trains its runs
// through the same SweepRunPool.

#include <sys/types.h>

#include <cstddef>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "framework/core/report_spec.h"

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
  // What `marl report` renders: the file's [report] table, else the declaration of the scenario
  // every run shares (ScenarioInfo::report), else the default report.
  ReportSpec report;
};

// Parses and expands a sweep file; validates every run's config (errors name the run). A
// non-empty `folder` is the sweep folder itself (`marl sweep --out DIR`), in place of
// <[sweep] out_dir>/<name>; the sweep keeps its name.
Sweep load_sweep(const std::string& path, const std::filesystem::path& folder = {});

enum class RunStatus { Pending, Started, Finished };
RunStatus run_status(const std::filesystem::path& run_dir);

struct SweepOptions {
  int jobs = 1;  // runs trained at the same time (by this process; per rank under MPI)
  std::string marl_binary = "/proc/self/exe";
  // Cores the concurrent runs of this process share; each run gets cores / jobs compute
  // threads. 0: every core this process may run on (its CPU affinity).
  int cores = 0;
};

struct SweepOutcome {
  int skipped = 0, completed = 0, failed = 0;
  // SIGINT or SIGTERM stopped the sweep (framework/core/stop_signal.h): the signal, forwarded to
  // every training child, and the runs it stopped resumably (the same command continues them).
  int stop_signal = 0, interrupted = 0;
  int retrained = 0;  // finished runs whose config no longer matched the sweep (kept as <run>.stale)
  std::vector<std::string> failures;  // "run: exit code N: error (see log)" lines
  std::vector<int> completed_per_rank = {0};  // runs trained to the end by each MPI rank (one entry locally)
};

// Runs the sweep's pending and started runs with up to `jobs` concurrent child processes; each
// child's output goes to <sweep>/logs/<run>.log.
SweepOutcome run_sweep(const Sweep& sweep, const SweepOptions& options);

// The building blocks of run_sweep, shared with the MPI sweep.

// One run to train: its index in Sweep::runs, and whether it continues from its checkpoint.
struct SweepTask {
  std::size_t run = 0;
  bool resume = false;
};

// What this invocation does with each run: a finished run whose config still matches is
// skipped; a finished one that is out of date is moved to <run>.stale (so call this once per
// invocation, in one process) and trained again; a started one is resumed; the rest start.
struct SweepPlan {
  std::vector<SweepTask> tasks;  // in the sweep's order
  int skipped = 0, retrained = 0;
};
SweepPlan plan_sweep(const Sweep& sweep);

// How a task ended: the child's exit status (128 + signal when killed), whether the run
// folder now holds a finished run, and on failure the last error line of its log.
struct SweepTaskResult {
  std::size_t run = 0;
  int exit_code = 0;
  bool finished = false;
  bool interrupted = false;  // it exited with 128 + the stop signal forwarded to it: resumable
  std::string error;
};

// Up to `jobs` child `marl train` processes at a time, each writing <sweep>/logs/<run>.log.
// The children die with the process that started them (PR_SET_PDEATHSIG), so a killed sweep
// or MPI rank leaves no orphan still writing a run folder that a rerun would train again.
class SweepRunPool {
 public:
  SweepRunPool(const Sweep& sweep, const SweepOptions& options);
  bool full() const { return static_cast<int>(running_.size()) >= jobs_; }
  bool idle() const { return running_.empty(); }
  int threads_per_run() const { return threads_; }
  void start(const SweepTask& task);
  // The next task to end: waits for one when `block`, else returns nullopt when none has ended.
  // A stop request (SIGINT, SIGTERM) that arrives while waiting is forwarded once to every
  // running child, which checkpoints and exits with 128 + the signal.
  std::optional<SweepTaskResult> wait(bool block);

 private:
  void forward_stop_request();
  int forwarded_ = 0;  // the signal already forwarded to the children, or 0
  const Sweep& sweep_;
  SweepOptions options_;
  int jobs_ = 1, threads_ = 1;
  std::map<pid_t, std::size_t> running_;  // child process -> run index
};

// Records a task's end in `outcome` and prints it ("rank R: " in front when `rank` >= 0).
void note_task_result(SweepOutcome& outcome, const Sweep& sweep, const SweepTaskResult& result, int rank = -1);

// The number of processes the MPI launcher started (OMPI_COMM_WORLD_SIZE from OpenMPI's
// mpirun, PMI_SIZE from MPICH's and Slurm's), 1 outside one; and this process's rank among them.
int mpi_ranks_from_environment();
int mpi_rank_from_environment();
// Whether this marl was built with MPI support (the marl_sweep_mpi component).
bool sweep_mpi_available();

// One CSV row per finished run (run name, grid values, final greedy evaluation means) written
// atomically to <sweep>/results.csv. Returns the number of rows.
int collect_sweep_results(const Sweep& sweep);

}  // namespace marl
