// Sweeps across MPI ranks: `mpirun -np 2 marl sweep` gives what the local pool gives, with
// both ranks training; a run that fails on a rank is reported by rank 0; a killed rank loses no
// finished run; a SIGTERM to every rank stops the sweep resumably. Skipped only when mpirun is not installed (scripts/install_deps.sh installs it).
//
// mpirun runs here with: OMPI_ALLOW_RUN_AS_ROOT=1 and OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 (CI and
// containers run as root), --oversubscribe (a 1-core machine has fewer slots than 2 ranks),
// --mca pml ob1 --mca btl self,tcp --mca btl_tcp_if_include lo (TCP over the loopback
// interface, which every container has: no shared-memory segment, UCX device or network
// interface needed; the sweep sends only a few bytes per run).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <fcntl.h>
#include <fmt/format.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "framework/core/io.h"
#include "framework/experiments/sweep.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using marl::testing::TempDir;

std::optional<std::string> find_mpirun() {
  const char* path = std::getenv("PATH");
  std::istringstream folders(path ? path : "/usr/bin:/bin");
  for (std::string folder; std::getline(folders, folder, ':');) {
    const fs::path candidate = fs::path(folder.empty() ? "." : folder) / "mpirun";
    if (::access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return std::nullopt;
}

std::vector<std::string> mpirun_command(const std::string& mpirun, const fs::path& sweep_file, int ranks) {
  return {mpirun, "--oversubscribe", "--mca", "pml", "ob1", "--mca", "btl", "self,tcp", "--mca", "btl_tcp_if_include", "lo",
          "-np", std::to_string(ranks), MARL_BINARY_PATH, "sweep", sweep_file.string(), "--jobs", "1"};
}

// Starts `argv` with its stdout and stderr in `output`.
pid_t spawn(const std::vector<std::string>& argv, const fs::path& output) {
  std::vector<std::string> arguments = argv;
  std::vector<char*> pointers;
  for (auto& argument : arguments) pointers.push_back(argument.data());
  pointers.push_back(nullptr);
  // mpirun refuses to start as root (CI, containers) without both; they change nothing else.
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
  std::fflush(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(output.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, STDOUT_FILENO);
    ::dup2(fd, STDERR_FILENO);
    ::close(fd);
    ::execv(pointers[0], pointers.data());
    ::_exit(127);
  }
  return pid;
}

int exit_code_of(pid_t pid) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

struct Finished {
  int exit_code;
  std::string output;
};
Finished run(const std::vector<std::string>& argv, const fs::path& output) {
  const int code = exit_code_of(spawn(argv, output));
  return {code, read_text_file(output)};
}

// Numbers that measure time, or the compute threads the pool gave a run (which depend on the
// cores each process sees), are the only things allowed to differ between two runs.
bool is_timing_or_threads(const std::string& name) {
  return name.find("wall") != std::string::npos || name.find("latency") != std::string::npos ||
         name.find("timed") != std::string::npos || name == "threads";
}

std::string csv_without_timing(const std::string& csv) {
  std::istringstream in(csv);
  std::vector<bool> keep;
  std::string out;
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream cells_in(line);
    for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
    if (keep.empty())
      for (const auto& name : cells) keep.push_back(!is_timing_or_threads(name));
    for (std::size_t i = 0; i < cells.size(); ++i)
      if (i >= keep.size() || keep[i]) out += cells[i] + ",";
    out += "\n";
  }
  return out;
}

void erase_timing(nlohmann::json& json) {
  if (!json.is_object()) return;
  for (auto it = json.begin(); it != json.end();) {
    if (is_timing_or_threads(it.key())) {
      it = json.erase(it);
    } else {
      erase_timing(it.value());
      ++it;
    }
  }
}

std::string config_without_threads(const std::string& toml) {
  std::istringstream in(toml);
  std::string out;
  for (std::string line; std::getline(in, line);)
    if (line.rfind("threads =", 0) != 0) out += line + "\n";
  return out;
}

// Everything in a sweep folder that must not depend on where its runs were trained: the file
// names (TensorBoard's carry a timestamp), and each file's contents without its timings.
std::map<std::string, std::string> sweep_contents(const fs::path& folder) {
  std::map<std::string, std::string> contents;
  for (const auto& entry : fs::recursive_directory_iterator(folder)) {
    if (!entry.is_regular_file()) continue;
    std::string name = fs::relative(entry.path(), folder).string();
    const std::string file = entry.path().filename().string();
    const std::string extension = entry.path().extension().string();
    const bool events = file.rfind("events.out.tfevents.", 0) == 0;
    if (events) name = (entry.path().parent_path().lexically_relative(folder) / "events").string();
    std::string& value = contents[name];
    // Logs hold progress timings, checkpoints and TensorBoard files the wall clock, lock files
    // their last holder's PID; the best policy (like a checkpoint) torch's optimiser state, which
    // names parameters by their address; the store is compared by rows.
    if (name.rfind("logs/", 0) == 0 || extension == ".ckpt" || extension == ".sqlite" || events || file == ".lock" ||
        file == "best_policy.bin")
      continue;
    const std::string text = read_text_file(entry.path());
    if (extension == ".csv") {
      value = csv_without_timing(text);
    } else if (extension == ".json") {
      nlohmann::json json = nlohmann::json::parse(text);
      erase_timing(json);
      value = json.dump(1);
    } else if (extension == ".toml") {
      value = config_without_threads(text);
    } else {
      value = text;
    }
  }
  return contents;
}

// Every row of every table of a results store, timing columns left out, in a stable order.
std::vector<std::string> store_rows(const fs::path& path) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK) << path;
  auto query = [&](const std::string& sql) {
    std::vector<std::vector<std::string>> rows;
    sqlite3_stmt* statement = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr), SQLITE_OK) << sql;
    while (statement && sqlite3_step(statement) == SQLITE_ROW) {
      std::vector<std::string> row;
      for (int c = 0; c < sqlite3_column_count(statement); ++c) {
        const auto* text = sqlite3_column_text(statement, c);
        row.push_back(text ? reinterpret_cast<const char*>(text) : "NULL");
      }
      rows.push_back(row);
    }
    sqlite3_finalize(statement);
    return rows;
  };
  std::vector<std::string> all;
  for (const auto& table : query("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")) {
    std::string columns;
    for (const auto& column : query("PRAGMA table_info(" + table[0] + ")"))
      if (!is_timing_or_threads(column[1])) columns += (columns.empty() ? "" : ", ") + column[1];
    for (const auto& row : query("SELECT " + columns + " FROM " + table[0] + " ORDER BY " + columns)) {
      std::string line = table[0] + ":";
      for (const auto& cell : row) line += " " + cell;
      all.push_back(line);
    }
  }
  sqlite3_close(db);
  return all;
}

// Two seeds of each config on the matrix games, evaluated and checkpointed halfway and at the end.
std::string tiny_sweep(const fs::path& out_dir, int episodes, const std::vector<std::string>& configs) {
  std::string list;
  for (const auto& config : configs) list += (list.empty() ? "\"" : ", \"") + fs::absolute(config).string() + "\"";
  return "[sweep]\nname = \"mpi\"\nout_dir = \"" + out_dir.string() + "\"\nconfigs = [" + list +
         "]\nset = [\"trainer.episodes=" + std::to_string(episodes) + "\", \"trainer.eval_every=" +
         std::to_string(episodes / 2) + "\", \"trainer.eval_episodes=3\", \"trainer.checkpoint_every=" +
         std::to_string(episodes / 2) + "\"]\n[grid]\n\"run.seed\" = [1, 2]\n";
}

// A DQN learner (with 120 one-step episodes, some 50 network updates after its replay warmup)
// and the random one.
const std::vector<std::string> kDqnAndRandom = {"configs/tests/penalty_dqn.toml", "configs/matrix_game/climbing.toml"};

// "sweep mpi: 2 MPI ranks; runs trained per rank: 2, 2" -> {2, 2}
std::vector<int> runs_per_rank(const std::string& output) {
  std::smatch match;
  std::vector<int> counts;
  if (!std::regex_search(output, match, std::regex("runs trained per rank: ([0-9, ]+)"))) return counts;
  std::istringstream in(match[1].str());
  for (std::string count; std::getline(in, count, ',');) counts.push_back(std::stoi(count));
  return counts;
}

std::string summary_line(const std::string& output, const fs::path& out_dir) {
  std::smatch match;
  if (!std::regex_search(output, match, std::regex("sweep mpi: [0-9]+ run\\(s\\) trained[^\n]*"))) return "";
  std::string line = match[0].str();
  if (const auto at = line.find(out_dir.string()); at != std::string::npos) line.replace(at, out_dir.string().size(), "OUT");
  return line;
}

TEST(SweepMpi, TheLaunchersEnvironmentGivesTheRanks) {
  const std::vector<std::string> names = {"OMPI_COMM_WORLD_SIZE", "OMPI_COMM_WORLD_RANK", "PMI_SIZE", "PMI_RANK"};
  std::map<std::string, std::optional<std::string>> saved;
  for (const auto& name : names) {
    if (const char* value = std::getenv(name.c_str())) saved[name] = value;
    else saved[name] = std::nullopt;
    ::unsetenv(name.c_str());
  }
  EXPECT_EQ(mpi_ranks_from_environment(), 1);
  EXPECT_EQ(mpi_rank_from_environment(), 0);
  ::setenv("PMI_SIZE", "3", 1);  // MPICH's and Slurm's launchers
  ::setenv("PMI_RANK", "2", 1);
  EXPECT_EQ(mpi_ranks_from_environment(), 3);
  EXPECT_EQ(mpi_rank_from_environment(), 2);
  ::setenv("OMPI_COMM_WORLD_SIZE", "4", 1);  // OpenMPI's mpirun
  ::setenv("OMPI_COMM_WORLD_RANK", "1", 1);
  EXPECT_EQ(mpi_ranks_from_environment(), 4);
  EXPECT_EQ(mpi_rank_from_environment(), 1);
  ::setenv("OMPI_COMM_WORLD_SIZE", "four", 1);  // not a number: the next variable decides
  EXPECT_EQ(mpi_ranks_from_environment(), 3);
  for (const auto& [name, value] : saved) {
    if (value) ::setenv(name.c_str(), value->c_str(), 1);
    else ::unsetenv(name.c_str());
  }
}

TEST(SweepMpi, TwoRanksGiveTheLocalPoolsResultsAndBothTrain) {
  const auto mpirun = find_mpirun();
  if (!mpirun) GTEST_SKIP() << "mpirun is not installed (scripts/install_deps.sh installs openmpi-bin)";
  TempDir dir;
  const fs::path mpi_out = dir.path() / "mpi";
  const auto mpi_file = dir.write("mpi.toml", tiny_sweep(mpi_out, 120, kDqnAndRandom));
  const Finished mpi = run(mpirun_command(*mpirun, mpi_file, 2), dir.path() / "mpi.txt");
  if (!sweep_mpi_available()) {
    // Built without MPI: every rank refuses, rather than every rank training every run.
    EXPECT_NE(mpi.exit_code, 0);
    EXPECT_THAT(mpi.output, HasSubstr("built without MPI support")) << mpi.output;
    EXPECT_FALSE(fs::exists(mpi_out / "mpi" / "runs")) << mpi.output;
    return;
  }
  ASSERT_EQ(mpi.exit_code, 0) << mpi.output;

  const fs::path local_out = dir.path() / "local";
  const auto local_file = dir.write("local.toml", tiny_sweep(local_out, 120, kDqnAndRandom));
  const Finished local = run({MARL_BINARY_PATH, "sweep", local_file.string(), "--jobs", "2"}, dir.path() / "local.txt");
  ASSERT_EQ(local.exit_code, 0) << local.output;

  // The same summary (but for where the sweep folder is), and both ranks trained runs.
  EXPECT_EQ(summary_line(mpi.output, mpi_out), summary_line(local.output, local_out)) << mpi.output;
  EXPECT_THAT(summary_line(mpi.output, mpi_out), HasSubstr("4 run(s) trained, 0 already finished, 0 failed; 4 result row(s)"));
  const std::vector<int> counts = runs_per_rank(mpi.output);
  ASSERT_EQ(counts.size(), 2u) << mpi.output;
  EXPECT_GE(counts[0], 1) << mpi.output;
  EXPECT_GE(counts[1], 1) << mpi.output;
  EXPECT_EQ(counts[0] + counts[1], 4) << mpi.output;
  EXPECT_THAT(mpi.output, HasSubstr("rank 1: finished"));

  // The same run folders and results files, file by file, and the same rows in the store.
  const auto mpi_contents = sweep_contents(mpi_out / "mpi");
  const auto local_contents = sweep_contents(local_out / "mpi");
  std::set<std::string> mpi_names, local_names;
  for (const auto& [name, value] : mpi_contents) mpi_names.insert(name);
  for (const auto& [name, value] : local_contents) local_names.insert(name);
  EXPECT_EQ(mpi_names, local_names);
  EXPECT_TRUE(mpi_contents.count("runs/penalty_dqn__seed=2/checkpoints/episode_000000120.ckpt"));
  for (const auto& [name, value] : local_contents)
    if (mpi_contents.count(name)) {
      EXPECT_EQ(mpi_contents.at(name), value) << name;
    }
  const auto mpi_rows = store_rows(mpi_out / "mpi" / "results.sqlite");
  EXPECT_GT(mpi_rows.size(), 4u);
  EXPECT_EQ(mpi_rows, store_rows(local_out / "mpi" / "results.sqlite"));

}

TEST(SweepMpi, RankZeroReportsARunThatFailedOnAnyRank) {
  const auto mpirun = find_mpirun();
  if (!mpirun) GTEST_SKIP() << "mpirun is not installed (scripts/install_deps.sh installs openmpi-bin)";
  if (!sweep_mpi_available()) GTEST_SKIP() << "marl is built without MPI support (the previous test checks its refusal)";
  TempDir dir;
  const fs::path out = dir.path() / "out";
  const auto file = dir.write("s.toml", tiny_sweep(out, 20, {"configs/matrix_game/climbing.toml"}));
  // A started run whose folder holds another experiment: resuming it fails in `marl train`.
  const fs::path broken = out / "mpi" / "runs" / "climbing__seed=1";
  fs::create_directories(broken);
  write_file_atomically(broken / "config.toml", "[run]\nseed = 99\n");
  const Finished sweep = run(mpirun_command(*mpirun, file, 2), dir.path() / "out.txt");
  EXPECT_EQ(sweep.exit_code, 1) << sweep.output;
  EXPECT_THAT(sweep.output, HasSubstr("1 run(s) trained, 0 already finished, 1 failed"));
  std::smatch match;
  ASSERT_TRUE(std::regex_search(sweep.output, match, std::regex("  failed: climbing__seed=1 \\(rank [01]\\): exit code 1: [^\n]*")))
      << sweep.output;
  EXPECT_THAT(match[0].str(), HasSubstr("--resume: the config differs"));
  EXPECT_THAT(match[0].str(), HasSubstr("logs/climbing__seed=1.log"));
}

// `mpirun -np 2 marl sweep FILE --out DIR`: every rank trains into DIR, the sweep folder, and
// rank 0 writes the results there; the file's out_dir stays unused.
TEST(SweepMpi, OutChoosesTheSweepFolderOfEveryRank) {
  const auto mpirun = find_mpirun();
  if (!mpirun) GTEST_SKIP() << "mpirun is not installed (scripts/install_deps.sh installs openmpi-bin)";
  if (!sweep_mpi_available()) GTEST_SKIP() << "marl is built without MPI support (the first test checks its refusal)";
  TempDir dir;
  const auto file = dir.write("s.toml", tiny_sweep(dir.path() / "default", 20, {"configs/matrix_game/climbing.toml"}));
  const fs::path chosen = dir.path() / "chosen";
  std::vector<std::string> command = mpirun_command(*mpirun, file, 2);
  command.insert(command.end(), {"--out", chosen.string()});
  const Finished sweep = run(command, dir.path() / "out.txt");
  ASSERT_EQ(sweep.exit_code, 0) << sweep.output;
  EXPECT_THAT(sweep.output, HasSubstr("2 run(s) trained, 0 already finished, 0 failed; 2 result row(s) in " +
                                      (chosen / "results.csv").string()));
  const std::vector<int> counts = runs_per_rank(sweep.output);
  ASSERT_EQ(counts.size(), 2u) << sweep.output;
  EXPECT_EQ(counts[0] + counts[1], 2) << sweep.output;
  for (const char* run : {"climbing__seed=1", "climbing__seed=2"})
    EXPECT_EQ(run_status(chosen / "runs" / run), RunStatus::Finished) << run << "\n" << sweep.output;
  EXPECT_TRUE(fs::exists(chosen / "results.sqlite"));
  EXPECT_TRUE(fs::exists(chosen / "marl_eval.json"));
  EXPECT_FALSE(fs::exists(chosen / ".mpi_ranks_check")) << "rank 0 removes its check file";
  EXPECT_FALSE(fs::exists(dir.path() / "default")) << "the file's out_dir is not used";
}

// The processes whose parent is `parent` (from /proc/<pid>/stat: "pid (name) state ppid ...").
std::vector<pid_t> children_of(pid_t parent) {
  std::vector<pid_t> children;
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in(entry.path() / "stat");
    std::string stat;
    std::getline(in, stat);
    const auto close = stat.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(stat.substr(close + 2));
    char state = 0;
    pid_t ppid = 0;
    if (rest >> state >> ppid && ppid == parent) children.push_back(std::stoi(name));
  }
  return children;
}

std::string environment_of(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/environ", std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Processes whose command line names `text` (here: the test's folder).
int processes_mentioning(const std::string& text) {
  int count = 0;
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos || std::stoi(name) == ::getpid()) continue;
    std::ifstream in(entry.path() / "cmdline", std::ios::binary);
    const std::string command(std::istreambuf_iterator<char>(in), {});
    if (command.find(text) != std::string::npos) ++count;
  }
  return count;
}

TEST(SweepMpi, AKilledRankLosesNoFinishedRun) {
  const auto mpirun = find_mpirun();
  if (!mpirun) GTEST_SKIP() << "mpirun is not installed (scripts/install_deps.sh installs openmpi-bin)";
  if (!sweep_mpi_available()) GTEST_SKIP() << "marl is built without MPI support (the previous test checks its refusal)";
  TempDir dir;
  const fs::path out = dir.path() / "out";
  // The random learner on three games, 6 runs of about 1 s each. The kill below lands once one
  // run has finished: by then each rank may be about to finish the run it trains, so up to three
  // can be finished, never all six (with 4 runs, all four once were under a loaded parallel test
  // run).
  const auto file = dir.write("s.toml", tiny_sweep(out, 8000, {"configs/matrix_game/climbing.toml", "configs/matrix_game/penalty.toml",
                                                                 "configs/matrix_game/two_step.toml"}));
  const Sweep sweep = load_sweep(file.string());
  const pid_t launcher = spawn(mpirun_command(*mpirun, file, 2), dir.path() / "out.txt");
  // Once a run has finished and rank 1 is training one, kill rank 1 (a child of mpirun).
  pid_t rank1 = -1;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(90);
  while (std::chrono::steady_clock::now() < deadline) {
    bool one_finished = false;
    for (const auto& run : sweep.runs) one_finished |= run_status(run.run_dir) == RunStatus::Finished;
    for (pid_t rank : children_of(launcher))
      if (environment_of(rank).find(std::string("OMPI_COMM_WORLD_RANK=1") + '\0') != std::string::npos) rank1 = rank;
    if (one_finished && rank1 > 0 && !children_of(rank1).empty()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_GT(rank1, 0) << read_text_file(dir.path() / "out.txt");
  ASSERT_FALSE(children_of(rank1).empty()) << "rank 1 trains nothing";
  ::kill(rank1, SIGKILL);
  // mpirun ends the job with a non-zero status, and every run's `marl train` dies with its rank.
  EXPECT_NE(exit_code_of(launcher), 0);
  for (int i = 0; i < 250 && processes_mentioning(dir.path().string()) > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_EQ(processes_mentioning(dir.path().string()), 0) << "a training process outlived its rank";

  std::map<std::string, std::string> finished_train;
  for (const auto& run : sweep.runs)
    if (run_status(run.run_dir) == RunStatus::Finished) finished_train[run.name] = read_text_file(run.run_dir / "train.csv");
  ASSERT_GE(finished_train.size(), 1u);
  ASSERT_LT(finished_train.size(), sweep.runs.size());
  // Rerunning the sweep keeps the finished runs and trains (or resumes) the rest.
  const Finished rerun = run(mpirun_command(*mpirun, file, 2), dir.path() / "rerun.txt");
  EXPECT_EQ(rerun.exit_code, 0) << rerun.output;
  const int finished = static_cast<int>(finished_train.size());
  EXPECT_THAT(rerun.output, HasSubstr(fmt::format("{} run(s) trained, {} already finished, 0 failed",
                                                  static_cast<int>(sweep.runs.size()) - finished, finished)));
  for (const auto& run : sweep.runs) EXPECT_EQ(run_status(run.run_dir), RunStatus::Finished) << run.name;
  for (const auto& [name, train] : finished_train)
    EXPECT_EQ(read_text_file(out / "mpi" / "runs" / name / "train.csv"), train) << name;
}

// SIGTERM to every rank (what a scheduler such as Slurm sends when a job's time is up): each
// rank forwards it to the run it trains, which checkpoints and stops; rank 0 hands out nothing
// more, so the runs not started stay untouched; the job exits with 143 and says the same command
// continues; and that command then finishes every run, the two stopped ones resumed.
TEST(SweepMpi, ASigtermToEveryRankStopsTheSweepResumably) {
  const auto mpirun = find_mpirun();
  if (!mpirun) GTEST_SKIP() << "mpirun is not installed (scripts/install_deps.sh installs openmpi-bin)";
  if (!sweep_mpi_available()) GTEST_SKIP() << "marl is built without MPI support (the previous test checks its refusal)";
  TempDir dir;
  const fs::path out = dir.path() / "out";
  // The random learner, six runs of 100,000 one-step episodes with a checkpoint every 1,000: long
  // enough that no run can finish between the first checkpoints and the signal (with 20,000, one
  // did on a quiet machine).
  const auto file = dir.write(
      "s.toml", "[sweep]\nname = \"mpi\"\nout_dir = \"" + out.string() + "\"\nconfigs = [\"" +
                    fs::absolute("configs/matrix_game/climbing.toml").string() + "\", \"" +
                    fs::absolute("configs/matrix_game/penalty.toml").string() +
                    "\"]\nset = [\"trainer.episodes=100000\", \"trainer.eval_every=50000\", \"trainer.eval_episodes=3\", "
                    "\"trainer.checkpoint_every=1000\"]\n[grid]\n\"run.seed\" = [1, 2, 3]\n");
  const Sweep sweep = load_sweep(file.string());
  ASSERT_EQ(sweep.runs.size(), 6u);
  const pid_t launcher = spawn(mpirun_command(*mpirun, file, 2), dir.path() / "out.txt");
  // Once two runs (one per rank) have a checkpoint, signal both ranks (mpirun's children).
  const auto checkpointed = [](const SweepRun& run) {
    return fs::is_directory(run.run_dir / "checkpoints") && !fs::is_empty(run.run_dir / "checkpoints");
  };
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(90);
  int running = 0;
  while (std::chrono::steady_clock::now() < deadline && running < 2) {
    running = 0;
    for (const auto& run : sweep.runs) running += checkpointed(run) && run_status(run.run_dir) != RunStatus::Finished;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_EQ(running, 2) << read_text_file(dir.path() / "out.txt");
  const std::vector<pid_t> ranks = children_of(launcher);
  ASSERT_EQ(ranks.size(), 2u) << read_text_file(dir.path() / "out.txt");
  for (const pid_t rank : ranks) ::kill(rank, SIGTERM);
  EXPECT_EQ(exit_code_of(launcher), 128 + SIGTERM) << read_text_file(dir.path() / "out.txt");
  const std::string output = read_text_file(dir.path() / "out.txt");
  EXPECT_THAT(output, HasSubstr("stopped by SIGTERM; 2 run(s) stopped with a checkpoint; the same marl sweep command "
                                "continues them"));
  EXPECT_THAT(output, HasSubstr("was asked to stop (SIGTERM): 4 run(s) not started stay pending")) << output;
  int stopped = 0, untouched = 0;
  for (const auto& run : sweep.runs) {
    if (!fs::exists(run.run_dir / "config.toml")) {
      ++untouched;
      continue;
    }
    EXPECT_EQ(run_status(run.run_dir), RunStatus::Started) << run.name;
    ++stopped;
  }
  EXPECT_EQ(stopped, 2) << output;
  EXPECT_EQ(untouched, 4) << "a run was started after the signal:\n" << output;
  const Finished rerun = run(mpirun_command(*mpirun, file, 2), dir.path() / "rerun.txt");
  EXPECT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_THAT(rerun.output, HasSubstr("6 run(s) trained, 0 already finished, 0 failed"));
  EXPECT_THAT(rerun.output, HasSubstr("resuming"));
  for (const auto& run : sweep.runs) EXPECT_EQ(run_status(run.run_dir), RunStatus::Finished) << run.name;
}

}  // namespace
}  // namespace marl
