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
                          bool learning) {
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

std::vector<EpisodeResult> evaluate(MultiAgentEnv& env, Learner& learner, std::uint64_t first_seed, int episodes) {
  std::vector<EpisodeResult> results;
  for (int i = 0; i < episodes; ++i) {
    const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(i);
    Rng rng(derive_seed(seed, kEvalStream));
    results.push_back(run_episode(env, learner, ActMode::Greedy, rng, seed, false));
  }
  return results;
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
};

TrainerCheckpoint read_checkpoint(const fs::path& path, Learner& learner) {
  const std::vector<std::uint8_t> payload = read_archive_file(path);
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
  std::unique_ptr<TensorBoardWriter> tensorboard;

  void save_checkpoint() {
    if (tensorboard) tensorboard->flush();
    train_table.write(run_dir / "train.csv");
    eval_table.write(run_dir / "eval.csv");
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
    out.write_tag("learner");
    learner->save(out);
    write_archive_file(checkpoint_path(run_dir, progress.episodes_done), out.bytes());
    // Keep the newest few.
    const auto checkpoints = list_checkpoints(run_dir);
    for (std::size_t i = static_cast<std::size_t>(experiment.trainer.keep_checkpoints); i < checkpoints.size(); ++i)
      fs::remove(checkpoints[i].second);
  }

  void run_evaluation() {
    const auto results = evaluate(*eval_env, *learner, experiment.trainer.eval_seed,
                                  static_cast<int>(experiment.trainer.eval_episodes));
    for (std::size_t i = 0; i < results.size(); ++i) {
      auto numbers = result_numbers(results[i]);
      numbers["train_episode"] = static_cast<double>(progress.episodes_done);
      numbers["eval_episode"] = static_cast<double>(i);
      numbers["seed"] = static_cast<double>(results[i].seed);
      eval_table.add_row(numbers);
    }
    const auto summary = summarize(results);
    nlohmann::json entry;
    entry["train_episode"] = progress.episodes_done;
    for (const auto& [metric, stats] : summary) {
      const double mean = stats.at("mean");
      entry[metric] = std::isnan(mean) ? nlohmann::json(nullptr) : nlohmann::json(mean);
    }
    eval_history.push_back(entry);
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
  s.learner = e.algorithm->make(s.train_env->spec(), e.algo_params, context);
  s.explore_rng.seed(derive_seed(e.seed, 0xE8B1));

  const fs::path config_path = s.run_dir / "config.toml";
  if (s.options.resume) {
    if (!fs::exists(config_path))
      throw Error("--resume: " + s.run_dir.string() + " is not a run folder (no config.toml)");
    check_same_experiment(config::load_config_file(config_path.string()), e.resolved, config_path);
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
        s.learner = e.algorithm->make(s.train_env->spec(), e.algo_params, context);
      }
    }
    if (loaded) {
      s.explore_rng.set_state(s.progress.explore_rng);
      s.train_table = TableFile::read(s.run_dir / "train.csv", s.progress.train_rows);
      s.eval_table = TableFile::read(s.run_dir / "eval.csv", s.progress.eval_rows);
      if (fs::exists(s.run_dir / "eval_history.json")) {
        s.eval_history = nlohmann::json::parse(read_text_file(s.run_dir / "eval_history.json"));
        while (!s.eval_history.empty() && s.eval_history.back()["train_episode"].get<std::int64_t>() > s.progress.episodes_done)
          s.eval_history.erase(s.eval_history.size() - 1);
      }
    }
    // With no checkpoint yet, the run starts over in the same folder.
  } else {
    if (fs::exists(s.run_dir) && !fs::is_empty(s.run_dir))
      throw Error(s.run_dir.string() + " already holds a run: continue it with --resume, or choose another " +
                  "folder with --out DIR or --set run.name=NAME");
  }
  fs::create_directories(s.run_dir / "checkpoints");
  write_file_atomically(config_path, config::format_toml_document(e.resolved));
  if (e.trainer.tensorboard) s.tensorboard = std::make_unique<TensorBoardWriter>(s.run_dir / "tensorboard");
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

  std::int64_t ran = 0;
  while (s.progress.episodes_done < settings.episodes) {
    if (s.options.stop_after_episodes >= 0 && ran >= s.options.stop_after_episodes) break;
    const std::int64_t episode = s.progress.episodes_done;
    const std::uint64_t seed = derive_seed(e.seed, static_cast<std::uint64_t>(episode));
    EpisodeResult result = run_episode(*s.train_env, *s.learner, ActMode::Explore, s.explore_rng, seed, true);
    const Stats end_stats = s.learner->end_episode();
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
    if (last || (settings.eval_every > 0 && s.progress.episodes_done % settings.eval_every == 0)) s.run_evaluation();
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
