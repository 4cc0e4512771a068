#pragma once
// What a run keeps of its greedy evaluations: eval.csv (one row per episode), eval_series.csv
// (each per-step series, aligned to the horizon), eval_history.json (each evaluation's means and
// series summary), the latest evaluation's summary for summary.json, and the protocol block
// that says how the evaluations were made.

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "framework/train/episode.h"
#include "framework/train/table_file.h"

namespace marl {

class EvaluationLog {
 public:
  // `horizon`: the length every per-step series is aligned to.
  explicit EvaluationLog(std::size_t horizon);

  // Records the episodes of one evaluation made after `train_episodes` training episodes;
  // returns their summary (summarize()).
  std::map<std::string, std::map<std::string, double>> record(const std::vector<EpisodeResult>& results,
                                                                std::int64_t train_episodes);

  // Back to what the run folder held at a checkpoint after `train_episodes` episodes with
  // `eval_rows` rows of eval.csv; `last_summary` is the checkpoint's latest summary (JSON).
  void restore(const std::filesystem::path& run_dir, std::int64_t train_episodes, std::uint64_t eval_rows,
               nlohmann::json last_summary);
  // Writes eval.csv, eval_series.csv (once it has rows) and eval_history.json.
  void write(const std::filesystem::path& run_dir) const;

  std::size_t rows() const { return eval_table_.size(); }
  bool any() const { return !history_.empty(); }
  // summary.json "final_eval" and "final_eval_series": the latest evaluation's.
  const nlohmann::json& last_summary() const { return last_summary_; }
  const nlohmann::json& last_series() const { return last_series_; }

  // summary.json "evaluation": how the evaluations were made (the scenario's own words when it
  // gives them: EnvSpec::evaluation_protocol).
  nlohmann::json protocol(const EnvSpec& spec, const TrainerSettings& trainer) const;

  // `file` (the trainer's <run>/eval_trace.json, marl eval --trace): the scenario's trace records
  // (MultiAgentEnv::trace_record_json) of one evaluation episode: the reset, then one record per step.
  static void write_trace(const std::filesystem::path& file, const std::string& scenario, const std::string& run,
                          std::int64_t train_episodes, const EpisodeResult& episode,
                          const std::vector<std::string>& records);

 private:
  static TableFile make_series_table(std::size_t length);

  std::size_t horizon_;
  TableFile eval_table_{{"train_episode", "eval_episode", "seed", "steps", "return"}};
  TableFile eval_series_table_;
  nlohmann::json history_ = nlohmann::json::array();
  nlohmann::json last_summary_;
  nlohmann::json last_series_ = nlohmann::json::object();
};

}  // namespace marl
