#include "framework/experiments/sweep.h"
#include "framework/core/compute_threads.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "framework/config/loader.h"
#include "framework/config/params.h"
#include "framework/core/error.h"
#include "framework/core/folder_lock.h"
#include "framework/core/io.h"
#include "framework/core/plugin.h"
#include "framework/core/stop_signal.h"
#include "framework/experiments/report.h"
#include "framework/train/experiment.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"

namespace marl {
namespace fs = std::filesystem;
using namespace config;

namespace {

const Schema& sweep_schema() {
  static const Schema schema = {
      param_string("name", "", "sweep name; the sweep folder is <out_dir>/<name> (default: the file's stem)"),
      param_string("out_dir", "runs/sweeps", "folder of sweep folders"),
      param_string_list("configs", {}, "base configs, relative to the sweep file (one axis of the grid)"),
      param_string_list("set", {}, "--set overrides applied to every run"),
  };
  return schema;
}

// A grid value as an override: reals in their shortest exact form (-4.4, not
// -4.4000000000000004), strings quoted, anything else as TOML.
std::string override_text(const Value& value) {
  if (value.is_real()) {
    std::string text = fmt::format("{}", value.as_real());
    if (text.find_first_of(".eEn") == std::string::npos) text += ".0";  // stays a TOML float
    return text;
  }
  return value.is_string() ? "\"" + value.as_string() + "\"" : value.to_toml();
}

// A value as it appears in a run name: 4.2, -4.4, 20, proposed.
std::string short_text(const Value& value) {
  std::string text = value.is_string() ? value.as_string() : override_text(value);
  std::string out;
  for (char c : text)
    out += (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_') ? c : '_';
  return out;
}

std::string last_part(const std::string& key) {
  const auto dot = key.rfind('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

}  // namespace

Sweep load_sweep(const std::string& path, const fs::path& folder) {
  const Table tree = load_config_file(path);
  for (const auto& [key, value] : tree)
    if (key != "sweep" && key != "grid" && key != "report")
      throw Error(value.origin.describe() + ": unknown top-level key '" + key +
                  "'; a sweep file holds [sweep], [grid] and optionally [report]");
  static const Table empty;
  auto table = [&](const std::string& key) -> const Table& {
    auto found = tree.find(key);
    if (found == tree.end()) return empty;
    if (!found->second.is_table()) throw Error(found->second.origin.describe() + ": " + key + " must be a table");
    return found->second.as_table();
  };
  const Params params = validate_section("sweep", sweep_schema(), table("sweep"));
  Sweep sweep;
  sweep.name = params.get_string("name").empty() ? fs::path(path).stem().string() : params.get_string("name");
  sweep.folder = folder.empty() ? fs::path(params.get_string("out_dir")) / sweep.name : folder;
  std::vector<std::string> configs;
  for (const auto& config : params.get_string_list("configs")) {
    fs::path resolved = config;
    if (resolved.is_relative()) resolved = fs::path(path).parent_path() / resolved;
    configs.push_back(resolved.lexically_normal().string());
  }
  if (configs.empty()) params.fail("configs", "a sweep needs at least one base config");

  // The grid: flatten dotted tables ("scenario.users.count" or [grid.scenario.users] count = ...).
  std::vector<std::pair<std::string, const Value*>> axes;
  auto flatten = [&](auto&& self, const Table& t, const std::string& prefix) -> void {
    for (const auto& [key, value] : t) {
      const std::string full = prefix.empty() ? key : prefix + "." + key;
      if (value.is_table()) {
        self(self, value.as_table(), full);
      } else if (!value.is_array() || value.as_array().empty()) {
        throw Error(value.origin.describe() + ": grid." + full + ": expected a non-empty array of values");
      } else {
        axes.emplace_back(full, &value);
      }
    }
  };
  flatten(flatten, table("grid"), "");
  for (const auto& [key, value] : axes) sweep.axes.push_back(key);

  // Short names must not collide, or runs would share folders: fall back to full keys.
  std::vector<std::string> labels;
  for (const auto& [key, value] : axes) labels.push_back(last_part(key));
  if (std::set<std::string>(labels.begin(), labels.end()).size() != labels.size()) labels = sweep.axes;

  // Every combination of the axes' values for every base config; the last axis changes fastest.
  std::size_t combinations = 1;
  for (const auto& [key, value] : axes) combinations *= value->as_array().size();
  for (const auto& config : configs) {
    for (std::size_t combination = 0; combination < combinations; ++combination) {
      std::vector<std::size_t> index(axes.size());
      std::size_t rest = combination;
      for (std::size_t a = axes.size(); a-- > 0;) {
        index[a] = rest % axes[a].second->as_array().size();
        rest /= axes[a].second->as_array().size();
      }
      SweepRun run;
      run.config = config;
      run.overrides = params.get_string_list("set");
      run.name = fs::path(config).stem().string();
      for (std::size_t a = 0; a < axes.size(); ++a) {
        const Value& value = axes[a].second->as_array()[index[a]];
        run.overrides.push_back(axes[a].first + "=" + override_text(value));
        run.name += "__" + labels[a] + "=" + short_text(value);
      }
      run.run_dir = sweep.folder / "runs" / run.name;
      sweep.runs.push_back(run);
    }
  }
  // Validate every run now, so that a typo fails before hours of training.
  std::set<const ScenarioInfo*> scenarios;
  for (const auto& run : sweep.runs) {
    try {
      scenarios.insert(load_experiment(run.config, run.overrides).scenario);
    } catch (const Error& error) {
      throw Error(path + ": run " + run.name + ": " + error.what());
    }
  }
  // The scenario's declaration (where the runs share one scenario), of which a [report] table
  // replaces the keys it writes: a sweep that declares its own scores keeps the scenario's tables.
  if (scenarios.size() == 1) sweep.report = (*scenarios.begin())->report;
  if (tree.count("report")) {
    static const Schema report_schema = report_parameters().schema();
    const config::Table& written = table("report");
    const ReportSpec declared = report_parameters().make(validate_section("report", report_schema, written));
    if (written.count("tables")) sweep.report.tables = declared.tables;
    if (written.count("columns")) sweep.report.column_axes = declared.column_axes;
    if (written.count("column_unit")) sweep.report.column_unit = declared.column_unit;
    if (written.count("inference_title")) sweep.report.inference_title = declared.inference_title;
    if (written.count("scores")) sweep.report.scores = declared.scores;
    for (std::size_t k = 0; k < sweep.report.scores.size(); ++k)
      if (sweep.report.scores[k].name.empty() || sweep.report.scores[k].metric.empty())
        throw Error(fmt::format("{}: [[report.scores]] entry {} needs a name and a metric (an evaluation metric of the "
                                "runs, such as \"return\")",
                                path, k + 1));
    if (written.count("aggregate")) sweep.report.aggregate = declared.aggregate;
    if (sweep.report.tables.empty()) throw Error(path + ": [report] declares no table ([[report.tables]])");
  }
  return sweep;
}

RunStatus run_status(const fs::path& run_dir) {
  const fs::path summary = run_dir / "summary.json";
  if (fs::exists(summary)) {
    try {
      if (nlohmann::json::parse(read_text_file(summary)).value("finished", false)) return RunStatus::Finished;
    } catch (const std::exception&) {
    }
  }
  return fs::exists(run_dir / "config.toml") ? RunStatus::Started : RunStatus::Pending;
}

SweepPlan plan_sweep(const Sweep& sweep) {
  SweepPlan plan;
  fs::create_directories(sweep.folder / "runs");
  // The sweep's own files (results.*) a killed sweep was writing; each run's trainer cleans its folder.
  remove_abandoned_temporaries(sweep.folder, /*recursive=*/false);
  for (std::size_t i = 0; i < sweep.runs.size(); ++i) {
    const SweepRun& run = sweep.runs[i];
    RunStatus status = run_status(run.run_dir);
    if (status == RunStatus::Finished) {
      // A finished run counts only if it is still the experiment the sweep describes; a run
      // whose preset changed since is kept aside (not deleted) and trained again.
      const auto difference = experiment_difference(load_config_file((run.run_dir / "config.toml").string()),
                                                    load_experiment(run.config, run.overrides).resolved,
                                                    /*ignore_episodes=*/false);
      if (!difference) {
        ++plan.skipped;
        continue;
      }
      fs::path aside = run.run_dir;
      aside += ".stale";
      for (int k = 1; fs::exists(aside); ++k) aside = run.run_dir.string() + ".stale" + std::to_string(k);
      fs::rename(run.run_dir, aside);
      std::fprintf(stderr, "sweep %s: %s is out of date (%s); kept as %s and trained again\n", sweep.name.c_str(),
                   run.name.c_str(), difference->c_str(), aside.filename().string().c_str());
      ++plan.retrained;
      status = RunStatus::Pending;
    }
    plan.tasks.push_back({i, status == RunStatus::Started});
  }
  return plan;
}


namespace {

fs::path log_path(const Sweep& sweep, const SweepRun& run) { return sweep.folder / "logs" / (run.name + ".log"); }

pid_t start_child(const SweepRun& run, const fs::path& log_file, const SweepOptions& options, int threads, bool resume) {
  // The sweep's plugins (`marl --plugin P sweep`) go to every run, which records them.
  std::vector<std::string> arguments = {options.marl_binary};
  for (const LoadedPlugin& plugin : loaded_plugins()) {
    arguments.push_back("--plugin");
    arguments.push_back(plugin.path);
  }
  for (const std::string& argument : {std::string("train"), run.config, std::string("--out"), run.run_dir.string()})
    arguments.push_back(argument);
  for (const auto& set : run.overrides) {
    arguments.push_back("--set");
    arguments.push_back(set);
  }
  arguments.push_back("--set");
  arguments.push_back("trainer.progress=\"lines\"");
  arguments.push_back("--set");
  arguments.push_back("trainer.threads=" + std::to_string(threads));
  if (resume) arguments.push_back("--resume");
  fs::create_directories(log_file.parent_path());
  const std::string log = log_file.string();
  std::vector<char*> argv;
  for (auto& argument : arguments) argv.push_back(argument.data());
  argv.push_back(nullptr);
  const pid_t parent = ::getpid();
  const pid_t pid = ::fork();
  if (pid < 0) throw Error("sweep: cannot start a child process for " + run.name + ": " + std::strerror(errno));
  if (pid == 0) {
    // Die with the sweep (or MPI rank): an orphan would go on writing a run folder that the
    // next sweep resumes at the same time. The parent may have died before prctl took effect.
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    if (::getppid() != parent) ::_exit(128 + SIGKILL);
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, STDOUT_FILENO);
      ::dup2(fd, STDERR_FILENO);
      ::close(fd);
    }
    const int null = ::open("/dev/null", O_RDONLY);
    if (null >= 0) {
      ::dup2(null, STDIN_FILENO);
      ::close(null);
    }
    // Leave the parent's other descriptors (an MPI rank's sockets to its launcher) behind.
    ::close_range(3, ~0U, 0);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

// The line of a failed run's log that says why: its last "error" line, else its last line.
std::string last_error_line(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last, last_error;
  while (std::getline(in, line)) {
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    last = line;
    if (line.find("error") != std::string::npos || line.find("Error") != std::string::npos) last_error = line;
  }
  std::string chosen = last_error.empty() ? last : last_error;
  if (chosen.size() > 400) chosen = chosen.substr(0, 400) + "...";
  return chosen;
}

int non_negative_environment_number(const char* name) {
  const char* text = std::getenv(name);
  if (text == nullptr || *text == '\0') return -1;
  char* end = nullptr;
  const long value = std::strtol(text, &end, 10);
  return (*end == '\0' && value >= 0 && value < (1L << 30)) ? static_cast<int>(value) : -1;
}

}  // namespace

SweepRunPool::SweepRunPool(const Sweep& sweep, const SweepOptions& options) : sweep_(sweep), options_(options) {
  jobs_ = std::max(1, options.jobs);
  const int cores = options.cores > 0 ? options.cores : usable_cores();
  threads_ = std::max(1, cores / jobs_);
}

void SweepRunPool::start(const SweepTask& task) {
  const SweepRun& run = sweep_.runs.at(task.run);
  const pid_t pid = start_child(run, log_path(sweep_, run), options_, threads_, task.resume);
  running_[pid] = task.run;
  // After a stop request (an MPI rank still handed runs by its coordinator): stopped at once,
  // resumable like the others.
  if (forwarded_ != 0) ::kill(pid, forwarded_);
}

void SweepRunPool::forward_stop_request() {
  const int signal_number = stop_requested();
  if (signal_number == 0 || forwarded_ == signal_number) return;
  forwarded_ = signal_number;
  // A terminal's Ctrl-C reaches the children too (one process group); a scheduler's SIGTERM
  // reaches this process only. A second copy of the signal would kill a child at once.
  for (const auto& [pid, run] : running_) ::kill(pid, signal_number);
}

std::optional<SweepTaskResult> SweepRunPool::wait(bool block) {
  while (!running_.empty()) {
    forward_stop_request();
    int status = 0;
    // Polled, so that a stop request is forwarded while the children run.
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid == 0 && block) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      continue;
    }
    if (pid == 0) return std::nullopt;  // none has ended yet
    if (pid < 0) {
      if (errno == EINTR) continue;
      throw Error(std::string("sweep: waiting for the training processes failed: ") + std::strerror(errno));
    }
    const auto found = running_.find(pid);
    if (found == running_.end()) continue;  // not one of ours
    SweepTaskResult result;
    result.run = found->second;
    running_.erase(found);
    const SweepRun& run = sweep_.runs[result.run];
    result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    result.finished = result.exit_code == 0 && run_status(run.run_dir) == RunStatus::Finished;
    result.interrupted = forwarded_ != 0 && result.exit_code == 128 + forwarded_;
    if (!result.finished) {
      result.error = WIFSIGNALED(status) ? fmt::format("killed by signal {} ({})", WTERMSIG(status), ::strsignal(WTERMSIG(status)))
                                         : last_error_line(log_path(sweep_, run));
      if (result.exit_code == 0 && result.error.empty()) result.error = "exited without finishing the run";
    }
    return result;
  }
  return std::nullopt;
}

void note_task_result(SweepOutcome& outcome, const Sweep& sweep, const SweepTaskResult& result, int rank) {
  const SweepRun& run = sweep.runs.at(result.run);
  const std::string where = rank >= 0 ? fmt::format("rank {}: ", rank) : "";
  if (result.interrupted) {
    ++outcome.interrupted;
    std::fprintf(stderr, "sweep %s: %sstopped %s (resumable)\n", sweep.name.c_str(), where.c_str(), run.name.c_str());
    return;
  }
  if (result.finished) {
    ++outcome.completed;
    const std::size_t slot = static_cast<std::size_t>(std::max(rank, 0));
    if (outcome.completed_per_rank.size() <= slot) outcome.completed_per_rank.resize(slot + 1, 0);
    ++outcome.completed_per_rank[slot];
    std::fprintf(stderr, "sweep %s: %sfinished %s\n", sweep.name.c_str(), where.c_str(), run.name.c_str());
    return;
  }
  ++outcome.failed;
  outcome.failures.push_back(fmt::format("{}{}: exit code {}{}{} (see {})", run.name,
                                         rank >= 0 ? fmt::format(" (rank {})", rank) : "", result.exit_code,
                                         result.error.empty() ? "" : ": ", result.error, log_path(sweep, run).string()));
  std::fprintf(stderr, "sweep %s: %sFAILED %s (exit code %d)\n", sweep.name.c_str(), where.c_str(), run.name.c_str(),
               result.exit_code);
}

SweepOutcome run_sweep(const Sweep& sweep, const SweepOptions& options) {
  // One sweep per folder at a time (each run's trainer also locks its own run folder).
  const FolderLock lock(sweep.folder, "a sweep (marl sweep)");
  SweepOutcome outcome;
  const SweepPlan plan = plan_sweep(sweep);
  outcome.skipped = plan.skipped;
  outcome.retrained = plan.retrained;
  SweepRunPool pool(sweep, options);
  for (const SweepTask& task : plan.tasks) {
    while (pool.full()) note_task_result(outcome, sweep, *pool.wait(/*block=*/true));
    if (stop_requested() != 0) break;  // start nothing more; the running ones stop resumably
    std::fprintf(stderr, "sweep %s: %s %s\n", sweep.name.c_str(), task.resume ? "resuming" : "starting",
                 sweep.runs[task.run].name.c_str());
    pool.start(task);
  }
  while (!pool.idle())
    if (auto result = pool.wait(/*block=*/true)) note_task_result(outcome, sweep, *result);
  outcome.stop_signal = stop_requested();
  return outcome;
}

int mpi_ranks_from_environment() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE"})
    if (const int ranks = non_negative_environment_number(name); ranks >= 1) return ranks;
  return 1;
}

int mpi_rank_from_environment() {
  for (const char* name : {"OMPI_COMM_WORLD_RANK", "PMI_RANK"})
    if (const int rank = non_negative_environment_number(name); rank >= 0) return rank;
  return 0;
}

bool sweep_mpi_available() {
#ifdef MARL_HAVE_MPI
  return true;
#else
  return false;
#endif
}

int collect_sweep_results(const Sweep& sweep) {
  TableFile table({"run", "config"});
  int rows = 0;
  for (const auto& run : sweep.runs) {
    if (run_status(run.run_dir) != RunStatus::Finished) continue;
    const auto summary = nlohmann::json::parse(read_text_file(run.run_dir / "summary.json"));
    std::map<std::string, double> numbers;
    TableFile::Row text = {{"run", run.name}, {"config", run.config}, {"algorithm", summary.value("algorithm", "")}};
    for (std::size_t a = 0; a < sweep.axes.size(); ++a) {
      const std::string& assignment = run.overrides[run.overrides.size() - sweep.axes.size() + a];
      text[sweep.axes[a]] = assignment.substr(assignment.find('=') + 1);
    }
    for (const auto& [metric, stats] : summary["final_eval"].items())
      for (const char* statistic : {"mean", "ci95_low", "ci95_high"})
        if (stats.contains(statistic) && !stats[statistic].is_null())
          numbers[metric + "_" + statistic] = stats[statistic].get<double>();
    numbers["wall_s"] = summary.value("wall_s", 0.0);
    table.add_row(numbers, text);
    ++rows;
  }
  table.write(sweep.folder / "results.csv");
  return rows;
}

}  // namespace marl
