// Fault injection with real processes (issue 8, item 3): `marl train` is SIGKILLed at seeded
// pseudo-random points, some at a random time and some inside an atomic write (through the
// MARL_FAULT_KILL_* testing hook of framework/core/io.cc: during the first write of config.toml,
// of a checkpoint, of train.csv, of eval.csv / eval_history.json and of the final summary.json),
// and continued with --resume until it finishes. After every kill each file visible under its
// final name is complete; the run that finally finishes has the results of one that was never
// stopped. (A sweep killed mid-way is tested in test_sweep.cc, AKilledSweepLosesNoFinishedRun.)

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/io.h"
#include "framework/core/rng.h"
#include "framework/train/experiment.h"
#include "framework/train/table_file.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using marl::testing::TempDir;
using marl::testing::without_wall_clock;

constexpr const char* kConfig = "configs/tests/fault_injection_dqn.toml";

// How one invocation of `marl train` is to die.
struct Fault {
  std::string matching;       // MARL_FAULT_KILL_MATCHING ("" with write_number 0: no hook)
  long write_number = 0;      // MARL_FAULT_KILL_ON_WRITE
  long long after_bytes = -1; // MARL_FAULT_KILL_AFTER_BYTES (-1: unset, half the file)
  double kill_after_s = 0.0;  // > 0: SIGKILL from outside after this long
  bool after_progress = false;  // count kill_after_s from the first new checkpoint (while training)
  std::string describe() const {
    std::string text = write_number > 0 ? "inside write " + std::to_string(write_number) + " of '" + matching + "'" +
                                              (after_bytes >= 0 ? " after " + std::to_string(after_bytes) + " bytes" : "")
                                        : "no hook";
    if (kill_after_s > 0)
      text += ", timer " + std::to_string(kill_after_s) + " s" + (after_progress ? " after its first checkpoint" : "");
    return text;
  }
};

struct Invocation {
  bool killed = false;  // died of SIGKILL
  int exit_code = -1;   // when it exited
  std::string log;
};

std::map<long, fs::path> checkpoints(const fs::path& run_dir);

// Starts `marl train <config> --out run_dir [--resume]` with the fault's hook in its environment
// (and the variables of `environment`), its output into log_file; returns its PID.
// `extra` is appended to the command line (--seeds 1,2 for a population).
pid_t spawn_train(const fs::path& run_dir, bool resume, const Fault& fault, const fs::path& log_file,
                  const std::vector<std::string>& sets, const std::string& config,
                  const std::vector<std::pair<std::string, std::string>>& environment = {},
                  const std::vector<std::string>& extra = {}) {
  const pid_t pid = ::fork();
  if (pid != 0) return pid;
  {
    const int fd = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
    }
    for (const auto& [name, value] : environment) ::setenv(name.c_str(), value.c_str(), 1);
    if (fault.write_number > 0) {
      ::setenv("MARL_FAULT_KILL_ON_WRITE", std::to_string(fault.write_number).c_str(), 1);
      ::setenv("MARL_FAULT_KILL_MATCHING", fault.matching.c_str(), 1);
      if (fault.after_bytes >= 0) ::setenv("MARL_FAULT_KILL_AFTER_BYTES", std::to_string(fault.after_bytes).c_str(), 1);
    }
    ::setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    std::vector<std::string> arguments = {MARL_BINARY_PATH, "train", config, "--out", run_dir.string()};
    if (resume) arguments.push_back("--resume");
    for (const auto& set : sets) {
      arguments.push_back("--set");
      arguments.push_back(set);
    }
    arguments.insert(arguments.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& argument : arguments) argv.push_back(argument.data());
    argv.push_back(nullptr);
    ::execv(MARL_BINARY_PATH, argv.data());
    ::_exit(127);
  }
}

// Runs `marl train <config> --out run_dir [--resume]` with the fault's hook in its environment.
Invocation run_train(const fs::path& run_dir, bool resume, const Fault& fault, const fs::path& log_file,
                     const std::vector<std::string>& sets = {}, const std::string& config = kConfig,
                     const std::vector<std::pair<std::string, std::string>>& environment = {}) {
  const pid_t pid = spawn_train(run_dir, resume, fault, log_file, sets, config, environment);
  if (pid < 0) return {};
  int status = 0;
  auto start = std::chrono::steady_clock::now();
  const auto first = std::chrono::steady_clock::now();
  const auto newest = [&] {
    const auto found = checkpoints(run_dir);
    return found.empty() ? -1L : found.rbegin()->first;
  };
  const long newest_at_start = newest();
  bool timing = !fault.after_progress;
  // No invocation of this small run takes a minute: past that, kill it (and the test fails).
  const double limit_s = fault.kill_after_s > 0 ? fault.kill_after_s : 60.0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    const auto now = std::chrono::steady_clock::now();
    if (!timing && newest() != newest_at_start) {
      timing = true;
      start = now;
    }
    if ((timing && std::chrono::duration<double>(now - start).count() >= limit_s) ||
        std::chrono::duration<double>(now - first).count() >= 60.0) {
      ::kill(pid, SIGKILL);
      ::waitpid(pid, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  Invocation result;
  result.killed = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  result.log = fs::exists(log_file) ? read_text_file(log_file) : "";
  return result;
}

bool finished(const fs::path& run_dir) {
  if (!fs::exists(run_dir / "summary.json")) return false;
  return nlohmann::json::parse(read_text_file(run_dir / "summary.json")).value("finished", false);
}

// Checkpoints of a run folder by episode (the trainer's naming).
std::map<long, fs::path> checkpoints(const fs::path& run_dir) {
  std::map<long, fs::path> found;
  if (!fs::is_directory(run_dir / "checkpoints")) return found;
  static const std::regex pattern("episode_([0-9]{9})\\.ckpt");
  for (const auto& entry : fs::directory_iterator(run_dir / "checkpoints")) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, match, pattern)) found[std::stol(match[1])] = entry.path();
  }
  return found;
}

// Temporary files an interrupted atomic write left ("<name>.tmp.<pid>"), relative to the run.
std::set<std::string> leftovers(const fs::path& run_dir) {
  std::set<std::string> found;
  for (const auto& entry : fs::recursive_directory_iterator(run_dir))
    if (entry.path().filename().string().find(".tmp.") != std::string::npos)
      found.insert(fs::relative(entry.path(), run_dir).string());
  return found;
}

// Every file visible under its final name is complete: checkpoints pass their size and CRC
// checks, CSVs end with a full line, JSON parses, config.toml loads.
void expect_only_complete_files(const fs::path& run_dir, const std::string& when) {
  for (const auto& [episode, path] : checkpoints(run_dir))
    EXPECT_NO_THROW(read_archive_file(path)) << when << ": " << path;
  for (const char* csv : {"train.csv", "eval.csv"})
    if (fs::exists(run_dir / csv)) {
      const std::string text = read_text_file(run_dir / csv);
      EXPECT_TRUE(!text.empty() && text.back() == '\n') << when << ": " << csv << " ends mid-line";
      EXPECT_NO_THROW(TableFile::read_all(run_dir / csv)) << when << ": " << csv;
    }
  for (const char* json : {"eval_history.json", "summary.json"})
    if (fs::exists(run_dir / json)) {
      EXPECT_NO_THROW(nlohmann::json::parse(read_text_file(run_dir / json))) << when << ": " << json;
    }
  if (fs::exists(run_dir / "config.toml")) {
    EXPECT_NO_THROW(config::load_config_file((run_dir / "config.toml").string())) << when;
  }
}

// A checkpoint's payload as comparable bytes: the trainer's wall-clock field zeroed, the final
// evaluation's act() timings replaced by a marker, and each
// embedded libtorch optimiser archive (with its length) replaced by a marker. libtorch keys an
// optimiser's per-parameter state by the tensor's address in memory and orders it by that key,
// so those archives differ between processes (in order, padding and size) even when their
// contents are equal; the optimiser moments are compared in effect instead, by continuing both
// runs. The networks' archives are compared byte for byte.
std::vector<std::uint8_t> comparable_payload(const fs::path& path) {
  std::vector<std::uint8_t> payload = read_archive_file(path);
  BinaryWriter prefix;  // the fields before wall_s, as Trainer::State::save_checkpoint writes them
  prefix.write_tag("trainer");
  prefix.write<std::int64_t>(0);
  prefix.write<std::int64_t>(0);
  write_rng_state(prefix, Rng(0).state());
  prefix.write<std::uint64_t>(0);
  prefix.write<std::uint64_t>(0);
  const std::size_t offset = prefix.bytes().size();
  EXPECT_GE(payload.size(), offset + sizeof(double));
  if (payload.size() < offset + sizeof(double)) return payload;
  std::fill_n(payload.begin() + offset, sizeof(double), std::uint8_t{0});
  // The final evaluation's act() timings (after the last evaluation's text and summary) are
  // measured, so they differ too: the string (with its length) becomes a marker.
  BinaryReader fields(payload, path.string());
  fields.expect_tag("trainer");
  for (int skip = 0; skip < 2; ++skip) fields.read<std::int64_t>();
  read_rng_state(fields);
  for (int skip = 0; skip < 2; ++skip) fields.read<std::uint64_t>();
  fields.read<double>();
  fields.read_string();  // last_eval
  fields.read_string();  // last_eval_summary
  const std::size_t latency_begin = fields.position();
  const bool latency_measured = fields.read_string() != "null";
  if (latency_measured) {
    static const std::string marker = "<latency>";
    payload.erase(payload.begin() + static_cast<long>(latency_begin), payload.begin() + static_cast<long>(fields.position()));
    payload.insert(payload.begin() + static_cast<long>(latency_begin), marker.begin(), marker.end());
  }
  // A zip archive runs from a local file header "PK\3\4" to the end of its central directory
  // "PK\5\6" (22 bytes without a comment); libtorch stores its entries uncompressed, so an
  // optimiser's archive shows Adam's "exp_avg" in plain text.
  const std::string text(payload.begin(), payload.end());
  std::string out;
  std::size_t at = 0;
  while (true) {
    const std::size_t begin = text.find(std::string("PK\x03\x04", 4), at);
    const std::size_t directory = begin == std::string::npos ? begin : text.find(std::string("PK\x05\x06", 4), begin);
    if (directory == std::string::npos) break;
    const std::size_t end = std::min(text.size(), directory + 22);
    const bool optimiser = text.substr(begin, end - begin).find("exp_avg") != std::string::npos;
    if (optimiser && begin >= at + sizeof(std::uint64_t)) {
      out += text.substr(at, begin - sizeof(std::uint64_t) - at) + "<optimiser archive>";
    } else {
      out += text.substr(at, end - at);
    }
    at = end;
  }
  out += text.substr(at);
  return std::vector<std::uint8_t>(out.begin(), out.end());
}

// The parts of a finished run that must not depend on how it was interrupted.
struct RunRecord {
  std::string train, eval, eval_history, eval_series, config;
  nlohmann::json summary;
  std::map<long, std::vector<std::uint8_t>> checkpoints;
};

RunRecord record_of(const fs::path& run) {
  RunRecord record;
  record.train = without_wall_clock(run / "train.csv");
  record.eval = read_text_file(run / "eval.csv");
  record.eval_history = read_text_file(run / "eval_history.json");
  if (fs::exists(run / "eval_series.csv")) record.eval_series = read_text_file(run / "eval_series.csv");
  record.config = read_text_file(run / "config.toml");
  record.summary = nlohmann::json::parse(read_text_file(run / "summary.json"));
  record.summary.erase("wall_s");
  // Timings of the final evaluation's act() calls: measured, so they differ between runs.
  for (const char* timing : {"latency_us_median", "latency_us_p90", "acts_timed"}) record.summary["inference"].erase(timing);
  for (const auto& [episode, path] : checkpoints(run)) record.checkpoints[episode] = comparable_payload(path);
  return record;
}

// With `payloads` false the kept checkpoints are compared by name only (see ASecondSignalStopsAtOnce).
void expect_same_record(const RunRecord& run, const RunRecord& reference, const std::string& when, bool payloads = true) {
  EXPECT_EQ(run.train, reference.train) << when;
  EXPECT_EQ(run.eval, reference.eval) << when;
  EXPECT_EQ(run.eval_history, reference.eval_history) << when;
  EXPECT_EQ(run.eval_series, reference.eval_series) << when;
  EXPECT_EQ(run.config, reference.config) << when;
  EXPECT_EQ(run.summary, reference.summary) << when;
  EXPECT_FALSE(run.summary["final_eval"].is_null()) << when;
  ASSERT_FALSE(run.checkpoints.empty()) << when;
  std::vector<long> kept, reference_kept;
  for (const auto& [episode, bytes] : run.checkpoints) kept.push_back(episode);
  for (const auto& [episode, bytes] : reference.checkpoints) reference_kept.push_back(episode);
  ASSERT_EQ(kept, reference_kept) << when;
  if (!payloads) return;
  for (const auto& [episode, bytes] : run.checkpoints) {
    const auto& other = reference.checkpoints.at(episode);
    const auto mismatch = std::mismatch(bytes.begin(), bytes.end(), other.begin(), other.end());
    EXPECT_TRUE(mismatch.first == bytes.end() && mismatch.second == other.end())
        << when << ": the checkpoint of episode " << episode << " differs from byte "
        << (mismatch.first - bytes.begin()) << " of its payload (sizes " << bytes.size() << ", " << other.size() << ")";
  }
}

TEST(FaultInjection, RunKilledAtRandomPointsResumesToTheUninterruptedResult) {
  TempDir dir;
  const fs::path straight = dir.path() / "straight";
  const Invocation reference = run_train(straight, false, Fault{}, dir.path() / "straight.log");
  ASSERT_EQ(reference.exit_code, 0) << reference.log;
  ASSERT_TRUE(finished(straight));

  // The seeded schedule: hook kills inside each kind of write, and timer kills while training
  // (from the first new checkpoint on) or while starting up. The timer kills also arm the
  // summary.json hook, so that an invocation that reaches the end first still dies there.
  Rng rng(20261216);
  auto timer = [&](bool while_training) {
    Fault fault{"summary.json", 1, static_cast<long long>(rng.uniform_int(0, 400))};
    fault.after_progress = while_training;
    fault.kill_after_s = while_training ? rng.uniform(0.005, 0.3) : rng.uniform(0.05, 0.6);
    return fault;
  };
  auto hook = [](std::string matching, long write_number, long long after_bytes = -1) {
    return Fault{std::move(matching), write_number, after_bytes};
  };
  // The hook kills come first: each lets the run advance a few checkpoints at most (18 of its 60
  // episodes in all), so every one of them strikes before the run can end. A timer kill can let
  // it advance any number of episodes on a fast machine (then the summary.json hook it arms
  // strikes instead), so the timers follow.
  const std::vector<Fault> schedule = {
      hook("config.toml", 1, rng.uniform_int(0, 200)),  // the very first write of the run
      hook(".ckpt", 1, rng.uniform_int(0, 4096)),       // a torn header or the start of the payload
      hook("train.csv", rng.uniform_int(1, 2)),
      hook(".ckpt", rng.uniform_int(1, 2)),  // half of a checkpoint
      hook("eval", rng.uniform_int(1, 3)),   // eval.csv, eval_history.json or eval_series.csv
      hook(".ckpt", 1, 1LL << 40),           // the whole checkpoint written, killed before the rename
      timer(false),
      timer(true),
      timer(true),
      timer(true),
      timer(true),
      hook("summary.json", 1),  // runs to the end and dies writing the summary
  };
  const auto scheduled_hooks =
      std::count_if(schedule.begin(), schedule.end(), [](const Fault& fault) { return fault.kill_after_s == 0.0; });

  const fs::path run = dir.path() / "interrupted";
  int kills = 0, hook_kills = 0, summary_kills = 0, timer_kills_in_writes = 0, invocations = 0;
  bool done = false;
  for (std::size_t round = 0; !done && round < 40; ++round) {
    const Fault fault = round < schedule.size() ? schedule[round] : Fault{};
    const auto newest_before = checkpoints(run);
    const auto leftovers_before = fs::exists(run) ? leftovers(run) : std::set<std::string>{};
    const Invocation result = run_train(run, invocations > 0, fault, dir.path() / ("round" + std::to_string(round) + ".log"));
    ++invocations;
    const std::string when = "round " + std::to_string(round) + " (" + fault.describe() + ")";
    if (!result.killed) {
      ASSERT_EQ(result.exit_code, 0) << when << "\n" << result.log;
      done = true;
      break;
    }
    ++kills;
    expect_only_complete_files(run, "after the kill of " + when);
    std::set<std::string> fresh;
    for (const auto& name : leftovers(run))
      if (!leftovers_before.count(name)) fresh.insert(name);
    if (fault.kill_after_s == 0.0 && fault.matching != "summary.json") {
      // A hook kill: it died inside the write it was aimed at, leaving that write's temporary file.
      ASSERT_EQ(fresh.size(), 1u) << when << "\n" << result.log;
      EXPECT_NE(fresh.begin()->find(fault.matching), std::string::npos) << when << ": " << *fresh.begin();
      ++hook_kills;
      if (fault.matching == ".ckpt") {
        // The resumed invocation continued from the newest complete checkpoint: the checkpoint it
        // died writing is the one after it.
        const long resumed_from = newest_before.empty() ? 0 : newest_before.rbegin()->first;
        const long every = static_cast<long>(load_experiment(kConfig, {}).trainer.checkpoint_every);
        char expected[64];
        std::snprintf(expected, sizeof expected, "episode_%09ld.ckpt.tmp.", (resumed_from / every + fault.write_number) * every);
        EXPECT_NE(fresh.begin()->find(expected), std::string::npos) << when << ": " << *fresh.begin();
      }
    } else if (std::any_of(fresh.begin(), fresh.end(), [](const std::string& name) { return name.find("summary.json") == 0; })) {
      ++summary_kills;  // this invocation reached the end and died writing the summary
    } else if (!fresh.empty()) {
      ++timer_kills_in_writes;  // the timer happened to strike inside an atomic write
    }
  }
  ASSERT_TRUE(done) << "the run did not finish in 40 invocations";
  ASSERT_GE(invocations, static_cast<int>(schedule.size())) << "the run finished before the schedule ran out";
  ASSERT_TRUE(finished(run));
  // The last invocation resumed from the final checkpoint (its predecessor died writing
  // summary.json), yet it reports the final evaluation's latency, which that checkpoint holds.
  const auto summary = nlohmann::json::parse(read_text_file(run / "summary.json"));
  EXPECT_TRUE(summary["inference"]["latency_us_median"].is_number()) << summary["inference"];
  // Each resume removed the temporary files of the invocation killed before it.
  EXPECT_EQ(leftovers(run), std::set<std::string>{});
  std::printf("[ fault injection ] %d kills survived: %d by the hook inside chosen atomic writes, %d while writing "
              "summary.json, %d at random times (%d of them inside a write); %d invocations\n",
              kills, hook_kills, summary_kills, kills - hook_kills - summary_kills, timer_kills_in_writes, invocations);
  EXPECT_EQ(hook_kills, scheduled_hooks - 1);  // the summary.json hook counts below
  // Every timer round was killed, by its timer or, where the run reached its end first, by the
  // summary.json hook it arms.
  EXPECT_GE(kills - hook_kills, 6);
  EXPECT_GE(summary_kills, 1);

  // The results of the run that was never stopped, and the same state: both continue alike
  // (which compares the networks and optimiser moments, left out of the byte comparison).
  expect_same_record(record_of(run), record_of(straight), "the finished runs");
  const std::vector<std::string> more = {"trainer.episodes=" + std::to_string(load_experiment(kConfig, {}).trainer.episodes + 6)};
  ASSERT_EQ(run_train(run, true, Fault{}, dir.path() / "more.log", more).exit_code, 0);
  ASSERT_EQ(run_train(straight, true, Fault{}, dir.path() / "straight_more.log", more).exit_code, 0);
  expect_same_record(record_of(run), record_of(straight), "both runs continued for 6 episodes");
}

// The learners added after the schedule above was written (VDN, QMIX, IPPO, MAPPO: replay of
// joint transitions with a mixer; on-policy rollouts from two environment copies, whose
// checkpoints hold a half-collected round), each killed inside a checkpoint, inside train.csv, at
// a random time while training and inside the summary, then resumed until it finishes: each
// finished run has the results and checkpoints of the run that was never stopped.
TEST(FaultInjection, EveryNewLearnerResumesToTheUninterruptedResultAfterKills) {
  struct Case {
    std::string config, algorithm;
  };
  const std::vector<Case> cases = {{"configs/tests/fault_injection_value_decomposition.toml", "vdn"},
                                   {"configs/tests/fault_injection_value_decomposition.toml", "qmix"},
                                   {"configs/tests/fault_injection_ppo.toml", "ippo"},
                                   {"configs/tests/fault_injection_ppo.toml", "mappo"}};
  Rng rng(20261218);
  for (const Case& c : cases) {
    SCOPED_TRACE(c.algorithm);
    TempDir dir;
    const std::vector<std::string> sets = {"algo.name=\"" + c.algorithm + "\""};
    const fs::path straight = dir.path() / "straight";
    ASSERT_EQ(run_train(straight, false, Fault{}, dir.path() / "straight.log", sets, c.config).exit_code, 0);
    Fault timer{"summary.json", 1, static_cast<long long>(rng.uniform_int(0, 400))};
    timer.after_progress = true;
    timer.kill_after_s = rng.uniform(0.005, 0.2);
    const std::vector<Fault> schedule = {Fault{".ckpt", 2, rng.uniform_int(0, 4096)}, Fault{"train.csv", 2}, timer,
                                         Fault{"summary.json", 1}};
    const fs::path run = dir.path() / "interrupted";
    int kills = 0;
    bool done = false;
    for (std::size_t round = 0; !done && round < 20; ++round) {
      const Fault fault = round < schedule.size() ? schedule[round] : Fault{};
      const std::string when = c.algorithm + " round " + std::to_string(round) + " (" + fault.describe() + ")";
      const Invocation result =
          run_train(run, round > 0, fault, dir.path() / ("round" + std::to_string(round) + ".log"), sets, c.config);
      if (!result.killed) {
        ASSERT_EQ(result.exit_code, 0) << when << "\n" << result.log;
        done = true;
        break;
      }
      ++kills;
      expect_only_complete_files(run, "after the kill of " + when);
    }
    ASSERT_TRUE(done);
    EXPECT_GE(kills, 3) << "the hooks inside the checkpoint, train.csv and summary.json writes all strike";
    std::printf("[ fault injection ] %s: %d kills survived\n", c.algorithm.c_str(), kills);
    expect_same_record(record_of(run), record_of(straight), c.algorithm + ": the finished runs");
  }
}

// The exit status of a finished child: its code, or 128 + the signal that killed it.
int exit_status_of(pid_t pid, bool* killed_by_signal = nullptr) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (killed_by_signal) *killed_by_signal = WIFSIGNALED(status);
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// Waits (at most 60 s) until the run folder holds a checkpoint after `episode`.
bool wait_for_checkpoint_after(const fs::path& run, long episode) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    const auto found = checkpoints(run);
    if (!found.empty() && found.rbegin()->first > episode) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return false;
}

// SIGTERM (a scheduler) and SIGINT (Ctrl-C): marl train finishes the episode in progress,
// checkpoints it, writes its files and exits with 143 / 130 saying how to resume; --resume then
// ends with the results and checkpoints of a run that was never stopped.
TEST(Signals, SigtermOrSigintCheckpointsTheEpisodeAndResumeGivesTheUninterruptedResult) {
  TempDir dir;
  const fs::path straight = dir.path() / "straight";
  ASSERT_EQ(run_train(straight, false, Fault{}, dir.path() / "straight.log").exit_code, 0);
  const RunRecord reference = record_of(straight);
  for (const int signal_number : {SIGTERM, SIGINT}) {
    const std::string name = signal_number == SIGTERM ? "SIGTERM" : "SIGINT";
    SCOPED_TRACE(name);
    const fs::path run = dir.path() / name;
    const fs::path log = dir.path() / (name + ".log");
    const pid_t pid = spawn_train(run, false, Fault{}, log, {}, kConfig);
    ASSERT_GT(pid, 0);
    ASSERT_TRUE(wait_for_checkpoint_after(run, 0)) << "no checkpoint within 60 s";
    ::kill(pid, signal_number);
    EXPECT_EQ(exit_status_of(pid), 128 + signal_number);
    const std::string text = read_text_file(log);
    EXPECT_THAT(text, HasSubstr("stopped by " + name + " after episode"));
    EXPECT_THAT(text, HasSubstr("continue with: marl train " + std::string(kConfig) + " --out " + run.string() + " --resume"));
    // The files are written and the episode it stopped after is checkpointed.
    const auto summary = nlohmann::json::parse(read_text_file(run / "summary.json"));
    EXPECT_FALSE(summary["finished"].get<bool>());
    const long stopped_after = summary["episodes"].get<long>();
    EXPECT_GT(stopped_after, 0);
    ASSERT_FALSE(checkpoints(run).empty());
    EXPECT_EQ(checkpoints(run).rbegin()->first, stopped_after);
    expect_only_complete_files(run, "after " + name);
    EXPECT_EQ(leftovers(run), std::set<std::string>{});
    ASSERT_EQ(run_train(run, true, Fault{}, dir.path() / (name + "_resume.log")).exit_code, 0);
    expect_same_record(record_of(run), reference, name + ", resumed");
  }
}

// A population (`marl train --seeds 1,2`, both runs in one process) stopped by SIGTERM: every
// run stops between episodes with a checkpoint, the process exits with 143 saying to resume,
// and `--resume` of the same command ends each seed's folder with the records of a population
// that was never stopped.
TEST(Signals, ASigtermStopsEveryRunOfAPopulationResumably) {
  TempDir dir;
  const std::vector<std::string> seeds = {"--seeds", "1,2"};
  const fs::path straight = dir.path() / "straight";
  ASSERT_EQ(exit_status_of(spawn_train(straight, false, Fault{}, dir.path() / "straight.log", {}, kConfig, {}, seeds)), 0)
      << read_text_file(dir.path() / "straight.log");
  const fs::path run = dir.path() / "run";
  const fs::path log = dir.path() / "run.log";
  const pid_t pid = spawn_train(run, false, Fault{}, log, {}, kConfig, {}, seeds);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE(wait_for_checkpoint_after(run / "seed_1", 0)) << "no checkpoint within 60 s";
  ::kill(pid, SIGTERM);
  EXPECT_EQ(exit_status_of(pid), 128 + SIGTERM);
  EXPECT_THAT(read_text_file(log), HasSubstr("stopped by SIGTERM; every run is checkpointed: continue with the same command and --resume"));
  for (const char* seed : {"seed_1", "seed_2"}) {
    const auto summary = nlohmann::json::parse(read_text_file(run / seed / "summary.json"));
    EXPECT_FALSE(summary["finished"].get<bool>()) << seed;
    ASSERT_FALSE(checkpoints(run / seed).empty()) << seed;
    EXPECT_EQ(checkpoints(run / seed).rbegin()->first, summary["episodes"].get<long>()) << seed;
    expect_only_complete_files(run / seed, std::string("after SIGTERM, ") + seed);
  }
  ASSERT_EQ(exit_status_of(spawn_train(run, true, Fault{}, dir.path() / "resume.log", {}, kConfig, {}, seeds)), 0)
      << read_text_file(dir.path() / "resume.log");
  for (const char* seed : {"seed_1", "seed_2"})
    expect_same_record(record_of(run / seed), record_of(straight / seed), std::string("resumed ") + seed);
}

// Whether `signal_number` is pending for `pid` (sent but not yet delivered), from
// /proc/<pid>/status: two signals of one kind sent while the first is pending merge into one.
bool signal_pending(pid_t pid, int signal_number) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  const unsigned long long bit = 1ULL << (signal_number - 1);
  while (std::getline(status, line))
    if (line.rfind("SigPnd:", 0) == 0 || line.rfind("ShdPnd:", 0) == 0)
      if (std::stoull(line.substr(line.find(':') + 1), nullptr, 16) & bit) return true;
  return false;
}

// A second signal does not wait: the process dies of it at once, and the run resumes from its
// newest periodic checkpoint to the uninterrupted result all the same. Fifty updates per step
// make an episode last long enough for the second signal to arrive during it, after the first
// has been delivered.
TEST(Signals, ASecondSignalStopsAtOnce) {
  TempDir dir;
  const std::vector<std::string> slow = {"algo.updates_per_step=50", "trainer.episodes=8", "trainer.eval_every=4"};
  const fs::path straight = dir.path() / "straight";
  ASSERT_EQ(run_train(straight, false, Fault{}, dir.path() / "straight.log", slow).exit_code, 0);
  const fs::path run = dir.path() / "run";
  const pid_t pid = spawn_train(run, false, Fault{}, dir.path() / "run.log", slow, kConfig);
  ASSERT_TRUE(wait_for_checkpoint_after(run, 0));
  ::kill(pid, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (signal_pending(pid, SIGTERM) && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  ::kill(pid, SIGTERM);
  bool killed = false;
  EXPECT_EQ(exit_status_of(pid, &killed), 128 + SIGTERM);
  EXPECT_TRUE(killed) << "it exited by itself: the second SIGTERM did not stop it at once";
  ASSERT_EQ(run_train(run, true, Fault{}, dir.path() / "resume.log", slow).exit_code, 0);
  // Checkpoints by name only: the optimiser archives of this configuration's checkpoints do
  // not show Adam's "exp_avg" in plain text, which is how comparable_payload finds them to skip
  // them (their bytes differ between processes); the records show that training and the
  // evaluations are equal.
  expect_same_record(record_of(run), record_of(straight), "resumed after two signals", /*payloads=*/false);
}

// One writer per run folder: while marl train holds a folder, a second marl train (--resume) and
// marl eval of it are refused at once with an error naming the folder, the holder and its PID.
// A lock left by a killed process is no obstacle.
TEST(Locks, ASecondProcessIsRefusedAtOnceAndADeadHoldersLockIsNoObstacle) {
  TempDir dir;
  const fs::path run = dir.path() / "run";
  const std::vector<std::string> longer = {"trainer.episodes=100000"};
  const pid_t holder = spawn_train(run, false, Fault{}, dir.path() / "holder.log", longer, kConfig);
  ASSERT_TRUE(wait_for_checkpoint_after(run, 0));
  const auto started = std::chrono::steady_clock::now();
  const Invocation second = run_train(run, true, Fault{}, dir.path() / "second.log", longer);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), 20.0);
  EXPECT_EQ(second.exit_code, 1);
  EXPECT_THAT(second.log, HasSubstr(run.string() + " is in use: training (marl train) by PID " + std::to_string(holder)));
  const std::string eval_command = std::string(MARL_BINARY_PATH) + " eval " + run.string() + " 2>&1";
  std::string eval_output;
  FILE* eval = ::popen(eval_command.c_str(), "r");
  ASSERT_NE(eval, nullptr);
  char buffer[512];
  while (std::fgets(buffer, sizeof buffer, eval)) eval_output += buffer;
  EXPECT_NE(::pclose(eval), 0);
  EXPECT_THAT(eval_output, HasSubstr("is in use: training (marl train) by PID " + std::to_string(holder)));
  // The holder dies without releasing anything: the kernel drops its lock.
  ::kill(holder, SIGKILL);
  exit_status_of(holder);
  EXPECT_THAT(read_text_file(run / ".lock"), HasSubstr(std::to_string(holder)));
  const Invocation resumed = run_train(run, true, Fault{}, dir.path() / "resumed.log", {"trainer.episodes=70"});
  EXPECT_EQ(resumed.exit_code, 0) << resumed.log;
}

// A full disk (the MARL_FAULT_ENOSPC_* hook of framework/core/io.cc: every matching write from
// the N-th on fails with ENOSPC): the run exits with the error naming the file, keeps every
// complete file and leaves no temporary behind; once space is free, --resume ends with the
// results and checkpoints of a run that never met the full disk.
TEST(FullDisk, ARunThatFillsTheDiskExitsWithTheErrorAndResumesToTheUninterruptedResult) {
  TempDir dir;
  const fs::path straight = dir.path() / "straight";
  ASSERT_EQ(run_train(straight, false, Fault{}, dir.path() / "straight.log").exit_code, 0);
  const RunRecord reference = record_of(straight);
  struct Case {
    std::string matching;
    int from_write;
  };
  int case_number = 0;
  for (const Case& c : {Case{".ckpt", 4}, Case{"train.csv", 3}, Case{"eval", 2}, Case{"summary.json", 1}}) {
    SCOPED_TRACE(c.matching);
    const fs::path run = dir.path() / ("full_" + std::to_string(++case_number));
    const Invocation full = run_train(run, false, Fault{}, dir.path() / "full.log", {}, kConfig,
                                      {{"MARL_FAULT_ENOSPC_ON_WRITE", std::to_string(c.from_write)},
                                       {"MARL_FAULT_ENOSPC_MATCHING", c.matching}});
    EXPECT_EQ(full.exit_code, 1) << full.log;
    EXPECT_THAT(full.log, HasSubstr("No space left on device"));
    EXPECT_THAT(full.log, ::testing::MatchesRegex("(.|\n)*cannot write [^ ]*" + std::regex_replace(c.matching, std::regex("\\."), "\\.") + "[^ ]*\\.tmp\\.[0-9]+: No space left on device(.|\n)*"));
    expect_only_complete_files(run, "after the full disk");
    EXPECT_EQ(leftovers(run), std::set<std::string>{});
    ASSERT_EQ(run_train(run, true, Fault{}, dir.path() / "freed.log").exit_code, 0);
    expect_same_record(record_of(run), reference, c.matching + ": resumed once space was free");
  }
}

}  // namespace
}  // namespace marl
