// Sweeps: grid expansion, validation before any run, skipping finished runs, resuming started
// ones, and a killed sweep that loses no finished run.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "framework/core/folder_lock.h"
#include "framework/core/io.h"
#include "framework/experiments/sweep.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using marl::testing::error_of;
using marl::testing::TempDir;

std::string sweep_text(const fs::path& out, int episodes) {
  const std::string climbing = fs::absolute("configs/matrix_game/climbing.toml").string();
  return "[sweep]\nname = \"s\"\nout_dir = \"" + out.string() + "\"\nconfigs = [\"" + climbing +
         "\"]\nset = [\"trainer.episodes=" + std::to_string(episodes) +
         "\", \"trainer.eval_every=50\", \"trainer.checkpoint_every=50\"]\n"
         "[grid]\n\"scenario.noise_std\" = [0.0, 1.0]\n\"run.seed\" = [1, 2, 3]\n";
}

SweepOptions options_with(int jobs) {
  SweepOptions options;
  options.jobs = jobs;
  options.marl_binary = MARL_BINARY_PATH;
  return options;
}

TEST(Sweep, ExpandsTheGridAndNamesRuns) {
  TempDir dir;
  const Sweep sweep = load_sweep(dir.write("s.toml", sweep_text(dir.path() / "out", 10)).string());
  ASSERT_EQ(sweep.runs.size(), 6u);
  EXPECT_EQ(sweep.axes, (std::vector<std::string>{"run.seed", "scenario.noise_std"}));
  EXPECT_EQ(sweep.runs[0].name, "climbing__seed=1__noise_std=0.0");
  EXPECT_EQ(sweep.runs[5].name, "climbing__seed=3__noise_std=1.0");
  EXPECT_THAT(sweep.runs[5].overrides, ::testing::Contains("run.seed=3"));
  EXPECT_EQ(sweep.runs[5].run_dir, dir.path() / "out" / "s" / "runs" / "climbing__seed=3__noise_std=1.0");
}

TEST(Sweep, EveryRunIsValidatedFirst) {
  TempDir dir;
  std::string text = sweep_text(dir.path() / "out", 10);
  text += "\"scenario.steps\" = [1, 0]\n";
  const std::string message = error_of([&] { load_sweep(dir.write("s.toml", text).string()); });
  EXPECT_THAT(message, HasSubstr("run climbing__seed=1__noise_std=0.0__steps=0"));
  EXPECT_THAT(message, HasSubstr("scenario.steps: expected an integer in [1, 100000], got 0"));
  EXPECT_THAT(error_of([&] { load_sweep(dir.write("t.toml", "[sweep]\nconfig = []\n").string()); }),
              HasSubstr("did you mean 'sweep.configs'"));
  EXPECT_THAT(error_of([&] { load_sweep(dir.write("u.toml", "[sweep]\nconfigs = [\"x.toml\"]\n[grid]\n\"run.seed\" = 3\n").string()); }),
              HasSubstr("grid.run.seed: expected a non-empty array"));
}

TEST(Sweep, SkipsFinishedRunsAndResumesStartedOnes) {
  TempDir dir;
  const Sweep sweep = load_sweep(dir.write("s.toml", sweep_text(dir.path() / "out", 120)).string());
  SweepOutcome first = run_sweep(sweep, options_with(2));
  EXPECT_EQ(first.completed, 6);
  EXPECT_EQ(first.failed, 0) << (first.failures.empty() ? "" : first.failures[0]);
  EXPECT_EQ(collect_sweep_results(sweep), 6);
  const fs::path victim = sweep.runs[2].run_dir;
  const std::string train_before = read_text_file(victim / "train.csv");
  // Make one run look interrupted after its checkpoint at episode 100.
  fs::remove(victim / "summary.json");
  fs::remove(victim / "checkpoints" / "episode_000000120.ckpt");
  EXPECT_EQ(run_status(victim), RunStatus::Started);
  SweepOutcome second = run_sweep(sweep, options_with(2));
  EXPECT_EQ(second.skipped, 5);
  EXPECT_EQ(second.completed, 1);
  EXPECT_EQ(run_status(victim), RunStatus::Finished);
  // The resumed run's numbers are those of the uninterrupted one (wall-clock column aside).
  auto strip_wall = [](const std::string& csv) {
    std::string out;
    std::istringstream in(csv);
    for (std::string line; std::getline(in, line);) out += line.substr(0, line.rfind(',')) + "\n";
    return out;
  };
  EXPECT_EQ(strip_wall(read_text_file(victim / "train.csv")), strip_wall(train_before));
}

TEST(Sweep, AKilledSweepLosesNoFinishedRun) {
  TempDir dir;
  const auto file = dir.write("s.toml", sweep_text(dir.path() / "out", 4000));
  const Sweep sweep = load_sweep(file.string());
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setpgid(0, 0);  // its own process group, so that the kill takes its children too
    ::execl(MARL_BINARY_PATH, MARL_BINARY_PATH, "sweep", file.c_str(), "--jobs", "1", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::setpgid(pid, pid);
  // Wait (at most 60 s) until the first run has finished and the second has started.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline &&
         !(run_status(sweep.runs[0].run_dir) == RunStatus::Finished && fs::exists(sweep.runs[1].run_dir / "config.toml")))
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ::kill(-pid, SIGKILL);
  ::waitpid(pid, nullptr, 0);
  ASSERT_EQ(run_status(sweep.runs[0].run_dir), RunStatus::Finished);
  const std::string finished_train = read_text_file(sweep.runs[0].run_dir / "train.csv");
  // Continuing the sweep keeps the finished run as it was and completes the rest.
  const SweepOutcome rest = run_sweep(sweep, options_with(2));
  EXPECT_EQ(rest.failed, 0) << (rest.failures.empty() ? "" : rest.failures[0]);
  EXPECT_EQ(rest.skipped, 1);
  EXPECT_EQ(rest.completed, 5);
  EXPECT_EQ(read_text_file(sweep.runs[0].run_dir / "train.csv"), finished_train);
  for (const auto& run : sweep.runs) EXPECT_EQ(run_status(run.run_dir), RunStatus::Finished) << run.name;
}

// SIGTERM to the sweep alone (a scheduler's, not a terminal's Ctrl-C, which reaches the whole
// process group): the sweep forwards it to its training children, which checkpoint and stop;
// it starts nothing more and exits with 143; the same sweep then finishes every run, the
// stopped ones resumed, not retrained.
TEST(Sweep, ASigtermIsForwardedToEveryRunAndTheSameSweepFinishesThem) {
  TempDir dir;
  const auto file = dir.write("s.toml", sweep_text(dir.path() / "out", 20000));
  const Sweep sweep = load_sweep(file.string());
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::setpgid(0, 0);
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::dup2(null, 2);
    ::execl(MARL_BINARY_PATH, MARL_BINARY_PATH, "sweep", file.c_str(), "--jobs", "2", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::setpgid(pid, pid);
  // Both running runs have a checkpoint (at most 60 s).
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  const auto checkpointed = [&](const SweepRun& run) {
    return fs::is_directory(run.run_dir / "checkpoints") && !fs::is_empty(run.run_dir / "checkpoints");
  };
  while (std::chrono::steady_clock::now() < deadline && !(checkpointed(sweep.runs[0]) && checkpointed(sweep.runs[1])))
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ::kill(pid, SIGTERM);  // the sweep process only
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 128 + SIGTERM);
  int stopped = 0, untouched = 0;
  for (const auto& run : sweep.runs) {
    if (!fs::exists(run.run_dir / "config.toml")) {
      ++untouched;
      continue;
    }
    const auto summary = nlohmann::json::parse(read_text_file(run.run_dir / "summary.json"));
    EXPECT_FALSE(summary["finished"].get<bool>()) << run.name;
    EXPECT_EQ(run_status(run.run_dir), RunStatus::Started) << run.name;
    ++stopped;
  }
  EXPECT_EQ(stopped, 2) << "the two running runs stop with a checkpoint";
  EXPECT_EQ(untouched, 4) << "nothing more is started after the signal";
  const SweepOutcome rest = run_sweep(sweep, options_with(2));
  EXPECT_EQ(rest.failed, 0) << (rest.failures.empty() ? "" : rest.failures[0]);
  EXPECT_EQ(rest.completed, 6);
  for (const auto& run : sweep.runs) EXPECT_EQ(run_status(run.run_dir), RunStatus::Finished) << run.name;
}

// `marl sweep ... 2>&1`: its exit status and output.
std::pair<int, std::string> marl_sweep(const std::string& arguments) {
  std::string output;
  FILE* pipe = ::popen((std::string(MARL_BINARY_PATH) + " sweep " + arguments + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return {-1, "popen failed"};
  char buffer[4096];
  while (std::fgets(buffer, sizeof(buffer), pipe)) output += buffer;
  const int status = ::pclose(pipe);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, output};
}

// `marl sweep --out DIR`, as `marl train --out`: DIR is the sweep folder (runs/, logs/, the
// results), in place of the file's <out_dir>/<name>; the same command continues it, --dry-run
// lists it, and a --out that cannot be a folder is refused naming the flag.
TEST(Sweep, OutChoosesTheSweepFolder) {
  TempDir dir;
  const auto file = dir.write("s.toml", sweep_text(dir.path() / "default", 120));
  const fs::path chosen = dir.path() / "chosen";
  const std::string command = file.string() + " --out " + chosen.string() + " --jobs 2";
  const auto [code, output] = marl_sweep(command);
  ASSERT_EQ(code, 0) << output;
  EXPECT_THAT(output, HasSubstr("6 run(s) trained, 0 already finished, 0 failed; 6 result row(s) in " +
                                (chosen / "results.csv").string()));
  for (const char* name : {"results.csv", "results.sqlite", "marl_eval.json", "logs/climbing__seed=2__noise_std=1.0.log"})
    EXPECT_TRUE(fs::exists(chosen / name)) << name;
  EXPECT_EQ(run_status(chosen / "runs" / "climbing__seed=3__noise_std=1.0"), RunStatus::Finished);
  EXPECT_FALSE(fs::exists(dir.path() / "default")) << "the file's out_dir is not used";

  const auto [listed_code, listed] = marl_sweep(file.string() + " --out " + chosen.string() + " --dry-run");
  ASSERT_EQ(listed_code, 0) << listed;
  EXPECT_THAT(listed, HasSubstr("finished  climbing__seed=1__noise_std=0.0"));
  EXPECT_THAT(listed, HasSubstr("6 runs in " + chosen.string()));
  const auto [again_code, again] = marl_sweep(command);
  ASSERT_EQ(again_code, 0) << again;
  EXPECT_THAT(again, HasSubstr("0 run(s) trained, 6 already finished, 0 failed"));
  // Without --out, the file's folder, where nothing has run yet.
  const auto [plain_code, plain] = marl_sweep(file.string() + " --dry-run");
  EXPECT_EQ(plain_code, 0) << plain;
  EXPECT_THAT(plain, HasSubstr("pending   climbing__seed=1__noise_std=0.0")) << plain;
  EXPECT_THAT(plain, HasSubstr("6 runs in " + (dir.path() / "default" / "s").string()));

  const auto [empty_code, empty] = marl_sweep(file.string() + " --out ''");
  EXPECT_EQ(empty_code, 1);
  EXPECT_THAT(empty, HasSubstr("marl sweep --out: expected a folder for the sweep"));
  const auto [file_code, not_folder] = marl_sweep(file.string() + " --out " + file.string());
  EXPECT_EQ(file_code, 1);
  EXPECT_THAT(not_folder, HasSubstr("marl sweep --out " + file.string() + ": exists and is not a folder"));
}

// Two sweeps of one folder at a time are refused, naming the holder.
TEST(Sweep, ASecondSweepOfTheSameFolderIsRefused) {
  TempDir dir;
  const Sweep sweep = load_sweep(dir.write("s.toml", sweep_text(dir.path() / "out", 10)).string());
  const FolderLock holder(sweep.folder, "a sweep (marl sweep)");
  EXPECT_THAT(error_of([&] { run_sweep(sweep, options_with(1)); }),
              HasSubstr(sweep.folder.string() + " is in use: a sweep (marl sweep) by PID " + std::to_string(::getpid())));
}

}  // namespace
}  // namespace marl

#include <sqlite3.h>

#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "framework/core/registry.h"
#include "framework/experiments/marl_eval_export.h"
#include "framework/experiments/report.h"
#include "framework/experiments/results_store.h"

namespace marl {
namespace {

TEST(ResultsStore, HoldsEveryFinishedRunAndFeedsTheReport) {
  TempDir dir;
  const std::string climbing = std::filesystem::absolute("configs/matrix_game/climbing.toml").string();
  const std::string penalty = std::filesystem::absolute("configs/matrix_game/penalty.toml").string();
  const auto file = dir.write("s.toml", "[sweep]\nname = \"r\"\nout_dir = \"" + (dir.path() / "out").string() +
                                            "\"\nconfigs = [\"" + climbing + "\", \"" + penalty +
                                            "\"]\nset = [\"trainer.episodes=20\", \"trainer.eval_episodes=3\"]\n"
                                            "[grid]\n\"scenario.noise_std\" = [0.0, 0.5]\n");
  const Sweep sweep = load_sweep(file.string());
  SweepOptions options;
  options.jobs = 2;
  options.marl_binary = MARL_BINARY_PATH;
  ASSERT_EQ(run_sweep(sweep, options).completed, 4);
  EXPECT_EQ(write_results_store(sweep), 4);

  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2((sweep.folder / "results.sqlite").c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  auto count = [&](const char* sql) {
    sqlite3_stmt* statement = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql, -1, &statement, nullptr), SQLITE_OK) << sql;
    EXPECT_EQ(sqlite3_step(statement), SQLITE_ROW);
    const auto value = sqlite3_column_int64(statement, 0);
    sqlite3_finalize(statement);
    return value;
  };
  EXPECT_EQ(count("SELECT COUNT(*) FROM runs WHERE algorithm = 'random' AND scenario = 'matrix_game'"), 4);
  EXPECT_EQ(count("SELECT COUNT(*) FROM grid WHERE key = 'scenario.noise_std' AND value = '0.5'"), 2);
  EXPECT_EQ(count("SELECT COUNT(*) FROM final_metrics WHERE metric = 'return'"), 4);
  // One evaluation (at the end) of 3 episodes per run, with these metrics per episode.
  EXPECT_EQ(count("SELECT COUNT(DISTINCT run || eval_episode) FROM eval_episodes"), 12);
  sqlite3_close(db);

  const auto results = read_results_store(sweep.folder / "results.sqlite");
  const ReportSpec spec = read_report_spec(sweep.folder / "results.sqlite");
  const std::string text = render_report(results, ReportFormat::Text, spec);
  EXPECT_THAT(text, HasSubstr("Final greedy return"));
  // Rows are the base config with the grid values other than the seed; one run per cell here.
  EXPECT_THAT(text, HasSubstr("climbing noise_std=0.5"));
  EXPECT_THAT(text, HasSubstr("(n=1)"));
  const std::string markdown = render_report(results, ReportFormat::Markdown, spec);
  EXPECT_THAT(markdown, HasSubstr("| algorithm "));
  EXPECT_THAT(markdown, HasSubstr("| penalty noise_std=0.0 "));
  EXPECT_THAT(render_report(results, ReportFormat::Csv, spec), HasSubstr("algorithm,return"));

  // The marl-eval export: env -> task -> algorithm -> run -> step_k / absolute_metrics.
  EXPECT_EQ(write_marl_eval_json(sweep), 4);
  const auto exported = nlohmann::json::parse(read_text_file(sweep.folder / "marl_eval.json"));
  ASSERT_TRUE(exported.contains("matrix_game")) << exported.dump().substr(0, 300);
  // climbing and penalty train the same learner (random) on other payoffs: they are tasks, and
  // the algorithm is the learner's name.
  ASSERT_TRUE(exported["matrix_game"].contains("penalty,scenario.noise_std=0.5")) << exported["matrix_game"].dump().substr(0, 300);
  EXPECT_EQ(exported["matrix_game"].size(), 4u);
  const auto& run = exported["matrix_game"]["penalty,scenario.noise_std=0.5"]["random"]["run_1"];
  ASSERT_TRUE(run.contains("step_0"));
  EXPECT_EQ(run["step_0"]["step_count"], 20);
  EXPECT_EQ(run["step_0"]["return"].size(), 3u);
  // The absolute metric: the best (here the only) evaluation's policy on 10 x 3 episodes, the
  // first 3 on the evaluation's own seeds.
  ASSERT_EQ(run["absolute_metrics"]["return"].size(), 30u);
  for (int i = 0; i < 3; ++i) EXPECT_EQ(run["absolute_metrics"]["return"][i], run["step_0"]["return"][i]) << i;

  // The store is replaced atomically: a rewrite that fails midway (the third run's eval.csv
  // now holds a value that is no number) names the file and leaves the previous store whole.
  const fs::path broken = sweep.runs[2].run_dir / "eval.csv";
  std::string csv = read_text_file(broken);
  csv.replace(csv.rfind(',') + 1, std::string::npos, "oops\n");
  write_file_atomically(broken, csv);
  EXPECT_THAT(error_of([&] { write_results_store(sweep); }),
              ::testing::AllOf(HasSubstr(broken.string()), HasSubstr("expected a number, got 'oops'")));
  EXPECT_EQ(read_results_store(sweep.folder / "results.sqlite").size(), results.size());
  for (const auto& entry : fs::directory_iterator(sweep.folder))
    EXPECT_THAT(entry.path().filename().string(), ::testing::Not(HasSubstr(".tmp."))) << "a temporary was left behind";
}

}  // namespace
}  // namespace marl

namespace marl {
namespace {

// The task and algorithm names of a marl_eval.json: env -> task -> algorithm -> runs.
std::map<std::string, std::set<std::string>> algorithms_by_task(const nlohmann::json& exported, const std::string& env) {
  std::map<std::string, std::set<std::string>> names;
  for (const auto& [task, algorithms] : exported.at(env).items())
    for (const auto& [algorithm, runs] : algorithms.items()) names[task].insert(algorithm);
  return names;
}

// A grid over algo.* keys gives marl_eval.json algorithms, one per value; the grid's other keys
// give tasks. Base configs that are other methods (here another learner) are algorithms, named
// by their stems, with the algo.* values after them.
TEST(MarlEvalExport, GridValuesOfAlgoKeysNameAlgorithmsAndTheOtherKeysTasks) {
  TempDir dir;
  const std::string climbing = fs::absolute("configs/matrix_game/climbing.toml").string();
  const auto file = dir.write("s.toml", "[sweep]\nname = \"e\"\nout_dir = \"" + (dir.path() / "out").string() +
                                            "\"\nconfigs = [\"" + climbing +
                                            "\"]\nset = [\"trainer.episodes=20\", \"trainer.eval_episodes=2\"]\n"
                                            "[grid]\n\"algo.name\" = [\"dqn\", \"random\"]\n\"scenario.noise_std\" = [0.0, 0.5]\n");
  const Sweep sweep = load_sweep(file.string());
  SweepOptions options;
  options.jobs = 2;
  options.marl_binary = MARL_BINARY_PATH;
  const SweepOutcome outcome = run_sweep(sweep, options);
  ASSERT_EQ(outcome.completed, 4) << (outcome.failures.empty() ? "" : outcome.failures[0]);
  EXPECT_EQ(write_marl_eval_json(sweep), 4);
  const auto exported = nlohmann::json::parse(read_text_file(sweep.folder / "marl_eval.json"));
  const std::map<std::string, std::set<std::string>> expected = {{"scenario.noise_std=0.0", {"dqn", "random"}},
                                                                 {"scenario.noise_std=0.5", {"dqn", "random"}}};
  EXPECT_EQ(algorithms_by_task(exported, "matrix_game"), expected) << exported.dump().substr(0, 400);
  const auto& dqn = exported["matrix_game"]["scenario.noise_std=0.5"]["dqn"]["run_1"];
  EXPECT_EQ(dqn["step_0"]["step_count"], 20);
  EXPECT_EQ(dqn["absolute_metrics"]["return"].size(), 20u);

  // Two base configs that are two methods of one learner (DQN and Double DQN on the penalty
  // game): "dqn" would name both, so their stems name the algorithms, the algo.* values after them.
  const std::string penalty_dqn = fs::absolute("configs/tests/penalty_dqn.toml").string();
  const auto double_dqn = dir.write("double_dqn.toml", "extends = \"" + penalty_dqn + "\"\n[algo]\ntarget = \"double\"\n");
  const auto methods = dir.write(
      "m.toml", "[sweep]\nname = \"m\"\nout_dir = \"" + (dir.path() / "out").string() + "\"\nconfigs = [\"" + penalty_dqn +
                    "\", \"" + double_dqn.string() + "\"]\nset = [\"trainer.episodes=20\", \"trainer.eval_episodes=2\"]\n"
                    "[grid]\n\"algo.learning_rate\" = [0.01]\n\"run.seed\" = [1, 2]\n");
  const Sweep by_config = load_sweep(methods.string());
  ASSERT_EQ(run_sweep(by_config, options).completed, 4);
  EXPECT_EQ(write_marl_eval_json(by_config), 4);
  const auto exported_methods = nlohmann::json::parse(read_text_file(by_config.folder / "marl_eval.json"));
  const std::map<std::string, std::set<std::string>> expected_methods = {
      {"default", {"double_dqn,algo.learning_rate=0.01", "penalty_dqn,algo.learning_rate=0.01"}}};
  EXPECT_EQ(algorithms_by_task(exported_methods, "matrix_game"), expected_methods) << exported_methods.dump().substr(0, 400);
  EXPECT_EQ(exported_methods["matrix_game"]["default"]["double_dqn,algo.learning_rate=0.01"].size(), 2u);  // run_1, run_2
}

TEST(Sweep, AFinishedRunWhosePresetChangedIsKeptAsideAndRetrained) {
  TempDir dir;
  const std::string climbing = std::filesystem::absolute("configs/matrix_game/climbing.toml").string();
  const auto preset = dir.write("preset.toml", "extends = \"" + climbing + "\"\n[trainer]\nepisodes = 20\n");
  const auto file = dir.write("s.toml", "[sweep]\nname = \"st\"\nout_dir = \"" + (dir.path() / "out").string() +
                                            "\"\nconfigs = [\"" + preset.string() + "\"]\n[grid]\n\"run.seed\" = [1, 2]\n");
  SweepOptions options;
  options.marl_binary = MARL_BINARY_PATH;
  ASSERT_EQ(run_sweep(load_sweep(file.string()), options).completed, 2);
  // Unchanged: both are skipped.
  EXPECT_EQ(run_sweep(load_sweep(file.string()), options).skipped, 2);
  // The preset changes: both are out of date, kept aside, and trained again.
  dir.write("preset.toml", "extends = \"" + climbing + "\"\n[trainer]\nepisodes = 20\n[scenario]\nnoise_std = 0.5\n");
  const Sweep changed = load_sweep(file.string());
  const SweepOutcome outcome = run_sweep(changed, options);
  EXPECT_EQ(outcome.retrained, 2);
  EXPECT_EQ(outcome.completed, 2);
  for (const auto& run : changed.runs) {
    EXPECT_EQ(run_status(run.run_dir), RunStatus::Finished);
    EXPECT_TRUE(std::filesystem::exists(run.run_dir.string() + ".stale")) << run.name;
  }
}

}  // namespace
}  // namespace marl

namespace marl {
namespace {

// A cell of several training seeds shows their mean with its 95% bootstrap interval; the
// interval holds the mean and lies within the runs' range. CSV quotes such cells.
TEST(Report, CellsOfSeveralSeedsCarryTheirBootstrapInterval) {
  auto result = [](const std::string& run, const std::string& seed, double connection_ratio) {
    StoredResult r;
    r.run = run;
    r.config = "proposed_cpu";
    r.algorithm = "dqn";
    r.grid = {{"run.seed", seed}, {"scenario.channel.sinr_threshold_db", "-4.4"}};
    r.metric = "connection_ratio";
    r.mean = connection_ratio;
    return r;
  };
  const std::vector<StoredResult> results = {result("a", "1", 0.80), result("b", "2", 0.90), result("c", "3", 1.00),
                                             result("d", "4", 1.00)};
  // uavbs declares the paper's tables, one column per SINR threshold.
  const ReportSpec& spec = registries().scenarios.get("uavbs").report;
  const std::string text = render_report(results, ReportFormat::Text, spec);
  // Mean 92.5%; every resampled mean lies in [80, 100], and the interval is not a point.
  EXPECT_THAT(text, ::testing::HasSubstr("Connection percentage (Table VII)"));
  EXPECT_THAT(text, ::testing::HasSubstr("-4.4 dB"));
  std::smatch match;
  ASSERT_TRUE(std::regex_search(text, match, std::regex(R"(92\.5 \[([0-9.]+), ([0-9.]+)\] \(n=4\))"))) << text;
  const double low = std::stod(match[1]), high = std::stod(match[2]);
  EXPECT_GE(low, 80.0);
  EXPECT_LT(low, 92.5);
  EXPECT_GT(high, 92.5);
  EXPECT_LE(high, 100.0);
  const std::string csv = render_report(results, ReportFormat::Csv, spec);
  EXPECT_THAT(csv, ::testing::HasSubstr("proposed_cpu,\"92.5 ["));
  // One run: the value alone.
  EXPECT_THAT(render_report({result("a", "1", 0.8)}, ReportFormat::Text, spec), ::testing::HasSubstr("80.0 (n=1)"));
}

// The results store keeps the report declaration as report_spec_json and reads it back with
// report_spec_from_json. Every field is set to a literal unlike its default and unlike the other
// fields of its kind (two tables, two scores, five distinct aggregate numbers), and each is
// compared with that literal: comparing the JSON of the read spec with the JSON of the written
// one would pass when the writer puts one field's value under another's name.
TEST(Report, ADeclarationRoundTripsThroughItsJsonFieldByField) {
  ReportSpec spec;
  spec.tables = {{"Mean return", {"return", "score"}, 1.0, 3}, {"Served, %", {"connection_ratio"}, 100.0, 1}};
  spec.column_axes = {"scenario.noise_std", "scenario.users.count"};
  spec.column_unit = "sd";
  spec.inference_title = "Cost per act";
  spec.scores = {{"slots", "steps", "random", 0.0, "planner", 1.0, true},
                 {"ratio", "connection_ratio", "", 0.25, "", 0.75, false}};
  spec.aggregate = {1234, 567, 0.9, 42, 11};
  const nlohmann::json json = nlohmann::json::parse(report_spec_json(spec).dump());
  const ReportSpec back = report_spec_from_json(json);
  ASSERT_EQ(back.tables.size(), 2u);
  EXPECT_EQ(back.tables[0].title, "Mean return");
  EXPECT_EQ(back.tables[0].metrics, (std::vector<std::string>{"return", "score"}));
  EXPECT_EQ(back.tables[0].scale, 1.0);
  EXPECT_EQ(back.tables[0].decimals, 3);
  EXPECT_EQ(back.tables[1].title, "Served, %");
  EXPECT_EQ(back.tables[1].metrics, std::vector<std::string>{"connection_ratio"});
  EXPECT_EQ(back.tables[1].scale, 100.0);
  EXPECT_EQ(back.tables[1].decimals, 1);
  EXPECT_EQ(back.column_axes, (std::vector<std::string>{"scenario.noise_std", "scenario.users.count"}));
  EXPECT_EQ(back.column_unit, "sd");
  EXPECT_EQ(back.inference_title, "Cost per act");
  ASSERT_EQ(back.scores.size(), 2u);
  EXPECT_EQ(back.scores[0].name, "slots");
  EXPECT_EQ(back.scores[0].metric, "steps");
  EXPECT_EQ(back.scores[0].zero_method, "random");
  EXPECT_EQ(back.scores[0].one_method, "planner");
  EXPECT_TRUE(back.scores[0].pair_by_seed);
  EXPECT_EQ(back.scores[1].name, "ratio");
  EXPECT_EQ(back.scores[1].zero_method, "");
  EXPECT_EQ(back.scores[1].zero_value, 0.25);
  EXPECT_EQ(back.scores[1].one_value, 0.75);
  EXPECT_FALSE(back.scores[1].pair_by_seed);
  EXPECT_EQ(back.aggregate.resamples, 1234);
  EXPECT_EQ(back.aggregate.curve_resamples, 567);
  EXPECT_EQ(back.aggregate.confidence, 0.9);
  EXPECT_EQ(back.aggregate.seed, 42);
  EXPECT_EQ(back.aggregate.profile_points, 11);
}

// What `marl report` renders is declared, not built in: by the scenario (uavbs: the paper's
// tables over the SINR thresholds) or by the sweep file's [report] table, which the results
// store keeps; its keys are validated like any other.
TEST(Report, TheTablesAreDeclaredByTheScenarioOrTheSweepFile) {
  TempDir dir;
  const std::string out = (dir.path() / "out").string();
  const std::string uavbs = std::filesystem::absolute("configs/uavbs/random.toml").string();
  const auto plain = dir.write("plain.toml", "[sweep]\nout_dir = \"" + out + "\"\nconfigs = [\"" + uavbs +
                                                 "\"]\n[grid]\n\"run.seed\" = [1]\n");
  const Sweep scenario_declared = load_sweep(plain.string());
  EXPECT_EQ(scenario_declared.report.column_unit, "dB");
  EXPECT_EQ(scenario_declared.report.tables.at(1).title, "Connection percentage (Table VII)");

  const std::string climbing = std::filesystem::absolute("configs/matrix_game/climbing.toml").string();
  const std::string head = "[sweep]\nout_dir = \"" + out + "\"\nconfigs = [\"" + climbing +
                           "\"]\n[grid]\n\"scenario.noise_std\" = [0.0, 0.5]\n";
  const auto declared = dir.write("declared.toml", head + "[report]\ncolumns = [\"scenario.noise_std\"]\n"
                                                          "column_unit = \"sd\"\n[[report.tables]]\n"
                                                          "title = \"Mean return\"\nmetrics = [\"return\"]\n"
                                                          "decimals = 3\n");
  const Sweep sweep = load_sweep(declared.string());
  ASSERT_EQ(sweep.report.tables.size(), 1u);
  EXPECT_EQ(sweep.report.tables[0].title, "Mean return");
  EXPECT_EQ(sweep.report.tables[0].scale, 1.0);
  EXPECT_EQ(sweep.report.column_axes, std::vector<std::string>{"scenario.noise_std"});
  // The store keeps the declaration (no run has finished: it holds the report alone).
  std::filesystem::create_directories(sweep.folder);
  EXPECT_EQ(write_results_store(sweep), 0);
  const ReportSpec stored = read_report_spec(sweep.folder / "results.sqlite");
  EXPECT_EQ(report_spec_json(stored), report_spec_json(sweep.report));
  StoredResult a, b;
  a.config = b.config = "climbing";
  a.metric = b.metric = "return";
  a.grid = {{"scenario.noise_std", "0.0"}};
  b.grid = {{"scenario.noise_std", "0.5"}};
  a.mean = 7.0;
  b.mean = 6.25;
  const std::string text = render_report({a, b}, ReportFormat::Text, stored);
  EXPECT_THAT(text, HasSubstr("Mean return"));
  EXPECT_THAT(text, HasSubstr("0.0 sd"));
  EXPECT_THAT(text, HasSubstr("0.5 sd"));
  EXPECT_THAT(text, HasSubstr("7.000 (n=1)"));
  EXPECT_THAT(text, HasSubstr("6.250 (n=1)"));
  EXPECT_THAT(text, ::testing::Not(HasSubstr("noise_std=")));  // a column axis is no part of the row

  const auto typo = dir.write("typo.toml", head + "[report]\ncolums = [\"scenario.noise_std\"]\n");
  EXPECT_THAT(error_of([&] { load_sweep(typo.string()); }),
              ::testing::AllOf(HasSubstr("typo.toml"), HasSubstr("report.colums"), HasSubstr("columns")));
  const auto empty = dir.write("empty.toml", head + "[report]\ntables = []\n");
  EXPECT_THAT(error_of([&] { load_sweep(empty.string()); }), HasSubstr("[report] declares no table"));
}

}  // namespace
}  // namespace marl
