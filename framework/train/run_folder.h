#pragma once
// The run folder: what a run writes (config.toml, plugins.json, train.csv, eval.csv, eval_series.csv,
// eval_history.json, summary.json, failure.json, checkpoints/, tensorboard/) and how it is read
// back: checkpoints with the trainer's progress, the check that a resumed config is the same
// experiment, and what a start killed before its config.toml leaves behind.

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "framework/config/value.h"
#include "framework/core/error.h"
#include "framework/core/learner.h"
#include "framework/core/plugin.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"

namespace marl {

// <run>/checkpoints/episode_<9 digits>.ckpt
std::filesystem::path checkpoint_path(const std::filesystem::path& run_dir, std::int64_t episodes);
// Checkpoints of a run folder, newest first.
std::vector<std::pair<std::int64_t, std::filesystem::path>> list_checkpoints(const std::filesystem::path& run_dir);

// The trainer's progress, saved in each checkpoint before the learner's state.
struct TrainerCheckpoint {
  std::int64_t episodes_done = 0;
  std::int64_t total_steps = 0;
  Rng::State explore_rng;
  std::uint64_t train_rows = 0;
  std::uint64_t eval_rows = 0;
  double wall_s = 0.0;
  std::string last_eval;
  // The latest evaluation's summary (JSON), so that a run resumed from its final checkpoint
  // writes the same summary.json as one that was never stopped.
  std::string last_eval_summary = "null";
  // The final evaluation's act() timings (JSON; null before it), for the same reason.
  std::string inference_latency = "null";
};

// Writes a checkpoint (the progress, then the learner) to checkpoint_path(run_dir,
// progress.episodes_done), atomically, and keeps the newest `keep` checkpoints.
void write_checkpoint(const std::filesystem::path& run_dir, const TrainerCheckpoint& progress, const Learner& learner,
                      std::int64_t keep);
// Reads a checkpoint into `learner`; throws marl::Error naming the file on any inconsistency.
TrainerCheckpoint read_checkpoint(const std::filesystem::path& path, Learner& learner);

// --resume: throws unless `current` is the experiment of the run's stored config.toml (only
// trainer.episodes, threads and the progress display may change).
void check_same_experiment(const config::Table& stored, const config::Table& current,
                           const std::filesystem::path& stored_path);

// What a run killed before its config.toml was in place leaves: an empty checkpoints/ folder
// and a partly written temporary config file. Such a folder starts over, with or without
// --resume (a missing or empty folder is not one: --resume still refuses a wrong path).
bool holds_only_an_interrupted_start(const std::filesystem::path& run_dir);
// Whether the folder is missing, empty, or holds only its FolderLock file (framework/core/folder_lock.h).
bool holds_nothing_but_its_lock(const std::filesystem::path& run_dir);
void remove_interrupted_start(const std::filesystem::path& run_dir);

// <run>/failure.json for a numerical fault (atomically), naming the newest checkpoint kept;
// returns the error to throw, whose message says what was kept and where the record is.
NumericalError write_failure_record(const std::filesystem::path& run_dir, const NumericalFault& fault, bool evaluation,
                                    std::int64_t train_episodes_done);

// Builds the experiment's learner and loads the newest valid checkpoint of a run folder
// (for `marl eval`). Returns the episode count of that checkpoint.
std::int64_t load_latest_checkpoint(const std::filesystem::path& run_dir, Learner& learner);

// The [trainer] keys that change how a run is displayed or how fast it goes, never its results,
// and absolute_metric_factor, which only sizes the re-evaluation after training (it also widens
// the range of seeds training avoids, which a derived 64-bit seed falls in with odds below
// 10^-14 per run): comparing configs (resume, sweeps, `marl compare`'s grouping by method) ignores them, so
// that runs trained before the absolute metric existed stay finished and resumable.
inline constexpr std::array<const char*, 4> kTrainerKeysWithoutEffectOnResults = {
    "progress", "progress_interval_s", "threads", "absolute_metric_factor"};

// Where two resolved configs differ ("stored: 'x = 1', now: 'x = 2'"), ignoring
// kTrainerKeysWithoutEffectOnResults and, if asked, trainer.episodes; nothing when they
// describe the same experiment.
std::optional<std::string> experiment_difference(const config::Table& stored, const config::Table& current,
                                                 bool ignore_episodes);

// The resolved config of a run folder, after loading the plugins it records
// (load_recorded_plugins).
Experiment load_run_experiment(const std::filesystem::path& run_dir);

// <run>/plugins.json: the plugins loaded when the run was trained (`marl --plugin`), in load
// order, each with its absolute path, CRC-32, size, plugin API version and what it registered:
//   {"plugins": [{"path": "/abs/libx.so", "crc32": "<8 hex>", "bytes": 123, "api_version": 5,
//                 "scenarios": ["corridor"], "algorithms": [], "adapters": []}]}
// A run trained without plugins has no such file.
inline constexpr const char* kPluginRecordFile = "plugins.json";
// Writes <run>/plugins.json (atomically) for `plugins`; writes nothing when there are none.
void write_plugin_record(const std::filesystem::path& run_dir, const std::vector<LoadedPlugin>& plugins);
// The plugins <run>/plugins.json records (none without the file); throws marl::Error naming the
// file and the entry when it is malformed.
std::vector<LoadedPlugin> read_plugin_record(const std::filesystem::path& run_dir);
// Makes the plugins a run records loaded, for the commands that rebuild a run (eval, export,
// --resume): a recorded plugin whose contents (CRC-32) are loaded already, from its path or from
// another given with --plugin, is taken as it is; otherwise it is loaded from its recorded path.
// Refused, naming the run folder, the recorded path and what differs: a recorded file that is
// missing (moved or deleted), one whose contents changed, and a component of the run's plugin
// that something else loaded here provides.
void load_recorded_plugins(const std::filesystem::path& run_dir);

}  // namespace marl
