#include "framework/train/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <limits>
#include <optional>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/error.h"
#include "framework/core/folder_lock.h"
#include "framework/core/stop_signal.h"
#include "framework/core/io.h"
#include "framework/io/tensorboard.h"
#include "framework/core/compute_threads.h"
#include "framework/train/evaluation_log.h"
#include "framework/train/inference_timing.h"
#include "framework/train/progress.h"
#include "framework/train/table_file.h"

namespace marl {
namespace fs = std::filesystem;

// A run in parts that each do one thing: the run folder's files (run_folder.h), the
// evaluations' records (evaluation_log.h), the act() timing of the final evaluation
// (inference_timing.h), train.csv and TensorBoard; the loop itself is run_episode (episode.h).
struct Trainer::State {
  Experiment experiment;
  TrainOptions options;
  fs::path run_dir;
  std::unique_ptr<MultiAgentEnv> train_env, eval_env;
  // The learner's further training copies (parallel_envs() - 1), built as train_env is.
  std::vector<std::unique_ptr<MultiAgentEnv>> train_env_copies;
  std::unique_ptr<Learner> learner;
  TableFile train_table{{"episode", "steps", "total_steps", "return"}};
  TrainerCheckpoint progress;
  Rng explore_rng;
  std::unique_ptr<EvaluationLog> evaluations;  // sized to the evaluation environment's horizon
  InferenceTiming inference;
  std::unique_ptr<TensorBoardWriter> tensorboard;
  std::optional<FolderLock> lock;  // one writer per run folder, held from construction to destruction
  LearnerContext context;

  // The absolute metric (TrainerSettings::absolute_metric_factor): the policy of the evaluation
  // with the highest mean return so far, as the learner's acting copy (Learner::acting_copy: its
  // networks without replay) where it has one, else its whole state. Kept in
  // checkpoints/best_policy.bin whenever it changes, so that a resumed run goes on from it.
  struct BestPolicy {
    std::int64_t train_episode = 0;
    double return_mean = 0.0;
    bool acting_copy = false;
    std::vector<std::uint8_t> learner;
  };
  std::optional<BestPolicy> best;
  nlohmann::json absolute_metric;  // summary.json "absolute_metric", once measured

  fs::path best_policy_path() const { return run_dir / "checkpoints" / "best_policy.bin"; }

  // Keeps the policy just evaluated if its mean return beats the best so far (ties keep the
  // earlier one).
  void consider_best_policy(double return_mean) {
    if (experiment.trainer.absolute_metric_factor == 0 || std::isnan(return_mean)) return;
    if (best && !(return_mean > best->return_mean)) return;
    std::unique_ptr<Learner> copy;
    try {
      copy = learner->acting_copy(train_env->spec());
    } catch (const Error&) {
      // A learner whose copy needs something the spec lacks: its whole state instead.
    }
    BinaryWriter state;
    (copy ? *copy : *learner).save(state);
    BestPolicy policy{progress.episodes_done, return_mean, copy != nullptr, state.take()};
    BinaryWriter file;
    file.write_tag("best_policy");
    file.write(policy.train_episode);
    file.write(policy.return_mean);
    file.write<std::uint8_t>(policy.acting_copy ? 1 : 0);
    file.write_vector(policy.learner);
    write_archive_file(best_policy_path(), file.bytes());
    best = std::move(policy);
  }

  void restore_best_policy() {
    if (!fs::exists(best_policy_path())) return;
    const std::vector<std::uint8_t> payload = read_archive_file(best_policy_path());
    BinaryReader in(payload, best_policy_path().string());
    in.expect_tag("best_policy");
    BestPolicy policy;
    policy.train_episode = in.read<std::int64_t>();
    policy.return_mean = in.read<double>();
    policy.acting_copy = in.read<std::uint8_t>() != 0;
    policy.learner = in.read_vector<std::uint8_t>();
    in.expect_end();
    best = std::move(policy);
  }

  // The best policy re-evaluated on evaluation_seed_count() episodes from eval_seed: <run>/absolute/
  // (eval.csv, eval_series.csv, eval_history.json, as the periodic evaluations' files) and
  // summary.json "absolute_metric".
  void run_absolute_evaluation() {
    if (experiment.trainer.absolute_metric_factor == 0 || !best) return;
    std::unique_ptr<Learner> policy =
        best->acting_copy ? learner->acting_copy(train_env->spec())
                          : make_learner(*experiment.algorithm, train_env->spec(), experiment.algo_params, context);
    BinaryReader in(best->learner, best_policy_path().string());
    policy->load(in);
    const auto episodes = static_cast<int>(
        std::min<std::uint64_t>(evaluation_seed_count(experiment.trainer), std::numeric_limits<int>::max()));
    std::vector<EpisodeResult> results;
    try {
      results = evaluate(*eval_env, *policy, experiment.trainer.eval_seed, episodes);
    } catch (const NumericalError& error) {
      throw numerical_failure(error, /*evaluation=*/true);
    }
    EvaluationLog log(static_cast<std::size_t>(eval_env->spec().horizon));
    log.record(results, best->train_episode);
    fs::create_directories(run_dir / "absolute");
    log.write(run_dir / "absolute");
    absolute_metric = {
        {"train_episode", best->train_episode},
        {"selected_by", "the highest mean return of the greedy evaluations (the earliest on a tie)"},
        {"selection_return", best->return_mean},
        {"episodes", episodes},
        {"first_seed", experiment.trainer.eval_seed},
        {"metrics", log.last_summary()},
        {"series", log.last_series()},
    };
  }

  // A numerical guard fired. In training (`evaluation` false): in training episode `episode`
  // (1-based), which began after `steps_before` steps. In an evaluation: in the greedy episodes
  // run after progress.episodes_done training episodes (the fault's episode fields are then
  // those of the evaluation episode, or unset). Completes the fault, writes <run>/failure.json
  // and returns the error to throw. Nothing else is written, so the newest checkpoint stays the
  // last one from before the fault.
  // With a round of `round` episodes played side by side (episode: the round's first), the
  // fault's episode is its copy's, or the round's last for the update after the round.
  NumericalError numerical_failure(const NumericalError& error, bool evaluation, std::int64_t episode = -1,
                                   std::int64_t steps_before = 0, std::int64_t round = 1) {
    NumericalFault fault = error.fault();
    if (evaluation) {
      fault.during = "during the evaluation after training episode " + std::to_string(progress.episodes_done);
    } else if (round > 1) {
      if (fault.stream >= 0) {
        fault.episode = episode + fault.stream;
      } else {
        fault.episode = episode + round - 1;
        fault.during = fmt::format("after the round of training episodes {} to {}, played side by side", episode,
                                   episode + round - 1);
      }
    } else {
      fault.episode = episode;
      if (fault.total_step > steps_before && fault.episode_step < 0) fault.episode_step = fault.total_step - steps_before;
    }
    return write_failure_record(run_dir, fault, evaluation, progress.episodes_done);
  }

  void save_checkpoint() {
    if (tensorboard) tensorboard->flush();
    train_table.write(run_dir / "train.csv");
    evaluations->write(run_dir);
    progress.explore_rng = explore_rng.state();
    progress.train_rows = train_table.size();
    progress.eval_rows = evaluations->rows();
    progress.last_eval_summary = evaluations->last_summary().dump();
    progress.inference_latency = inference.latency().dump();
    write_checkpoint(run_dir, progress, *learner, experiment.trainer.keep_checkpoints);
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
    const auto summary = evaluations->record(results, progress.episodes_done);
    if (final && !trace.empty())
      EvaluationLog::write_trace(run_dir / "eval_trace.json", experiment.scenario->name, experiment.run_name, progress.episodes_done,
                                 results.front(), trace);
    if (tensorboard) {
      std::map<std::string, double> scalars;
      for (const auto& [metric, stats] : summary) scalars["eval/" + metric] = stats.at("mean");
      tensorboard->write_scalars(progress.episodes_done, scalars);
    }
    progress.last_eval = fmt::format("eval return {:.3f}", summary.at("return").at("mean"));
    consider_best_policy(summary.at("return").at("mean"));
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
    summary["final_eval"] = evaluations->last_summary();
    summary["final_eval_series"] = evaluations->last_series();
    summary["evaluation"] = evaluations->protocol(eval_env->spec(), experiment.trainer);
    summary["inference"] = inference.block(*learner);
    const BlasKernels blas = blas_kernels();
    summary["blas"] = {{"library", blas.library}, {"core", blas.core}};
    if (!blas.libxsmm_target.empty()) summary["blas"]["libxsmm_target"] = blas.libxsmm_target;
    if (!absolute_metric.is_null()) summary["absolute_metric"] = absolute_metric;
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

LearnerContext run_learner_context(const Experiment& experiment, int threads) {
  LearnerContext context;
  context.seed = derive_seed(experiment.seed, 0x1EA4);
  context.total_episodes = experiment.trainer.episodes;
  context.threads = threads;
  return context;
}

Trainer::Trainer(Experiment experiment, TrainOptions options) : state_(std::make_unique<State>()) {
  State& s = *state_;
  s.experiment = std::move(experiment);
  s.options = std::move(options);
  s.run_dir = s.options.run_dir.empty() ? fs::path(s.experiment.out_root) / s.experiment.run_name : s.options.run_dir;
  const Experiment& e = s.experiment;
  const int threads = s.options.compute_threads.value_or(e.trainer.threads);
  set_compute_threads(threads);

  s.train_env = e.scenario->make(e.scenario_params, e.seed);
  s.eval_env = e.scenario->make(e.scenario_params, e.seed);
  s.context = run_learner_context(e, threads);
  const LearnerContext& context = s.context;
  s.learner = make_learner(*e.algorithm, s.train_env->spec(), e.algo_params, context);
  for (int k = 1; k < s.learner->parallel_envs(); ++k) s.train_env_copies.push_back(e.scenario->make(e.scenario_params, e.seed));
  s.explore_rng.seed(derive_seed(e.seed, 0xE8B1));
  s.evaluations = std::make_unique<EvaluationLog>(static_cast<std::size_t>(s.eval_env->spec().horizon));

  // A mistyped --resume folder is not created (by the lock) only to be refused.
  if (s.options.resume && !fs::exists(s.run_dir))
    throw Error("--resume: " + s.run_dir.string() + " does not exist (no run to continue)");
  // Before the folder is looked at: two processes must not both find it resumable (or empty).
  s.lock.emplace(s.run_dir, "training (marl train)");
  const fs::path config_path = s.run_dir / "config.toml";
  const bool interrupted_start = !fs::exists(config_path) && holds_only_an_interrupted_start(s.run_dir);
  if (interrupted_start) remove_interrupted_start(s.run_dir);
  if (s.options.resume && !interrupted_start) {
    if (!fs::exists(config_path))
      throw Error("--resume: " + s.run_dir.string() + " is not a run folder (no config.toml)");
    check_same_experiment(config::load_config_file(config_path.string()), e.resolved, config_path);
    // The plugins it was trained with (loaded already by `marl train --resume`; refused if they
    // moved or changed); a run begun before runs recorded their plugins records them now.
    load_recorded_plugins(s.run_dir);
    if (!fs::exists(s.run_dir / kPluginRecordFile)) write_plugin_record(s.run_dir, loaded_plugins());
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
      s.inference.restore(nlohmann::json::parse(s.progress.inference_latency));
      s.train_table = TableFile::read(s.run_dir / "train.csv", s.progress.train_rows);
      s.evaluations->restore(s.run_dir, s.progress.episodes_done, s.progress.eval_rows,
                             nlohmann::json::parse(s.progress.last_eval_summary));
      // The best policy so far; one found after the checkpoint is found again as the run replays
      // those episodes (the same evaluations, and a tie keeps the earlier).
      s.restore_best_policy();
    }
    // With no checkpoint yet, the run starts over in the same folder.
  } else if (!s.options.resume) {
    if (!holds_nothing_but_its_lock(s.run_dir) && !interrupted_start)
      throw Error(s.run_dir.string() + " already holds a run: continue it with --resume, or choose another " +
                  "folder with --out DIR or --set run.name=NAME");
  }
  fs::create_directories(s.run_dir / "checkpoints");
  // A new run records its plugins before its config.toml: a folder with a config.toml always has
  // the record of the plugins it needs (a start killed in between leaves an interrupted start).
  if (!fs::exists(config_path)) write_plugin_record(s.run_dir, loaded_plugins());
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
  ProgressDisplay display(e.run_name, settings.episodes, s.progress.episodes_done,
                          s.options.quiet ? "none" : settings.progress, settings.progress_interval_s);
  auto segment_start = std::chrono::steady_clock::now();
  const double wall_before = s.progress.wall_s;
  auto wall_now = [&] {
    return wall_before + std::chrono::duration<double>(std::chrono::steady_clock::now() - segment_start).count();
  };

  // The untrained policy's evaluation (train_episode 0): the "before training" of a comparison.
  if (settings.eval_at_start && s.progress.episodes_done == 0 && !s.evaluations->any()) s.run_evaluation(false);
  std::int64_t ran = 0;
  // Episodes run in rounds of the learner's parallel_envs() (one at a time for most learners):
  // a round's episodes are played side by side, then recorded in order; evaluations and
  // checkpoints come between rounds, so that a resumed run replays whole rounds.
  const std::int64_t copies = s.learner->parallel_envs();
  int stop_signal = 0;
  while (s.progress.episodes_done < settings.episodes) {
    if (s.options.stop_after_episodes >= 0 && ran >= s.options.stop_after_episodes) break;
    // SIGINT or SIGTERM (stop_signal.h): the episodes so far are checkpointed below.
    if ((stop_signal = stop_requested()) != 0) break;
    const std::int64_t first = s.progress.episodes_done;
    const std::int64_t round = std::min(copies, settings.episodes - first);
    std::vector<EpisodeResult> results;
    std::vector<Stats> end_stats(static_cast<std::size_t>(round));
    try {
      if (copies == 1) {
        results.push_back(run_episode(*s.train_env, *s.learner, ActMode::Explore, s.explore_rng,
                                      training_episode_seed(e.seed, first, settings), true));
      } else {
        std::vector<MultiAgentEnv*> envs{s.train_env.get()};
        for (std::int64_t k = 1; k < round; ++k) envs.push_back(s.train_env_copies[static_cast<std::size_t>(k - 1)].get());
        std::vector<std::uint64_t> seeds;
        for (std::int64_t k = 0; k < round; ++k) seeds.push_back(training_episode_seed(e.seed, first + k, settings));
        results = run_episodes_in_lockstep(envs, *s.learner, s.explore_rng, seeds);
      }
      for (auto& stats : end_stats) stats = s.learner->end_episode();
    } catch (const NumericalError& error) {
      throw s.numerical_failure(error, /*evaluation=*/false, first + 1, s.progress.total_steps, copies > 1 ? round : 1);
    }
    for (std::size_t i = 0; i < results.size(); ++i) {
      const EpisodeResult& result = results[i];
      s.progress.episodes_done = first + static_cast<std::int64_t>(i) + 1;
      s.progress.total_steps += result.steps;
      ++ran;

      auto numbers = result_numbers(result);
      numbers["episode"] = static_cast<double>(s.progress.episodes_done);
      numbers["total_steps"] = static_cast<double>(s.progress.total_steps);
      numbers["updates"] = result.updates;
      for (const auto& [key, value] : result.update_means) numbers[key] = value;
      for (const auto& [key, value] : end_stats[i]) numbers[key] = value;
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
    }

    // Whether the round reached a multiple of `every` (0: never).
    const auto reached = [&](std::int64_t every) {
      return every > 0 && s.progress.episodes_done / every > first / every;
    };
    const bool last = s.progress.episodes_done == settings.episodes;
    if (last || reached(settings.eval_every)) {
      // The final evaluation also times every greedy act (summary.json "inference").
      if (last) s.inference.measure(s.learner, [&] { s.run_evaluation(true); });
      else s.run_evaluation(false);
    }
    if (last || reached(settings.checkpoint_every)) {
      s.progress.wall_s = wall_now();
      s.save_checkpoint();
    }
    display.update(s.progress.episodes_done,
                   fmt::format("return {:.3f}{}", results.back().return_mean,
                               s.progress.last_eval.empty() ? "" : " | " + s.progress.last_eval));
  }
  const bool finished = s.progress.episodes_done >= settings.episodes;
  if (finished) s.run_absolute_evaluation();
  if (!finished) {
    // Stopped early on request: make sure what ran is on disk and resumable.
    s.progress.wall_s = wall_now();
    s.save_checkpoint();
  }
  s.write_summary(finished);
  if (finished) display.finish(s.progress.last_eval);
  return {s.run_dir, s.progress.episodes_done, finished, stop_signal};
}

}  // namespace marl
