#include "framework/train/sweep.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <fcntl.h>
#include <fmt/format.h>
#include <map>
#include <set>
#include <nlohmann/json.hpp>
#include <thread>

#include "framework/config/loader.h"
#include "framework/config/params.h"
#include "framework/core/error.h"
#include "framework/core/io.h"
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

Sweep load_sweep(const std::string& path) {
  const Table tree = load_config_file(path);
  for (const auto& [key, value] : tree)
    if (key != "sweep" && key != "grid")
      throw Error(value.origin.describe() + ": unknown top-level key '" + key + "'; a sweep file holds [sweep] and [grid]");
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
  sweep.folder = fs::path(params.get_string("out_dir")) / sweep.name;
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
  for (const auto& run : sweep.runs) {
    try {
      load_experiment(run.config, run.overrides);
    } catch (const Error& error) {
      throw Error(path + ": run " + run.name + ": " + error.what());
    }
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

namespace {

fs::path log_path(const Sweep& sweep, const SweepRun& run) { return sweep.folder / "logs" / (run.name + ".log"); }

pid_t start_child(const SweepRun& run, const fs::path& log_file, const SweepOptions& options, int threads, bool resume) {
  std::vector<std::string> arguments = {options.marl_binary, "train", run.config, "--out", run.run_dir.string()};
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
  const pid_t pid = ::fork();
  if (pid < 0) throw Error("sweep: cannot start a child process for " + run.name);
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, STDOUT_FILENO);
      ::dup2(fd, STDERR_FILENO);
      ::close(fd);
    }
    std::vector<char*> argv;
    for (auto& argument : arguments) argv.push_back(argument.data());
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  return pid;
}

}  // namespace

SweepOutcome run_sweep(const Sweep& sweep, const SweepOptions& options) {
  SweepOutcome outcome;
  fs::create_directories(sweep.folder / "runs");
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int jobs = std::max(1, options.jobs);
  const int threads = std::max(1, cores / jobs);
  std::map<pid_t, const SweepRun*> running;
  auto wait_one = [&] {
    int status = 0;
    const pid_t pid = ::waitpid(-1, &status, 0);
    if (pid < 0) return;
    const SweepRun* run = running.at(pid);
    running.erase(pid);
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    if (code == 0 && run_status(run->run_dir) == RunStatus::Finished) {
      ++outcome.completed;
      std::fprintf(stderr, "sweep %s: finished %s\n", sweep.name.c_str(), run->name.c_str());
    } else {
      ++outcome.failed;
      outcome.failures.push_back(fmt::format("{}: exit code {} (see {})", run->name, code, log_path(sweep, *run).string()));
      std::fprintf(stderr, "sweep %s: FAILED %s (exit code %d)\n", sweep.name.c_str(), run->name.c_str(), code);
    }
  };
  for (std::size_t i = 0; i < sweep.runs.size(); ++i) {
    if (static_cast<int>(i % static_cast<std::size_t>(options.shard_count)) != options.shard_index) continue;
    const SweepRun& run = sweep.runs[i];
    RunStatus status = run_status(run.run_dir);
    if (status == RunStatus::Finished) {
      // A finished run counts only if it is still the experiment the sweep describes; a run
      // whose preset changed since is kept aside (not deleted) and trained again.
      const auto difference = experiment_difference(load_config_file((run.run_dir / "config.toml").string()),
                                                    load_experiment(run.config, run.overrides).resolved,
                                                    /*ignore_episodes=*/false);
      if (!difference) {
        ++outcome.skipped;
        continue;
      }
      fs::path aside = run.run_dir;
      aside += ".stale";
      for (int k = 1; fs::exists(aside); ++k) aside = run.run_dir.string() + ".stale" + std::to_string(k);
      fs::rename(run.run_dir, aside);
      std::fprintf(stderr, "sweep %s: %s is out of date (%s); kept as %s and trained again\n", sweep.name.c_str(),
                   run.name.c_str(), difference->c_str(), aside.filename().string().c_str());
      ++outcome.retrained;
      status = RunStatus::Pending;
    }
    while (static_cast<int>(running.size()) >= jobs) wait_one();
    std::fprintf(stderr, "sweep %s: %s %s\n", sweep.name.c_str(), status == RunStatus::Started ? "resuming" : "starting",
                 run.name.c_str());
    running[start_child(run, log_path(sweep, run), options, threads, status == RunStatus::Started)] = &run;
  }
  while (!running.empty()) wait_one();
  return outcome;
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
