// Built-in commands: list, train, eval (check-env lives in check_env.cc).

#include "framework/cli/commands.h"

#include <link.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <nlohmann/json.hpp>

#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/folder_lock.h"
#include "framework/core/io.h"
#include "framework/core/plugin.h"
#include "framework/core/policy_export.h"
#include "framework/core/registry.h"
#include "framework/core/stop_signal.h"
#include "framework/core/compute_threads.h"
#include "framework/train/experiment.h"
#include "framework/experiments/marl_eval_export.h"
#include "framework/train/evaluation_log.h"
#include "framework/experiments/aggregate_report.h"
#include "framework/experiments/report.h"
#include "framework/experiments/results_store.h"
#include "framework/train/statistics.h"
#include "framework/experiments/sweep.h"
#include "framework/experiments/sweep_mpi.h"  // declarations only; defined when built with MPI
#include "framework/train/population.h"
#include "framework/train/run_folder.h"
#include "framework/train/trainer.h"

namespace marl::cli {
namespace fs = std::filesystem;

std::vector<CommandInfo>& commands() {
  static std::vector<CommandInfo> list;
  return list;
}

std::vector<std::string> scenario_overrides(const std::vector<std::string>& sets) {
  std::vector<std::string> result;
  for (const auto& set : sets) result.push_back(set.rfind("scenario.", 0) == 0 ? set.substr(9) : set);
  return result;
}

namespace {

// libtorch does its matrix products in whatever libblas.so.3 the system's alternatives point
// at; the reference BLAS is an order of magnitude slower than OpenBLAS.
void warn_if_reference_blas() {
  std::string found;
  dl_iterate_phdr(
      [](dl_phdr_info* info, std::size_t, void* data) {
        const std::string name = info->dlpi_name ? info->dlpi_name : "";
        if (name.find("libblas.so") != std::string::npos || name.find("openblas") != std::string::npos) {
          std::error_code ec;
          *static_cast<std::string*>(data) = fs::weakly_canonical(name, ec).string();
          return 1;
        }
        return 0;
      },
      &found);
  if (found.empty() || found.find("openblas") != std::string::npos || found.find("blis") != std::string::npos ||
      found.find("mkl") != std::string::npos)
    return;
  std::fprintf(stderr,
               "marl: warning: libtorch uses the reference BLAS (%s), which is slow; install libopenblas0-openmp "
               "(apt-get install -y libopenblas0-openmp)\n",
               found.c_str());
}

void print_schema(const config::Schema& schema, const std::string& indent, const std::string& prefix = "") {
  if (schema.empty()) {
    std::printf("%s(no parameters)\n", indent.c_str());
    return;
  }
  for (const auto& spec : schema) {
    if (!spec.retired_for.empty()) {
      std::printf("%s%-34s retired: %s\n", indent.c_str(), (prefix + spec.key).c_str(), spec.retired_for.c_str());
      continue;
    }
    std::printf("%s%-34s %-10s = %s\n", indent.c_str(), (prefix + spec.key).c_str(), config::to_string(spec.type).c_str(),
                spec.default_value.to_toml().c_str());
    std::printf("%s    %s; %s\n", indent.c_str(), spec.help.c_str(), spec.describe_allowed().c_str());
  }
}

void print_summary_table(const std::map<std::string, std::map<std::string, double>>& summary) {
  std::printf("%-28s %12s %12s %12s %12s %8s\n", "metric", "mean", "std", "min", "max", "defined");
  auto cell = [](double v) { return std::isnan(v) ? std::string("-") : fmt::format("{:.4f}", v); };
  for (const auto& [metric, stats] : summary)
    std::printf("%-28s %12s %12s %12s %12s %7.0f%%\n", metric.c_str(), cell(stats.at("mean")).c_str(),
                cell(stats.at("std")).c_str(), cell(stats.at("min")).c_str(), cell(stats.at("max")).c_str(),
                100.0 * stats.at("defined"));
}

nlohmann::json summary_json(const std::map<std::string, std::map<std::string, double>>& summary) {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [metric, stats] : summary)
    for (const auto& [name, value] : stats) out[metric][name] = std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value);
  return out;
}

void list_presets() {
  if (!fs::is_directory("configs")) return;
  std::vector<std::string> presets;
  for (const auto& entry : fs::recursive_directory_iterator("configs"))
    if (entry.is_regular_file() && entry.path().extension() == ".toml") presets.push_back(entry.path().string());
  std::sort(presets.begin(), presets.end());
  std::printf("\nPresets (marl train PRESET):\n");
  for (const auto& preset : presets) std::printf("  %s\n", preset.c_str());
}

const CommandRegistrar list_command({"list", "list scenarios, algorithms and presets with their parameters",
  [](CLI::App& command) -> std::function<int()> {
    auto only = std::make_shared<std::string>();
    command.add_option("kind", *only, "only 'scenarios' or 'algorithms'")->check(CLI::IsMember({"scenarios", "algorithms"}));
    return [only] {
      const Registries& r = registries();
      if (only->empty() || *only == "scenarios") {
        std::printf("Scenarios ([scenario] name = ...):\n");
        for (const auto& [name, info] : r.scenarios.entries()) {
          std::printf("\n  %s — %s%s\n", name.c_str(), info.description.c_str(),
                      info.origin == "built-in" ? "" : (" [plugin " + info.origin + "]").c_str());
          print_schema(info.params, "    ");
        }
      }
      if (only->empty() || *only == "algorithms") {
        std::printf("\nAlgorithms ([algo] name = ...):\n");
        for (const auto& [name, info] : r.algorithms.entries()) {
          std::printf("\n  %s — %s%s\n", name.c_str(), info.description.c_str(),
                      info.origin == "built-in" ? "" : (" [plugin " + info.origin + "]").c_str());
          print_schema(info.params, "    ");
          for (const auto& [key, adapter] : r.adapters.entries())
            if (adapter.algorithm == name)
              std::printf("    on %s: %s%s\n", adapter.scenario.c_str(), adapter.description.c_str(),
                          adapter.origin == "built-in" ? "" : (" [plugin " + adapter.origin + "]").c_str());
        }
      }
      if (only->empty()) {
        std::printf("\nTrainer ([run] and [trainer]):\n");
        print_schema(run_schema(), "    ", "run.");
        print_schema(trainer_schema(), "    ", "trainer.");
        list_presets();
      }
      return 0;
    };
  }});

// marl train --seeds: the runs of a population (framework/train/population.h), then one line per run.
int train_population_command(const std::string& config, const std::vector<std::string>& sets, const std::string& seed_list,
                             const std::string& out, bool resume, std::int64_t stop_after) {
  PopulationOptions options;
  options.root = out;
  options.resume = resume;
  options.stop_after_episodes = stop_after;
  const auto started = std::chrono::steady_clock::now();
  const std::vector<PopulationRun> runs = train_population(config, sets, parse_seed_list(seed_list), options);
  const double wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  int failed = 0;
  for (const PopulationRun& run : runs) {
    if (!run.error.empty()) {
      ++failed;
      std::printf("seed %llu: FAILED: %s\n", static_cast<unsigned long long>(run.seed), run.error.c_str());
      continue;
    }
    std::string evaluation;
    const fs::path summary_path = run.run_dir / "summary.json";
    if (run.outcome.finished && fs::exists(summary_path)) {
      const auto summary = nlohmann::json::parse(read_text_file(summary_path));
      if (summary["final_eval"].contains("return"))
        evaluation = fmt::format(", final greedy return {:.4g}", summary["final_eval"]["return"]["mean"].get<double>());
    }
    std::printf("seed %llu: %s (%lld episodes%s%s)\n", static_cast<unsigned long long>(run.seed),
                run.run_dir.string().c_str(), static_cast<long long>(run.outcome.episodes_done),
                run.outcome.finished ? "" : ", stopped early; --resume continues", evaluation.c_str());
  }
  std::printf("%zu runs in %.1f s; marl compare <run folders> sets them side by side\n", runs.size(), wall_s);
  if (failed > 0) throw Error(fmt::format("{} of {} runs of the population failed (above)", failed, runs.size()));
  if (const int signal_number = stop_requested(); signal_number != 0) {
    std::fprintf(stderr, "marl train: stopped by %s; every run is checkpointed: continue with the same command and --resume\n",
                 stop_signal_name(signal_number));
    return 128 + signal_number;
  }
  return 0;
}

// What `marl train` says and returns when SIGINT or SIGTERM stopped it (between episodes, with
// a checkpoint): how to continue, and 128 + the signal, as a shell reports a process it killed.
int stopped_by_signal(const TrainOutcome& outcome, const std::string& config, const std::vector<std::string>& sets) {
  std::string command = "marl train " + config + " --out " + outcome.run_dir.string();
  for (const auto& set : sets) command += " --set '" + set + "'";
  std::fprintf(stderr, "marl train: stopped by %s after episode %lld, checkpoint written; continue with: %s --resume\n",
               stop_signal_name(outcome.stop_signal), static_cast<long long>(outcome.episodes_done), command.c_str());
  return 128 + outcome.stop_signal;
}

// --resume of a run trained with plugins: they are loaded from its plugins.json (or each seed
// folder's) before the config, which names their components, is resolved. The run folder is
// --out or <run.out_dir>/<run.name> read from the config itself; a config that cannot be read
// is left for load_experiment to report.
void load_plugins_of_resumed_runs(const std::string& config_path, const std::vector<std::string>& sets,
                                  const std::string& out, const std::string& seed_list) {
  fs::path root = out;
  if (root.empty()) {
    config::Table tree;
    try {
      tree = config::load_config_file(config_path);
      config::apply_overrides(tree, sets);
    } catch (const Error&) {
      return;
    }
    RunSettings run;
    run.name = fs::path(config_path).stem().string();
    if (const auto table = tree.find("run"); table != tree.end() && table->second.is_table()) {
      const config::Table& values = table->second.as_table();
      if (const auto name = values.find("name"); name != values.end() && name->second.is_string())
        run.name = name->second.as_string();
      if (const auto dir = values.find("out_dir"); dir != values.end() && dir->second.is_string())
        run.out_dir = dir->second.as_string();
    }
    root = fs::path(run.out_dir) / run.name;
  }
  std::vector<fs::path> folders;
  if (seed_list.empty()) folders.push_back(root);
  else
    for (const std::uint64_t seed : parse_seed_list(seed_list)) folders.push_back(root / fmt::format("seed_{}", seed));
  for (const fs::path& folder : folders)
    if (fs::exists(folder / "config.toml")) load_recorded_plugins(folder);
}

const CommandRegistrar train_command({"train", "train a learner on a scenario from a TOML config",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string config, out, seeds;
      std::vector<std::string> sets;
      bool resume = false;
      std::int64_t stop_after = -1;
    };
    auto o = std::make_shared<Options>();
    command.add_option("config", o->config, "config file (TOML)")->required();
    command.add_option("--set", o->sets, "override a key: --set trainer.episodes=100 (repeatable)");
    command.add_option("--out", o->out, "run folder (default: <run.out_dir>/<run.name>)");
    command.add_flag("--resume", o->resume, "continue the run in the run folder from its last checkpoint");
    command.add_option("--stop-after", o->stop_after, "stop (resumably) after this many episodes in this invocation");
    command.add_option("--seeds", o->seeds,
                       "train one run per seed in this process (e.g. 1-8 or 1,3,5): run folders <out>/seed_<S>, "
                       "each what --set run.seed=S --out <out>/seed_<S> would write");
    return [o] {
      warn_if_reference_blas();
      install_stop_handlers();
      if (o->resume) load_plugins_of_resumed_runs(o->config, o->sets, o->out, o->seeds);
      if (!o->seeds.empty()) return train_population_command(o->config, o->sets, o->seeds, o->out, o->resume, o->stop_after);
      Experiment experiment = load_experiment(o->config, o->sets);
      TrainOptions options;
      options.run_dir = o->out;
      options.resume = o->resume;
      options.stop_after_episodes = o->stop_after;
      Trainer trainer(std::move(experiment), options);
      const TrainOutcome outcome = trainer.run();
      if (outcome.stop_signal != 0) return stopped_by_signal(outcome, o->config, o->sets);
      const auto summary = nlohmann::json::parse(read_text_file(outcome.run_dir / "summary.json"));
      std::printf("run folder: %s (%lld episodes%s)\n", outcome.run_dir.string().c_str(),
                  static_cast<long long>(outcome.episodes_done), outcome.finished ? "" : ", stopped early; --resume continues");
      if (outcome.finished && summary.contains("final_eval")) {
        std::printf("final greedy evaluation:\n");
        std::map<std::string, std::map<std::string, double>> table;
        for (const auto& [metric, stats] : summary["final_eval"].items())
          for (const auto& [name, value] : stats.items()) table[metric][name] = value.is_null() ? NAN : value.get<double>();
        print_summary_table(table);
      }
      return 0;
    };
  }});

// A run folder's experiment, environment and learner at its latest checkpoint, for the commands
// that act with a trained run (eval, export). Holds the folder's lock while it lives: those
// commands write into the folder.
struct TrainedRun {
  Experiment experiment;
  FolderLock lock;
  std::unique_ptr<MultiAgentEnv> env;
  std::unique_ptr<Learner> learner;
  std::int64_t episodes_trained = 0;

  TrainedRun(const std::string& run_dir, const std::string& purpose)
      : experiment(load_run_experiment(run_dir)),  // refuses a folder that holds no run
        lock(run_dir, purpose) {
    const Experiment& e = experiment;
    set_compute_threads(e.trainer.threads);
    env = e.scenario->make(e.scenario_params, e.seed);
    learner = make_learner(*e.algorithm, env->spec(), e.algo_params, run_learner_context(e, e.trainer.threads));
    episodes_trained = load_latest_checkpoint(run_dir, *learner);
  }
};

// The scenario of `run_dir` with `overrides` (each "scenario.KEY=VALUE") applied, for marl eval
// --set: marl::Error naming an override of another section.
Experiment run_experiment_with_scenario_overrides(const std::string& run_dir, const std::vector<std::string>& overrides) {
  for (const std::string& set : overrides)
    if (set.rfind("scenario.", 0) != 0)
      throw Error("marl eval --set " + set + ": only scenario.* keys may change for an evaluation (the run's algo, "
                  "trainer and run settings are what it was trained with)");
  return load_experiment((fs::path(run_dir) / "config.toml").string(), overrides);
}

const CommandRegistrar eval_command({"eval", "evaluate a trained run greedily on its evaluation seeds",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string run_dir;
      int episodes = -1;
      std::int64_t seed = -1;
      std::vector<std::string> sets;
      std::string out = "evaluation.json";
      std::string trace;
    };
    auto o = std::make_shared<Options>();
    command.add_option("run_dir", o->run_dir, "run folder written by marl train")->required();
    command.add_option("--episodes", o->episodes, "evaluation episodes (default: trainer.eval_episodes)")->check(CLI::PositiveNumber);
    command.add_option("--seed", o->seed, "first evaluation seed (default: trainer.eval_seed)")->check(CLI::NonNegativeNumber);
    command.add_option("--set", o->sets,
                       "evaluate on another scenario setting, scenario.KEY=VALUE (repeatable): other users.count, "
                       "users.max_count or building; a network that cannot take the new sizes (an MLP) is refused");
    command.add_option("--out", o->out, "results file, relative to the run folder unless absolute (default: evaluation.json)");
    command.add_option("--trace", o->trace, "also write the first episode's trace records (as eval_trace.json) to this file");
    return [o] {
      // It writes evaluation.json into the run folder: not while another process writes there.
      const TrainedRun run(o->run_dir, "an evaluation (marl eval)");
      const Experiment& e = run.experiment;
      const std::int64_t episodes_trained = run.episodes_trained;
      const int episodes = o->episodes > 0 ? o->episodes : static_cast<int>(e.trainer.eval_episodes);
      const std::uint64_t seed = o->seed >= 0 ? static_cast<std::uint64_t>(o->seed) : e.trainer.eval_seed;
      MultiAgentEnv* env = run.env.get();
      Learner* learner = run.learner.get();
      std::unique_ptr<MultiAgentEnv> other_env;
      std::unique_ptr<Learner> other_learner;
      if (!o->sets.empty()) {
        const Experiment other = run_experiment_with_scenario_overrides(o->run_dir, o->sets);
        other_env = other.scenario->make(other.scenario_params, e.seed);
        env = other_env.get();
        const EnvSpec &trained = run.env->spec(), &now = env->spec();
        if (trained.num_agents != now.num_agents || trained.obs_dim != now.obs_dim ||
            trained.num_actions != now.num_actions || trained.state_dim != now.state_dim) {
          // A learner whose networks take other sizes hands over a copy (acting_copy); any other is
          // built for the new sizes and given the checkpoint, which a learner without trained
          // weights (random, CBBA, the planners) loads whatever the sizes and a learner with them
          // refuses, naming the sizes.
          try {
            other_learner = learner->acting_copy(now);
            if (!other_learner) {
              other_learner = make_learner(*e.algorithm, now, e.algo_params, run_learner_context(e, e.trainer.threads));
              load_latest_checkpoint(o->run_dir, *other_learner);
            }
          } catch (const Error& error) {
            throw Error(fmt::format("marl eval --set: {} ({}) was trained on {} agents, {} observation entries and {} "
                                    "actions and cannot act in this setting ({}, {} and {}): {}",
                                    o->run_dir, e.algorithm->name, trained.num_agents, trained.obs_dim,
                                    trained.num_actions, now.num_agents, now.obs_dim, now.num_actions, error.what()));
          }
          learner = other_learner.get();
        }
      }
      std::vector<std::string> trace;
      const auto results = evaluate(*env, *learner, seed, episodes, o->trace.empty() ? nullptr : &trace);
      if (!o->trace.empty())
        EvaluationLog::write_trace(o->trace, e.scenario->name, e.run_name, episodes_trained, results.front(), trace);
      const auto summary = summarize(results);
      std::printf("%s: %s on %s after %lld training episodes; %d greedy episodes from seed %llu%s\n",
                  o->run_dir.c_str(), e.algorithm->name.c_str(), e.scenario->name.c_str(),
                  static_cast<long long>(episodes_trained), episodes, static_cast<unsigned long long>(seed),
                  o->sets.empty() ? "" : fmt::format(" with {}", fmt::join(o->sets, " ")).c_str());
      print_summary_table(summary);
      nlohmann::json out;
      out["episodes_trained"] = episodes_trained;
      out["eval_episodes"] = episodes;
      out["first_seed"] = seed;
      out["scenario_overrides"] = o->sets;
      out["metrics"] = summary_json(summary);
      // Every episode's scalars, for statistics over episodes and runs (scripts/generalisation.py).
      nlohmann::json per_episode = nlohmann::json::array();
      for (const EpisodeResult& result : results) {
        nlohmann::json episode{{"seed", result.seed}, {"return", result.return_mean}, {"steps", result.steps}};
        for (const auto& [name, value] : result.metrics.scalars)
          episode[name] = std::isnan(value) ? nlohmann::json(nullptr) : nlohmann::json(value);
        per_episode.push_back(std::move(episode));
      }
      out["episodes"] = std::move(per_episode);
      const fs::path out_path = fs::path(o->out).is_absolute() ? fs::path(o->out) : fs::path(o->run_dir) / o->out;
      write_file_atomically(out_path, out.dump(2) + "\n");
      return 0;
    };
  }});

}  // namespace

bool exported_action_agrees(float chosen, float top) { return !(chosen < top - 1e-4f * (1.0f + std::abs(top))); }

namespace {

// `marl export RUN`: the acting network as safetensors (framework/core/policy_export.h), with a
// probe of greedy play that checks the exported weights against the learner itself.
int export_policy(const std::string& run_dir, const std::string& out_path) {
  const TrainedRun run(run_dir, "an export (marl export)");
  const Experiment& e = run.experiment;
  const std::optional<ExportedNetwork> network = run.learner->export_acting_network();
  if (!network)
    throw Error(fmt::format("{}: '{}' acts without a network, so there are no weights to export (export works for "
                            "the network learners: dqn, vdn, qmix, iac, ippo, mappo, maddpg)", run_dir, e.algorithm->name));
  const EnvSpec& spec = run.env->spec();
  network->check(spec.num_agents, spec.obs_dim, spec.num_actions);
  // One greedy episode from the first evaluation seed: its observations, masks and the learner's
  // actions, and the exported network's outputs for them.
  PolicyProbe probe;
  Rng rng(derive_seed(e.trainer.eval_seed, 0xE8));
  StepView view = run.env->reset(e.trainer.eval_seed);
  std::vector<int> actions(static_cast<std::size_t>(spec.num_agents));
  for (int t = 0; t < spec.horizon; ++t) {
    run.learner->act(view, ActMode::Greedy, rng, actions);
    const std::vector<float> outputs = exported_forward(*network, view.observations, spec.num_agents);
    const std::vector<int> best = masked_argmax_rows(outputs, view.action_masks, spec.num_agents, spec.num_actions);
    for (int agent = 0; agent < spec.num_agents; ++agent) {
      const float* row = outputs.data() + static_cast<std::size_t>(agent) * spec.num_actions;
      const float chosen = row[actions[static_cast<std::size_t>(agent)]], top = row[best[static_cast<std::size_t>(agent)]];
      if (!exported_action_agrees(chosen, top))
        throw Error(fmt::format("{}: the exported network disagrees with the learner at step {} of the probe episode: agent {} "
                                "takes action {} (output {}), the exported weights pick {} (output {})",
                                run_dir, t, agent, actions[static_cast<std::size_t>(agent)], chosen, best[static_cast<std::size_t>(agent)], top));
    }
    probe.observations.insert(probe.observations.end(), view.observations.begin(), view.observations.end());
    probe.masks.insert(probe.masks.end(), view.action_masks.begin(), view.action_masks.end());
    probe.actions.insert(probe.actions.end(), actions.begin(), actions.end());
    probe.outputs.insert(probe.outputs.end(), outputs.begin(), outputs.end());
    ++probe.steps;
    view = run.env->step(actions);
    if (view.terminated || view.truncated) break;
  }
  const fs::path out = out_path.empty() ? fs::path(run_dir) / "policy.safetensors" : fs::path(out_path);
  write_policy_safetensors(out, *network, spec.num_agents, spec.obs_dim, probe,
                           {{"algorithm", e.algorithm->name},
                            {"scenario", e.scenario->name},
                            {"num_actions", std::to_string(spec.num_actions)},
                            {"episodes_trained", std::to_string(run.episodes_trained)},
                            {"run", fs::absolute(run_dir).lexically_normal().string()},
                            {"probe_seed", std::to_string(e.trainer.eval_seed)}});
  std::printf("%s: %s's %s (%d member(s), %s, %s) after %lld training episodes, checked on %d greedy steps -> %s\n",
              run_dir.c_str(), e.algorithm->name.c_str(), network->role.c_str(), network->members,
              network->shape_text().c_str(), network->activation.c_str(),
              static_cast<long long>(run.episodes_trained), probe.steps, out.string().c_str());
  return 0;
}

const CommandRegistrar export_command({"export", "write a trained run's acting network as safetensors (for Python: marlcpp.load_policy)",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string run_dir, out;
    };
    auto o = std::make_shared<Options>();
    command.add_option("run_dir", o->run_dir, "run folder written by marl train")->required();
    command.add_option("--out", o->out, "output file (default: RUN/policy.safetensors)");
    return [o] { return export_policy(o->run_dir, o->out); };
  }});

// Rank 0's (or the local pool's) end of a sweep: the results files and the summary.
int finish_sweep(const Sweep& sweep, const SweepOutcome& outcome) {
  const int rows = collect_sweep_results(sweep);
  write_results_store(sweep);
  write_marl_eval_json(sweep);
  std::printf("sweep %s: %d run(s) trained, %d already finished, %d failed; %d result row(s) in %s\n",
              sweep.name.c_str(), outcome.completed, outcome.skipped, outcome.failed, rows,
              (sweep.folder / "results.csv").string().c_str());
  if (outcome.completed_per_rank.size() > 1) {
    std::string counts;
    for (int count : outcome.completed_per_rank) counts += (counts.empty() ? "" : ", ") + std::to_string(count);
    std::printf("sweep %s: %zu MPI ranks; runs trained per rank: %s\n", sweep.name.c_str(),
                outcome.completed_per_rank.size(), counts.c_str());
  }
  for (const auto& failure : outcome.failures) std::printf("  failed: %s\n", failure.c_str());
  if (outcome.stop_signal != 0) {
    std::printf("sweep %s: stopped by %s; %d run(s) stopped with a checkpoint; the same marl sweep command continues them\n",
                sweep.name.c_str(), stop_signal_name(outcome.stop_signal), outcome.interrupted);
    return 128 + outcome.stop_signal;
  }
  return outcome.failed ? 1 : 0;
}

// `marl sweep --out DIR`: the sweep folder itself, as `marl train --out` names the run folder;
// empty when the flag was not given (the sweep file's out_dir and name decide).
fs::path sweep_folder_option(const std::string& out, bool given) {
  if (!given) return {};
  if (out.empty()) throw Error("marl sweep --out: expected a folder for the sweep (its runs/, logs/ and results), got ''");
  std::error_code ec;
  if (fs::exists(out, ec) && !fs::is_directory(out, ec))
    throw Error("marl sweep --out " + out + ": exists and is not a folder; --out names the sweep folder (created if missing)");
  return fs::path(out).lexically_normal();
}

const CommandRegistrar sweep_command({"sweep", "run a grid of runs from a sweep file (skips finished runs, resumes started ones; "
                                               "spreads them across ranks under mpirun)",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string file, out;
      int jobs = 1;
      bool dry_run = false;
    };
    auto o = std::make_shared<Options>();
    command.add_option("sweep", o->file, "sweep file (TOML with [sweep] and [grid])")->required();
    CLI::Option* out = command.add_option("--out", o->out,
                                          "sweep folder: its runs/, logs/ and results (default: <[sweep] out_dir>/<name>)");
    command.add_option("--jobs,-j", o->jobs, "runs trained at the same time (by each rank under mpirun)")->check(CLI::Range(1, 1024));
    command.add_flag("--dry-run", o->dry_run, "list the runs and their status, train nothing");
    return [o, out] {
      const fs::path folder = sweep_folder_option(o->out, out->count() > 0);
      const int ranks = mpi_ranks_from_environment();
      if (o->dry_run) {
        if (mpi_rank_from_environment() != 0) return 0;  // under mpirun, rank 0 lists
        const Sweep sweep = load_sweep(o->file, folder);
        for (const auto& run : sweep.runs) {
          const RunStatus status = run_status(run.run_dir);
          std::printf("%-9s %s\n", status == RunStatus::Finished ? "finished" : status == RunStatus::Started ? "started" : "pending",
                      run.name.c_str());
        }
        std::printf("%zu runs in %s\n", sweep.runs.size(), sweep.folder.string().c_str());
        return 0;
      }
      SweepOptions options;
      options.jobs = o->jobs;
      // SIGTERM or SIGINT stops the sweep resumably, on every rank under mpirun too.
      install_stop_handlers();
      if (ranks > 1) {
#ifdef MARL_HAVE_MPI
        return run_sweep_across_ranks(o->file, folder, options, finish_sweep);
#else
        // Without MPI every one of the processes would train every run, into the same folders.
        throw Error(fmt::format(
            "marl sweep: this process is one of {} started by an MPI launcher (OMPI_COMM_WORLD_SIZE or PMI_SIZE is "
            "set), but this marl was built without MPI support. Install OpenMPI (apt-get install openmpi-bin "
            "libopenmpi-dev, or scripts/install_deps.sh) and rebuild, or run marl sweep without mpirun (--jobs J "
            "trains J runs at a time)",
            ranks));
#endif
      }
      const Sweep sweep = load_sweep(o->file, folder);
      return finish_sweep(sweep, run_sweep(sweep, options));
    };
  }});

// What makes a run folder's method: its config.toml without the keys that only say which
// repeat it is or how it was displayed (the [run] table: name, seed, out_dir, description; the
// trainer's progress, threads and tensorboard). Empty when the folder has no config.toml.
std::string method_of_run(const fs::path& run_dir) {
  const fs::path path = run_dir / "config.toml";
  if (!fs::exists(path)) return "";
  config::Table table = config::parse_toml_file(path.string());
  table.erase("run");
  if (auto trainer = table.find("trainer"); trainer != table.end() && trainer->second.is_table()) {
    for (const char* key : kTrainerKeysWithoutEffectOnResults) trainer->second.as_table().erase(key);
    trainer->second.as_table().erase("tensorboard");  // event files beside the results, not a method
  }
  // A plugin's contents are part of the method (a rebuilt scenario is another scenario); where
  // its file lies is not. Nothing is loaded: compare reads results only.
  std::string plugins;
  for (const LoadedPlugin& plugin : read_plugin_record(run_dir)) plugins += "# plugin crc32 " + plugin.digest.crc32 + "\n";
  return plugins + config::format_toml_document(table);
}

const CommandRegistrar compare_command({"compare", "compare the final greedy evaluations of runs side by side",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::vector<std::string> runs;
      std::vector<std::string> metrics;
    };
    auto o = std::make_shared<Options>();
    command.add_option("runs", o->runs, "run folders")->required();
    command.add_option("--metrics", o->metrics, "metrics to show (default: all)")->delimiter(',');
    return [o] {
      std::vector<nlohmann::json> summaries;
      std::vector<std::string> metrics = o->metrics;
      for (const auto& run : o->runs) {
        const fs::path path = fs::path(run) / "summary.json";
        if (!fs::exists(path)) throw Error(run + ": no summary.json (not a finished run folder)");
        summaries.push_back(nlohmann::json::parse(read_text_file(path)));
        if (o->metrics.empty())
          for (const auto& [metric, stats] : summaries.back()["final_eval"].items())
            if (std::find(metrics.begin(), metrics.end(), metric) == metrics.end()) metrics.push_back(metric);
      }
      // Runs whose configs differ only in their seed are repeats of one method (with
      // users.layout = "fixed" each seed has its own layout); a last column per such method pools
      // them: the mean of the runs' means and its 95% bootstrap CI. Different methods are never
      // pooled into one interval.
      std::vector<std::string> method_keys;
      std::vector<std::vector<std::size_t>> methods;  // run indices, in order of first appearance
      for (std::size_t i = 0; i < o->runs.size(); ++i) {
        const std::string key = method_of_run(o->runs[i]);
        const auto found = std::find(method_keys.begin(), method_keys.end(), key);
        if (found == method_keys.end() || key.empty()) {
          method_keys.push_back(key);
          methods.push_back({i});
        } else {
          methods[static_cast<std::size_t>(found - method_keys.begin())].push_back(i);
        }
      }
      std::vector<std::size_t> pooled;  // indices into methods, those with two runs or more
      for (std::size_t m = 0; m < methods.size(); ++m)
        if (methods[m].size() > 1) pooled.push_back(m);
      const auto method_label = [&](std::size_t m) {
        return summaries[methods[m].front()].value("algorithm", std::string("?")) + " x" +
               std::to_string(methods[m].size()) + ": mean [95% CI] (n)";
      };
      std::printf("%-26s", "metric (greedy mean)");
      for (const auto& summary : summaries) std::printf(" %22s", summary.value("run", std::string("?")).c_str());
      for (const std::size_t m : pooled) std::printf(" %34s", method_label(m).c_str());
      std::printf("\n");
      for (const auto& metric : metrics) {
        std::printf("%-26s", metric.c_str());
        std::vector<std::optional<double>> run_means;
        for (const auto& summary : summaries) {
          const auto& stats = summary["final_eval"];
          if (!stats.contains(metric) || stats[metric]["mean"].is_null()) {
            run_means.push_back(std::nullopt);
            std::printf(" %22s", "-");
            continue;
          }
          const double defined = stats[metric].value("defined", 1.0);
          run_means.push_back(stats[metric]["mean"].get<double>());
          std::printf(" %22s", (fmt::format("{:.3f}", stats[metric]["mean"].get<double>()) +
                                (defined < 1.0 ? fmt::format(" ({:.0f}%)", 100 * defined) : "")).c_str());
        }
        for (const std::size_t m : pooled) {
          std::vector<double> means;
          for (const std::size_t run : methods[m])
            if (run_means[run]) means.push_back(*run_means[run]);
          const ConfidenceInterval ci = bootstrap_mean_ci(means, 0.95, 10000);
          std::printf(" %34s", means.empty() ? "-"
                                             : fmt::format("{:.3f} [{:.3f}, {:.3f}] ({})", ci.mean, ci.low, ci.high,
                                                           ci.count).c_str());
        }
        std::printf("\n");
      }
      if (summaries.size() > 1 && pooled.empty())
        std::printf("(the runs differ in more than their seed: no interval pools them)\n");
      return 0;
    };
  }});

const CommandRegistrar report_command({"report", "paper-style tables of a sweep, or its aggregates across runs x tasks",
  [](CLI::App& command) -> std::function<int()> {
    struct Options {
      std::string folder;
      std::string format = "text";
      bool aggregate = false;
      std::string out;
      std::optional<int> resamples;
      std::optional<std::int64_t> seed;
    };
    auto o = std::make_shared<Options>();
    command.add_option("folder", o->folder, "sweep folder (holding results.sqlite)")->required();
    command.add_option("--format", o->format, "text, markdown, csv or latex")
        ->check(CLI::IsMember({"text", "markdown", "csv", "latex"}));
    command.add_flag("--aggregate", o->aggregate,
                     "IQM, median, mean and optimality gap of the normalised scores, the probability of improvement "
                     "of every pair of methods and the performance profile, with stratified bootstrap intervals "
                     "(framework/experiments/aggregate_report.h)");
    command.add_option("--out", o->out,
                       "with --aggregate: also write aggregates.csv, probability_of_improvement.csv, "
                       "performance_profile.csv and sample_efficiency.csv here (scripts/plot.py aggregate DIR)");
    command.add_option("--resamples", o->resamples, "with --aggregate: bootstrap resamples of the intervals "
                                                     "(default: the report's aggregate.resamples)")
        ->check(CLI::Range(1, 10000000));
    command.add_option("--bootstrap-seed", o->seed, "with --aggregate: seed of the bootstrap (default: the report's "
                                                    "aggregate.seed)");
    return [o] {
      const fs::path store = fs::path(o->folder) / "results.sqlite";
      const auto results = read_results_store(store);
      const ReportFormat format = o->format == "markdown" ? ReportFormat::Markdown
                                  : o->format == "csv"    ? ReportFormat::Csv
                                  : o->format == "latex"  ? ReportFormat::Latex
                                                          : ReportFormat::Text;
      if (!o->aggregate) {
        if (!o->out.empty() || o->resamples || o->seed)
          throw Error("marl report: --out, --resamples and --bootstrap-seed go with --aggregate");
        std::fputs(render_report(results, format, read_report_spec(store), read_inference_costs(store)).c_str(), stdout);
        return 0;
      }
      ReportSpec spec = read_report_spec(store);
      if (o->resamples) spec.aggregate.resamples = *o->resamples;
      if (o->seed) spec.aggregate.seed = *o->seed;
      std::vector<ScoreAggregates> aggregates;
      for (const auto& score : spec.scores)
        aggregates.push_back(compute_aggregates(results, read_evaluation_curves(store, score.metric), score, spec.aggregate));
      std::fputs(render_aggregates(aggregates, spec.aggregate, format).c_str(), stdout);
      if (!o->out.empty()) write_aggregate_files(aggregates, o->out);
      return 0;
    };
  }});

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"marl: multi-agent reinforcement learning (scenarios, learners, experiments)"};
  app.require_subcommand(1);
  app.fallthrough();
  std::vector<std::string> plugins;
  app.add_option("--plugin", plugins, "load a plugin shared library first (repeatable)");
  // Plugins must be loaded before the commands run (and before `list` prints), so the command
  // line is parsed first and the chosen command runs afterwards.
  std::vector<std::pair<CLI::App*, std::function<int()>>> runners;
  for (const auto& info : commands()) {
    CLI::App* sub = app.add_subcommand(info.name, info.help);
    runners.emplace_back(sub, info.setup(*sub));
  }
  // CLI11 would answer a mistyped command with "The following arguments were not expected";
  // the first word that is not an option must name a command.
  std::vector<std::string> names;
  for (const auto& info : commands()) names.push_back(info.name);
  for (int i = 1; i < argc; ++i) {
    const std::string word = argv[i];
    if (word == "--plugin") {
      ++i;
      continue;
    }
    if (word.rfind("-", 0) == 0) continue;
    if (std::find(names.begin(), names.end(), word) != names.end()) break;
    std::string list;
    for (const auto& name : names) list += (list.empty() ? "" : ", ") + name;
    const auto guess = config::closest_match(word, names);
    std::fprintf(stderr, "marl: error: unknown command '%s'%s (commands: %s; marl --help describes them)\n",
                 word.c_str(), guess ? (", did you mean '" + *guess + "'?").c_str() : "", list.c_str());
    return 2;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& error) {
    return app.exit(error);
  }
  try {
    for (const auto& path : plugins) load_plugin(path);
    for (const auto& [sub, run] : runners)
      if (sub->parsed()) return run();
  } catch (const std::exception& error) {
    std::fprintf(stderr, "marl: error: %s\n", error.what());
    return 1;
  }
  return 0;
}

}  // namespace marl::cli
