#include "framework/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <regex>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/io.h"
#include "framework/io/tensorboard.h"
#include "framework/nn/threads.h"
#include "framework/train/progress.h"
#include "framework/train/statistics.h"
#include "framework/train/table_file.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

constexpr std::uint64_t kEvalStream = 0xE7A1;

void add_stats(Stats& sums, const Stats& stats) {
  for (const auto& [key, value] : stats) sums[key] += value;
}

}  // namespace

EpisodeResult run_episode(MultiAgentEnv& env, Learner& learner, ActMode mode, Rng& rng, std::uint64_t seed,
                          bool learning, std::vector<std::string>* trace) {
  const EnvSpec& spec = env.spec();
  EpisodeResult result;
  result.seed = seed;
  result.agent_returns.assign(spec.num_agents, 0.0);
  std::vector<int> actions(spec.num_agents);
  std::vector<float> observations, state;
  std::vector<std::uint8_t> masks;
  Stats update_sums;

  learner.attach(env);
  StepView view = env.reset(seed);
  auto record_trace = [&] {
    if (!trace) return;
    if (std::string record = env.trace_record_json(); !record.empty()) trace->push_back(std::move(record));
  };
  record_trace();
  while (true) {
    learner.act(view, mode, rng, actions);
    // The step overwrites the environment's buffers: keep what the transition needs.
    if (learning) {
      observations.assign(view.observations.begin(), view.observations.end());
      masks.assign(view.action_masks.begin(), view.action_masks.end());
      state.assign(view.state.begin(), view.state.end());
    }
    const StepView next = env.step(actions);
    ++result.steps;
    record_trace();
    for (int agent = 0; agent < spec.num_agents; ++agent) result.agent_returns[agent] += next.rewards[agent];
    if (learning) {
      TransitionView transition{observations, masks, state, actions, next.rewards, next.observations,
                                next.action_masks, next.state, next.terminated, next.truncated};
      learner.observe(transition);
      for (int due = learner.updates_due(); due > 0; --due) {
        add_stats(update_sums, learner.update());
        ++result.updates;
      }
    }
    if (next.terminated || next.truncated) break;
    if (result.steps > spec.horizon)
      throw Error(spec.name + ": episode ran past its horizon of " + std::to_string(spec.horizon) +
                  " steps without truncation (the scenario breaks the environment contract)");
    view = next;
  }
  double total = 0.0;
  for (double r : result.agent_returns) total += r;
  result.return_mean = total / spec.num_agents;
  result.metrics = env.metrics();
  if (result.updates > 0)
    for (const auto& [key, value] : update_sums) result.update_means[key] = value / result.updates;
  return result;
}

std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes,
                                    std::vector<std::string>* first_episode_trace) {
  std::vector<EpisodeResult> results;
  for (int i = 0; i < episodes; ++i) {
    const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(i);
    Rng rng(derive_seed(seed, kEvalStream));
    results.push_back(run_episode(env, learner, ActMode::Greedy, rng, seed, false, i == 0 ? first_episode_trace : nullptr));
  }
  return results;
}

bool is_evaluation_seed(std::uint64_t seed, const TrainerSettings& trainer) {
  // eval_seed and eval_episodes are at most 2^63 - 1 each (validated), so the range never wraps.
  return seed >= trainer.eval_seed && seed - trainer.eval_seed < static_cast<std::uint64_t>(trainer.eval_episodes);
}

std::uint64_t training_episode_seed(std::uint64_t run_seed, std::int64_t episode, const TrainerSettings& trainer) {
  std::uint64_t seed = derive_seed(run_seed, static_cast<std::uint64_t>(episode));
  for (std::uint64_t again = 1; is_evaluation_seed(seed, trainer); ++again) seed = derive_seed(seed, again);
  return seed;
}

std::vector<double> aligned_series(const std::vector<double>& series, std::size_t length) {
  if (series.empty()) return {};
  std::vector<double> aligned(length, series.back());
  std::copy_n(series.begin(), std::min(series.size(), length), aligned.begin());
  return aligned;
}

std::map<std::string, SeriesSummary> summarize_series(const std::vector<EpisodeResult>& results, std::size_t length) {
  std::map<std::string, std::vector<std::vector<double>>> aligned;  // name -> episode -> slot
  for (const auto& result : results)
    for (const auto& [name, series] : result.metrics.series) {
      auto& episodes = aligned[name];
      if (!series.empty()) episodes.push_back(aligned_series(series, length));
    }
  std::map<std::string, SeriesSummary> summary;
  for (const auto& [name, episodes] : aligned) {
    SeriesSummary& out = summary[name];
    out.episodes = static_cast<int>(episodes.size());
    for (std::size_t slot = 0; slot < (episodes.empty() ? 0 : length); ++slot) {
      std::vector<double> values;
      for (const auto& episode : episodes)
        if (!std::isnan(episode[slot])) values.push_back(episode[slot]);
      double mean = NAN, deviation = NAN, low = NAN, high = NAN;
      if (!values.empty()) {
        const auto [smallest, largest] = std::minmax_element(values.begin(), values.end());
        double sum = 0.0, squares = 0.0;
        for (double v : values) sum += v;
        mean = sum / values.size();
        for (double v : values) squares += (v - mean) * (v - mean);
        deviation = values.size() > 1 ? std::sqrt(squares / (values.size() - 1)) : 0.0;
        if (*smallest == *largest) {
          low = high = *smallest;  // every resample has this mean
        } else {
          const ConfidenceInterval ci = bootstrap_mean_ci(values, 0.95, 2000);
          low = ci.low;
          high = ci.high;
        }
      }
      out.mean.push_back(mean);
      out.std.push_back(deviation);
      out.ci95_low.push_back(low);
      out.ci95_high.push_back(high);
    }
  }
  return summary;
}

std::map<std::string, std::map<std::string, double>> summarize(const std::vector<EpisodeResult>& results) {
  std::map<std::string, std::vector<double>> columns;
  for (const auto& result : results) {
    columns["return"].push_back(result.return_mean);
    columns["steps"].push_back(result.steps);
    for (const auto& [key, value] : result.metrics.scalars) columns[key].push_back(value);
  }
  std::map<std::string, std::map<std::string, double>> summary;
  for (const auto& [key, values] : columns) {
    std::vector<double> defined;
    for (double v : values)
      if (!std::isnan(v)) defined.push_back(v);
    auto& entry = summary[key];
    entry["count"] = static_cast<double>(defined.size());
    entry["defined"] = values.empty() ? 0.0 : static_cast<double>(defined.size()) / values.size();
    if (defined.empty()) {
      entry["mean"] = entry["std"] = entry["min"] = entry["max"] = entry["ci95_low"] = entry["ci95_high"] = NAN;
      continue;
    }
    double sum = 0.0;
    for (double v : defined) sum += v;
    const double mean = sum / defined.size();
    double squares = 0.0;
    for (double v : defined) squares += (v - mean) * (v - mean);
    entry["mean"] = mean;
    entry["std"] = defined.size() > 1 ? std::sqrt(squares / (defined.size() - 1)) : 0.0;
    entry["min"] = *std::min_element(defined.begin(), defined.end());
    entry["max"] = *std::max_element(defined.begin(), defined.end());
    const ConfidenceInterval ci = bootstrap_mean_ci(defined, 0.95, 2000);
    entry["ci95_low"] = ci.low;
    entry["ci95_high"] = ci.high;
  }
  return summary;
}

namespace {

std::map<std::string, double> result_numbers(const EpisodeResult& result) {
  std::map<std::string, double> numbers;
  numbers["steps"] = result.steps;
  numbers["return"] = result.return_mean;
  for (std::size_t agent = 0; agent < result.agent_returns.size(); ++agent)
    numbers[fmt::format("return_agent_{}", agent)] = result.agent_returns[agent];
  for (const auto& [key, value] : result.metrics.scalars) numbers[key] = value;
  return numbers;
}

fs::path checkpoint_path(const fs::path& run_dir, std::int64_t episodes) {
  return run_dir / "checkpoints" / fmt::format("episode_{:09}.ckpt", episodes);
}

// Checkpoints of a run folder, newest first.
std::vector<std::pair<std::int64_t, fs::path>> list_checkpoints(const fs::path& run_dir) {
  std::vector<std::pair<std::int64_t, fs::path>> found;
  const fs::path folder = run_dir / "checkpoints";
  if (!fs::is_directory(folder)) return found;
  static const std::regex pattern("episode_([0-9]{9})\\.ckpt");
  for (const auto& entry : fs::directory_iterator(folder)) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, match, pattern)) found.emplace_back(std::stoll(match[1]), entry.path());
  }
  std::sort(found.begin(), found.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
  return found;
}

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

TrainerCheckpoint read_checkpoint(const fs::path& path, Learner& learner) {
  std::uint32_t version = 0;
  const std::vector<std::uint8_t> payload = read_archive_file(path, &version);
  BinaryReader in(payload, path.string());
  in.expect_tag("trainer");
  TrainerCheckpoint checkpoint;
  checkpoint.episodes_done = in.read<std::int64_t>();
  checkpoint.total_steps = in.read<std::int64_t>();
  checkpoint.explore_rng = read_rng_state(in);
  checkpoint.train_rows = in.read<std::uint64_t>();
  checkpoint.eval_rows = in.read<std::uint64_t>();
  checkpoint.wall_s = in.read<double>();
  checkpoint.last_eval = in.read_string();
  checkpoint.last_eval_summary = in.read_string();
  if (!nlohmann::json::accept(checkpoint.last_eval_summary)) in.fail("the latest evaluation summary is not JSON");
  if (version >= 3) {
    checkpoint.inference_latency = in.read_string();
    const auto latency = nlohmann::json::parse(checkpoint.inference_latency, nullptr, /*allow_exceptions=*/false);
    const bool complete = latency.is_object() && latency.contains("latency_us_median") &&
                          latency.contains("latency_us_p90") && latency.contains("acts_timed") && latency.contains("threads");
    if (!latency.is_null() && !complete) in.fail("the inference latency is neither null nor a complete timing record");
  }
  // A correct checksum does not make the counts right (a file renamed or copied over another):
  // resuming from them would repeat or skip episodes.
  if (checkpoint.episodes_done < 0 || path.filename() != checkpoint_path("", checkpoint.episodes_done).filename())
    in.fail("it holds " + std::to_string(checkpoint.episodes_done) + " episodes, but its name is " +
            path.filename().string());
  if (checkpoint.total_steps < checkpoint.episodes_done || !std::isfinite(checkpoint.wall_s) || checkpoint.wall_s < 0)
    in.fail("inconsistent progress (" + std::to_string(checkpoint.total_steps) + " steps in " +
            std::to_string(checkpoint.episodes_done) + " episodes, " + std::to_string(checkpoint.wall_s) + " s)");
  in.expect_tag("learner");
  learner.load(in);
  in.expect_end();
  return checkpoint;
}

void check_same_experiment(const config::Table& stored, const config::Table& current, const fs::path& stored_path) {
  if (auto difference = experiment_difference(stored, current, /*ignore_episodes=*/true))
    throw Error("--resume: the config differs from the run's " + stored_path.string() + " (" + *difference +
                "); only trainer.episodes, trainer.threads and the progress display may change on resume");
}

// What a run killed before its config.toml was in place leaves: an empty checkpoints/ folder
// and a partly written temporary config file. Such a folder starts over, with or without
// --resume (a missing or empty folder is not one: --resume still refuses a wrong path).
bool holds_only_an_interrupted_start(const fs::path& run_dir) {
  if (!fs::is_directory(run_dir) || fs::is_empty(run_dir)) return false;
  for (const auto& entry : fs::directory_iterator(run_dir)) {
    const std::string name = entry.path().filename().string();
    if (name == "checkpoints" && entry.is_directory() && fs::is_empty(entry.path())) continue;
    if (name.rfind("config.toml.tmp.", 0) == 0 && entry.is_regular_file()) continue;
    return false;
  }
  return true;
}

void remove_interrupted_start(const fs::path& run_dir) {
  for (const auto& entry : fs::directory_iterator(run_dir))
    if (entry.path().filename().string().rfind("config.toml.tmp.", 0) == 0) fs::remove(entry.path());
}

// Forwards every call to the learner it wraps and records the wall time of each act() in
// microseconds: the batch-1 inference latency of Table VIII. The clock reads enclose act()
// alone. (A virtual added to Learner must be forwarded here too.)
class ActTimer final : public Learner {
 public:
  explicit ActTimer(std::unique_ptr<Learner> inner) : inner_(std::move(inner)) {}
  void act(const StepView& view, ActMode mode, Rng& rng, std::span<int> actions) override {
    const auto start = std::chrono::steady_clock::now();
    inner_->act(view, mode, rng, actions);
    latencies_us_.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count());
  }
  void attach(const MultiAgentEnv& env) override { inner_->attach(env); }
  void observe(const TransitionView& transition) override { inner_->observe(transition); }
  int updates_due() override { return inner_->updates_due(); }
  Stats update() override { return inner_->update(); }
  Stats end_episode() override { return inner_->end_episode(); }
  Stats diagnostics() const override { return inner_->diagnostics(); }
  void save(BinaryWriter& out) const override { inner_->save(out); }
  void load(BinaryReader& in) override { inner_->load(in); }
  InferenceCost inference_cost() const override { return inner_->inference_cost(); }

  std::unique_ptr<Learner> release() { return std::move(inner_); }
  const std::vector<double>& latencies_us() const { return latencies_us_; }

 private:
  std::unique_ptr<Learner> inner_;
  std::vector<double> latencies_us_;
};

// The q-quantile of `values` (linear interpolation between the order statistics); NaN if empty.
double quantile(std::vector<double> values, double q) {
  if (values.empty()) return NAN;
  std::sort(values.begin(), values.end());
  const double position = q * static_cast<double>(values.size() - 1);
  const auto below = static_cast<std::size_t>(std::floor(position));
  const std::size_t above = std::min(below + 1, values.size() - 1);
  return values[below] + (position - static_cast<double>(below)) * (values[above] - values[below]);
}

nlohmann::json finite_or_null(double value) { return std::isfinite(value) ? nlohmann::json(value) : nlohmann::json(nullptr); }

}  // namespace

struct Trainer::State {
  Experiment experiment;
  TrainOptions options;
  fs::path run_dir;
  std::unique_ptr<MultiAgentEnv> train_env, eval_env;
  std::unique_ptr<Learner> learner;
  TableFile train_table{{"episode", "steps", "total_steps", "return"}};
  TableFile eval_table{{"train_episode", "eval_episode", "seed", "steps", "return"}};
  TrainerCheckpoint progress;
  Rng explore_rng;
  nlohmann::json eval_history = nlohmann::json::array();
  nlohmann::json last_eval_summary;
  // Per-step series of every evaluation episode, aligned to the horizon (eval_series.csv), and
  // the latest evaluation's per-slot summary of them (summary.json "final_eval_series").
  TableFile eval_series_table;
  nlohmann::json last_eval_series = nlohmann::json::object();
  std::unique_ptr<TensorBoardWriter> tensorboard;
  // summary.json "inference": the acting networks' cost and, once the final evaluation of this
  // invocation ran, its act() latencies (null otherwise).
  nlohmann::json inference_latency;

  // Runs `evaluation` (the final one) with every act() timed.
  template <typename Evaluation>
  void measure_inference(Evaluation&& evaluation) {
    auto timer_owner = std::make_unique<ActTimer>(std::move(learner));
    ActTimer& timer = *timer_owner;
    learner = std::move(timer_owner);
    try {
      evaluation();
    } catch (...) {
      learner = timer.release();
      throw;
    }
    inference_latency = nlohmann::json::object();
    inference_latency["latency_us_median"] = finite_or_null(quantile(timer.latencies_us(), 0.5));
    inference_latency["latency_us_p90"] = finite_or_null(quantile(timer.latencies_us(), 0.9));
    inference_latency["acts_timed"] = timer.latencies_us().size();
    inference_latency["threads"] = nn::torch_threads();
    learner = timer.release();  // destroys the timer
  }

  nlohmann::json inference_block() const {
    const InferenceCost cost = learner->inference_cost();
    nlohmann::json block;
    block["flops_per_step"] = cost.flops_per_step;
    block["parameters"] = cost.parameters;
    block["networks"] = cost.networks;
    const bool measured = inference_latency.is_object();
    for (const char* key : {"latency_us_median", "latency_us_p90", "acts_timed"})
      block[key] = measured ? inference_latency.at(key) : nlohmann::json(nullptr);
    block["threads"] = measured ? inference_latency.at("threads") : nlohmann::json(nn::torch_threads());
    return block;
  }

  // A numerical guard fired. In training (`evaluation` false): in training episode `episode`
  // (1-based), which began after `steps_before` steps. In an evaluation: in the greedy episodes
  // run after progress.episodes_done training episodes (the fault's episode fields are then
  // those of the evaluation episode, or unset). Completes the fault, writes <run>/failure.json
  // (atomically) and returns the error to throw. Nothing else is written, so the newest
  // checkpoint stays the last one from before the fault.
  NumericalError numerical_failure(const NumericalError& error, bool evaluation, std::int64_t episode = -1,
                                   std::int64_t steps_before = 0) {
    NumericalFault fault = error.fault();
    if (evaluation) {
      fault.during = "during the evaluation after training episode " + std::to_string(progress.episodes_done);
    } else {
      fault.episode = episode;
      if (fault.total_step > steps_before && fault.episode_step < 0) fault.episode_step = fault.total_step - steps_before;
    }
    const auto checkpoints = list_checkpoints(run_dir);
    const std::string kept = checkpoints.empty() ? "" : checkpoints.front().second.string();
    const auto optional = [](std::int64_t value) { return value >= 0 ? nlohmann::json(value) : nlohmann::json(nullptr); };
    nlohmann::json record;
    record["message"] = describe_numerical_fault(fault);
    record["phase"] = evaluation ? "evaluation" : "training";
    record["quantity"] = fault.quantity;
    record["where"] = fault.where;
    record["agent"] = optional(fault.agent);
    record["total_step"] = optional(fault.total_step);
    record["update"] = optional(fault.update);
    record["episode"] = optional(fault.episode);
    record["episode_step"] = optional(fault.episode_step);
    // An evaluation's faults belong to the episodes after this many training episodes.
    record["train_episodes_done"] = progress.episodes_done;
    record["values"] = nlohmann::json::object();
    // JSON has no NaN or infinity: such values are written as the strings "nan", "inf", "-inf".
    for (const auto& [name, value] : fault.values)
      record["values"][name] = std::isfinite(value) ? nlohmann::json(value)
                               : std::isnan(value)  ? nlohmann::json("nan")
                                                    : nlohmann::json(value > 0 ? "inf" : "-inf");
    record["last_checkpoint"] = kept.empty() ? nlohmann::json(nullptr) : nlohmann::json(kept);
    const fs::path failure_path = run_dir / "failure.json";
    write_file_atomically(failure_path, record.dump(2) + "\n");
    std::string outcome = "; training stopped, ";
    if (kept.empty()) outcome.append("no checkpoint was written before the fault");
    else outcome.append("newest checkpoint kept: ").append(kept);
    outcome.append(" (what was seen: ").append(failure_path.string()).append(")");
    return NumericalError(fault, outcome);
  }

  std::size_t series_length() const { return static_cast<std::size_t>(eval_env->spec().horizon); }

  static TableFile make_series_table(std::size_t length) {
    std::vector<std::string> columns = {"train_episode", "eval_episode", "seed", "series"};
    for (std::size_t slot = 1; slot <= length; ++slot) columns.push_back(fmt::format("slot_{}", slot));
    return TableFile(columns);
  }

  // eval_series.csv as it was at the checkpoint: the rows of evaluations up to episodes_done.
  void restore_series_table() {
    eval_series_table = make_series_table(series_length());
    const fs::path path = run_dir / "eval_series.csv";
    if (!fs::exists(path)) return;
    const TableFile stored = TableFile::read_all(path);
    for (const auto& row : stored.rows()) {
      if (std::stoll(row.at("train_episode")) > progress.episodes_done) continue;
      std::map<std::string, double> numbers;
      for (const auto& [column, value] : row)
        if (column != "series" && !value.empty()) numbers[column] = std::stod(value);
      eval_series_table.add_row(numbers, {{"series", row.at("series")}});
    }
  }

  static nlohmann::json number_or_null(double value) {
    return std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value);
  }

  static nlohmann::json series_json(const std::map<std::string, SeriesSummary>& summary) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [name, series] : summary) {
      nlohmann::json& entry = out[name];
      entry["episodes"] = series.episodes;
      entry["slot"] = nlohmann::json::array();
      for (std::size_t slot = 1; slot <= series.mean.size(); ++slot) entry["slot"].push_back(slot);
      const std::pair<const char*, const std::vector<double>*> columns[] = {
          {"mean", &series.mean}, {"std", &series.std}, {"ci95_low", &series.ci95_low}, {"ci95_high", &series.ci95_high}};
      for (const auto& [key, values] : columns) {
        entry[key] = nlohmann::json::array();
        for (double v : *values) entry[key].push_back(number_or_null(v));
      }
    }
    return out;
  }

  // <run>/eval_trace.json: the scenario's trace records (MultiAgentEnv::trace_record_json) of one
  // evaluation episode: the reset, then one record per step.
  void write_trace(const EpisodeResult& episode, const std::vector<std::string>& records) const {
    nlohmann::ordered_json trace;
    trace["scenario"] = experiment.scenario->name;
    trace["run"] = experiment.run_name;
    trace["train_episode"] = progress.episodes_done;
    trace["eval_episode"] = 0;
    trace["seed"] = episode.seed;
    trace["steps"] = episode.steps;
    trace["records"] = nlohmann::ordered_json::array();
    for (std::size_t i = 0; i < records.size(); ++i) {
      try {
        trace["records"].push_back(nlohmann::ordered_json::parse(records[i]));
      } catch (const nlohmann::json::parse_error& error) {
        throw Error(fmt::format("{}: trace record {} (trace_record_json) is not JSON: {}", experiment.scenario->name, i,
                                error.what()));
      }
    }
    write_file_atomically(run_dir / "eval_trace.json", trace.dump(1) + "\n");
  }

  // summary.json "evaluation": how the final evaluation was made.
  nlohmann::json evaluation_block() const {
    const TrainerSettings& t = experiment.trainer;
    const bool held_out = eval_env->spec().seed_dependent;
    nlohmann::json block;
    block["protocol"] = held_out ? "held_out_seeds" : "fixed";
    const std::string& declared = eval_env->spec().evaluation_protocol;
    block["description"] =
        !declared.empty() ? declared
        : held_out ? "greedy episodes on evaluation seeds that no training episode uses: generalisation to unseen episodes"
                   : "the episodes do not depend on the seed: greedy episodes on the training environment; confidence "
                     "across training conditions comes from the training seeds";
    block["mode"] = "greedy";
    block["episodes"] = t.eval_episodes;
    block["first_seed"] = t.eval_seed;
    nlohmann::json seeds = nlohmann::json::array();
    for (std::int64_t i = 0; i < t.eval_episodes; ++i) seeds.push_back(t.eval_seed + static_cast<std::uint64_t>(i));
    block["seeds"] = seeds;
    block["episodes_depend_on_seed"] = held_out;
    block["seeds_disjoint_from_training"] = true;  // by construction: training_episode_seed()
    block["training_seeds"] =
        "training episode e uses derive_seed(run.seed, e), derived again while it falls in [first_seed, first_seed + "
        "episodes)";
    block["every"] = t.eval_every;
    block["at_start"] = t.eval_at_start;
    block["train_episode"] =
        eval_history.empty() ? nlohmann::json(nullptr) : eval_history.back().at("train_episode");
    block["confidence"] = "95% percentile bootstrap of the mean over the evaluation episodes (2000 resamples)";
    block["series_alignment"] =
        "slot k holds the value after step k; an episode that ended earlier keeps its final value up to the horizon";
    block["horizon"] = eval_env->spec().horizon;
    return block;
  }

  void save_checkpoint() {
    if (tensorboard) tensorboard->flush();
    train_table.write(run_dir / "train.csv");
    eval_table.write(run_dir / "eval.csv");
    if (eval_series_table.size() > 0) eval_series_table.write(run_dir / "eval_series.csv");
    write_file_atomically(run_dir / "eval_history.json", eval_history.dump(1) + "\n");
    BinaryWriter out;
    out.write_tag("trainer");
    out.write<std::int64_t>(progress.episodes_done);
    out.write<std::int64_t>(progress.total_steps);
    write_rng_state(out, explore_rng.state());
    out.write<std::uint64_t>(train_table.size());
    out.write<std::uint64_t>(eval_table.size());
    out.write(progress.wall_s);
    out.write_string(progress.last_eval);
    out.write_string(last_eval_summary.dump());
    out.write_string(inference_latency.dump());  // null until the final evaluation
    out.write_tag("learner");
    learner->save(out);
    write_archive_file(checkpoint_path(run_dir, progress.episodes_done), out.bytes());
    // Keep the newest few.
    const auto checkpoints = list_checkpoints(run_dir);
    for (std::size_t i = static_cast<std::size_t>(experiment.trainer.keep_checkpoints); i < checkpoints.size(); ++i)
      fs::remove(checkpoints[i].second);
  }

  // `final`: the evaluation at the end of training, which also writes the first episode's trace.
  void run_evaluation(bool final) {
    std::vector<std::string> trace;
    std::vector<EpisodeResult> results;
    try {
      results = evaluate(*eval_env, *learner, experiment.trainer.eval_seed,
                         static_cast<int>(experiment.trainer.eval_episodes), final ? &trace : nullptr);
    } catch (const NumericalError& error) {
      throw numerical_failure(error, /*evaluation=*/true);
    }
    for (std::size_t i = 0; i < results.size(); ++i) {
      auto numbers = result_numbers(results[i]);
      numbers["train_episode"] = static_cast<double>(progress.episodes_done);
      numbers["eval_episode"] = static_cast<double>(i);
      numbers["seed"] = static_cast<double>(results[i].seed);
      eval_table.add_row(numbers);
      for (const auto& [name, series] : results[i].metrics.series) {
        const std::vector<double> aligned = aligned_series(series, series_length());
        if (aligned.empty()) continue;
        std::map<std::string, double> row = {{"train_episode", numbers["train_episode"]},
                                             {"eval_episode", numbers["eval_episode"]}, {"seed", numbers["seed"]}};
        for (std::size_t slot = 0; slot < aligned.size(); ++slot) row[fmt::format("slot_{}", slot + 1)] = aligned[slot];
        eval_series_table.add_row(row, {{"series", name}});
      }
    }
    const auto summary = summarize(results);
    nlohmann::json entry;
    entry["train_episode"] = progress.episodes_done;
    for (const auto& [metric, stats] : summary) {
      const double mean = stats.at("mean");
      entry[metric] = std::isnan(mean) ? nlohmann::json(nullptr) : nlohmann::json(mean);
    }
    last_eval_series = series_json(summarize_series(results, series_length()));
    if (!last_eval_series.empty()) entry["series"] = last_eval_series;
    eval_history.push_back(entry);
    if (final && !trace.empty()) write_trace(results.front(), trace);
    if (tensorboard) {
      std::map<std::string, double> scalars;
      for (const auto& [metric, stats] : summary) scalars["eval/" + metric] = stats.at("mean");
      tensorboard->write_scalars(progress.episodes_done, scalars);
    }
    last_eval_summary = nlohmann::json::object();
    for (const auto& [metric, stats] : summary)
      for (const auto& [name, value] : stats)
        last_eval_summary[metric][name] = std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value);
    progress.last_eval = fmt::format("eval return {:.3f}", summary.at("return").at("mean"));
  }

  void write_summary(bool finished) {
    nlohmann::json summary;
    summary["run"] = experiment.run_name;
    summary["scenario"] = experiment.scenario->name;
    summary["algorithm"] = experiment.algorithm->name;
    summary["seed"] = experiment.seed;
    summary["finished"] = finished;
    summary["episodes"] = progress.episodes_done;
    summary["total_steps"] = progress.total_steps;
    summary["wall_s"] = progress.wall_s;
    summary["final_eval"] = last_eval_summary;
    summary["final_eval_series"] = last_eval_series;
    summary["evaluation"] = evaluation_block();
    summary["inference"] = inference_block();
    // Training returns over the last tenth of the episodes (at least one).
    const auto& rows = train_table.rows();
    const std::size_t tail = std::max<std::size_t>(1, rows.size() / 10);
    double sum = 0.0;
    std::size_t count = 0;
    for (std::size_t i = rows.size() > tail ? rows.size() - tail : 0; i < rows.size(); ++i)
      if (auto found = rows[i].find("return"); found != rows[i].end()) {
        sum += std::stod(found->second);
        ++count;
      }
    summary["train_return_last_tenth"] = count ? nlohmann::json(sum / count) : nlohmann::json(nullptr);
    write_file_atomically(run_dir / "summary.json", summary.dump(2) + "\n");
  }
};

Trainer::Trainer(Experiment experiment, TrainOptions options) : state_(std::make_unique<State>()) {
  State& s = *state_;
  s.experiment = std::move(experiment);
  s.options = std::move(options);
  s.run_dir = s.options.run_dir.empty() ? fs::path(s.experiment.out_root) / s.experiment.run_name : s.options.run_dir;
  const Experiment& e = s.experiment;
  nn::set_torch_threads(e.trainer.threads);

  s.train_env = e.scenario->make(e.scenario_params, e.seed);
  s.eval_env = e.scenario->make(e.scenario_params, e.seed);
  LearnerContext context;
  context.seed = derive_seed(e.seed, 0x1EA4);
  context.total_episodes = e.trainer.episodes;
  context.threads = e.trainer.threads;
  s.learner = make_learner(*e.algorithm, s.train_env->spec(), e.algo_params, context);
  s.explore_rng.seed(derive_seed(e.seed, 0xE8B1));
  s.eval_series_table = State::make_series_table(s.series_length());

  const fs::path config_path = s.run_dir / "config.toml";
  const bool interrupted_start = !fs::exists(config_path) && holds_only_an_interrupted_start(s.run_dir);
  if (interrupted_start) remove_interrupted_start(s.run_dir);
  if (s.options.resume && !interrupted_start) {
    if (!fs::exists(config_path))
      throw Error("--resume: " + s.run_dir.string() + " is not a run folder (no config.toml)");
    check_same_experiment(config::load_config_file(config_path.string()), e.resolved, config_path);
    remove_abandoned_temporaries(s.run_dir, /*recursive=*/true);  // what the killed invocation was writing
    const auto checkpoints = list_checkpoints(s.run_dir);
    bool loaded = false;
    for (const auto& [episodes, path] : checkpoints) {
      try {
        s.progress = read_checkpoint(path, *s.learner);
        loaded = true;
        break;
      } catch (const Error& error) {
        std::fprintf(stderr, "warning: skipping unreadable checkpoint: %s\n", error.what());
        // The learner may be half-loaded: rebuild it before trying an older checkpoint.
        s.learner = make_learner(*e.algorithm, s.train_env->spec(), e.algo_params, context);
      }
    }
    if (loaded) {
      s.explore_rng.set_state(s.progress.explore_rng);
      s.last_eval_summary = nlohmann::json::parse(s.progress.last_eval_summary);
      s.inference_latency = nlohmann::json::parse(s.progress.inference_latency);
      s.train_table = TableFile::read(s.run_dir / "train.csv", s.progress.train_rows);
      s.eval_table = TableFile::read(s.run_dir / "eval.csv", s.progress.eval_rows);
      if (fs::exists(s.run_dir / "eval_history.json")) {
        s.eval_history = nlohmann::json::parse(read_text_file(s.run_dir / "eval_history.json"));
        while (!s.eval_history.empty() && s.eval_history.back()["train_episode"].get<std::int64_t>() > s.progress.episodes_done)
          s.eval_history.erase(s.eval_history.size() - 1);
      }
      s.restore_series_table();
      if (!s.eval_history.empty())
        s.last_eval_series = s.eval_history.back().value("series", nlohmann::json::object());
    }
    // With no checkpoint yet, the run starts over in the same folder.
  } else if (!s.options.resume) {
    if (fs::exists(s.run_dir) && !fs::is_empty(s.run_dir) && !interrupted_start)
      throw Error(s.run_dir.string() + " already holds a run: continue it with --resume, or choose another " +
                  "folder with --out DIR or --set run.name=NAME");
  }
  fs::create_directories(s.run_dir / "checkpoints");
  write_file_atomically(config_path, config::format_toml_document(e.resolved));
  if (e.trainer.tensorboard) {
    s.tensorboard = std::make_unique<TensorBoardWriter>(s.run_dir / "tensorboard");
    // What an interrupted invocation logged after the checkpoint is replayed: hide its copy.
    if (s.progress.episodes_done > 0) s.tensorboard->write_session_start(s.progress.episodes_done + 1);
  }
}

Trainer::~Trainer() = default;

TrainOutcome Trainer::run() {
  State& s = *state_;
  const Experiment& e = s.experiment;
  const TrainerSettings& settings = e.trainer;
  ProgressDisplay display(e.run_name, settings.episodes, s.progress.episodes_done, settings.progress,
                          settings.progress_interval_s);
  auto segment_start = std::chrono::steady_clock::now();
  const double wall_before = s.progress.wall_s;
  auto wall_now = [&] {
    return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - segment_start).count();
  };

  // The untrained policy's evaluation (train_episode 0): the "before training" of a comparison.
  if (settings.eval_at_start && s.progress.episodes_done == 0 && s.eval_history.empty()) s.run_evaluation(false);
  std::int64_t ran = 0;
  while (s.progress.episodes_done < settings.episodes) {
    if (s.options.stop_after_episodes >= 0 && ran >= s.options.stop_after_episodes) break;
    const std::int64_t episode = s.progress.episodes_done;
    const std::uint64_t seed = training_episode_seed(e.seed, episode, settings);
    EpisodeResult result;
    Stats end_stats;
    try {
      result = run_episode(*s.train_env, *s.learner, ActMode::Explore, s.explore_rng, seed, true);
      end_stats = s.learner->end_episode();
    } catch (const NumericalError& error) {
      throw s.numerical_failure(error, /*evaluation=*/false, episode + 1, s.progress.total_steps);
    }
    s.progress.episodes_done = episode + 1;
    s.progress.total_steps += result.steps;
    ++ran;

    auto numbers = result_numbers(result);
    numbers["episode"] = static_cast<double>(s.progress.episodes_done);
    numbers["total_steps"] = static_cast<double>(s.progress.total_steps);
    numbers["updates"] = result.updates;
    for (const auto& [key, value] : result.update_means) numbers[key] = value;
    for (const auto& [key, value] : end_stats) numbers[key] = value;
    for (const auto& [key, value] : s.learner->diagnostics()) numbers[key] = value;
    s.progress.wall_s = wall_now();
    numbers["wall_s"] = s.progress.wall_s;
    s.train_table.add_row(numbers);
    if (s.tensorboard) {
      std::map<std::string, double> scalars;
      for (const auto& [key, value] : numbers)
        if (key != "episode" && key != "wall_s") scalars["train/" + key] = value;
      s.tensorboard->write_scalars(s.progress.episodes_done, scalars);
    }

    const bool last = s.progress.episodes_done == settings.episodes;
    if (last || (settings.eval_every > 0 && s.progress.episodes_done % settings.eval_every == 0)) {
      // The final evaluation also times every greedy act (summary.json "inference").
      if (last) s.measure_inference([&] { s.run_evaluation(true); });
      else s.run_evaluation(false);
    }
    if (last || (settings.checkpoint_every > 0 && s.progress.episodes_done % settings.checkpoint_every == 0)) {
      s.progress.wall_s = wall_now();
      s.save_checkpoint();
    }
    display.update(s.progress.episodes_done,
                   fmt::format("return {:.3f}{}", result.return_mean,
                               s.progress.last_eval.empty() ? "" : " | " + s.progress.last_eval));
  }
  const bool finished = s.progress.episodes_done >= settings.episodes;
  if (!finished) {
    // Stopped early on request: make sure what ran is on disk and resumable.
    s.progress.wall_s = wall_now();
    s.save_checkpoint();
  }
  s.write_summary(finished);
  if (finished) display.finish(s.progress.last_eval);
  return {s.run_dir, s.progress.episodes_done, finished};
}

std::optional<std::string> experiment_difference(const config::Table& stored, const config::Table& current,
                                                 bool ignore_episodes) {
  auto strip = [&](config::Table table) {
    if (auto trainer = table.find("trainer"); trainer != table.end() && trainer->second.is_table()) {
      for (const char* key : {"progress", "progress_interval_s", "threads"}) trainer->second.as_table().erase(key);
      if (ignore_episodes) trainer->second.as_table().erase("episodes");
    }
    return table;
  };
  const std::string a = config::format_toml_document(strip(stored));
  const std::string b = config::format_toml_document(strip(current));
  if (a == b) return std::nullopt;
  // Name the first line that differs.
  std::istringstream sa(a), sb(b);
  std::string la, lb;
  while (true) {
    const bool ga = static_cast<bool>(std::getline(sa, la));
    const bool gb = static_cast<bool>(std::getline(sb, lb));
    if (!ga) la.clear();
    if (!gb) lb.clear();
    if (la != lb || ga != gb) return "stored: '" + la + "', now: '" + lb + "'";
    if (!ga && !gb) break;
  }
  return "the documents differ";
}

std::int64_t load_latest_checkpoint(const fs::path& run_dir, Learner& learner) {
  const auto checkpoints = list_checkpoints(run_dir);
  if (checkpoints.empty()) throw Error(run_dir.string() + ": no checkpoint in " + (run_dir / "checkpoints").string());
  return read_checkpoint(checkpoints.front().second, learner).episodes_done;
}

Experiment load_run_experiment(const fs::path& run_dir) {
  const fs::path config_path = run_dir / "config.toml";
  if (!fs::exists(config_path)) throw Error(run_dir.string() + " is not a run folder (no config.toml)");
  return load_experiment(config_path.string(), {});
}

}  // namespace marl
