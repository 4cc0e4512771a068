#pragma once
// Small helpers shared by the framework tests.

#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>
#include <sys/wait.h>
#include <unistd.h>

#include "framework/config/params.h"
#include "framework/core/error.h"
#include "framework/core/env.h"
#include "framework/core/io.h"
#include "framework/core/learner.h"
#include "framework/train/table_file.h"
#include "framework/train/trainer.h"

namespace marl::testing {

// A fresh folder under the system temp dir, removed when the object dies.
class TempDir {
 public:
  TempDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = std::filesystem::temp_directory_path() /
            ("marl_test_" + std::string(info->test_suite_name()) + "_" + info->name() + "_" + std::to_string(::getpid()));
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path write(const std::string& name, const std::string& contents) const {
    const auto file = path_ / name;
    std::filesystem::create_directories(file.parent_path());
    std::ofstream(file) << contents;
    return file;
  }

 private:
  std::filesystem::path path_;
};

// The message of the marl::Error that `body` throws (fails the test when it throws none).
template <typename Body>
std::string error_of(Body&& body) {
  try {
    body();
  } catch (const marl::Error& error) {
    return error.what();
  }
  ADD_FAILURE() << "expected a marl::Error";
  return "";
}

// --set overrides that make any learner small and quick to warm up, chosen from the keys its
// schema declares (keys relative to [algo]): 16-unit networks, a replay warm-up and batches of 4,
// two minibatches per epoch. For contract tests that run every registered algorithm.
inline std::vector<std::string> small_learner_overrides(const std::vector<config::ParamSpec>& schema) {
  std::vector<std::string> sets;
  for (const auto& spec : schema) {
    if (spec.key == "network.hidden" || spec.key == "actor.hidden" || spec.key == "critic.hidden")
      sets.push_back(spec.key + "=[16]");
    if (spec.key == "replay.warmup") sets.push_back("replay.warmup=4");
    if (spec.key == "batch_size") sets.push_back("batch_size=4");
    if (spec.key == "minibatches") sets.push_back("minibatches=2");
  }
  return sets;
}

// What a learner under test is told: its seed, and 10 planned episodes.
inline LearnerContext learner_context(std::uint64_t seed) {
  LearnerContext context;
  context.seed = seed;
  context.total_episodes = 10;
  return context;
}

// A scenario's spec as a learner sees it (horizon 10).
inline EnvSpec learner_test_spec(int agents, int obs_dim, int actions, int state_dim = 0) {
  EnvSpec spec;
  spec.name = "test";
  spec.num_agents = agents;
  spec.obs_dim = obs_dim;
  spec.num_actions = actions;
  spec.state_dim = state_dim;
  spec.horizon = 10;
  return spec;
}

// Trains `config` (with --set `sets`) into `dir` and returns the mean return of its final greedy
// evaluation (summary.json "final_eval").
inline double final_greedy_return(const std::string& config, const std::vector<std::string>& sets,
                                  const std::filesystem::path& dir) {
  TrainOptions options;
  options.run_dir = dir;
  Trainer(load_experiment(config, sets), options).run();
  const auto summary = nlohmann::json::parse(read_text_file(dir / "summary.json"));
  return summary["final_eval"]["return"]["mean"].get<double>();
}

// A CSV without its wall-clock column, which differs between runs by nature.
inline std::string without_wall_clock(const std::filesystem::path& path) {
  const TableFile table = TableFile::read_all(path);
  std::string out;
  for (const auto& row : table.rows()) {
    for (const auto& column : table.columns())
      if (column != "wall_s")
        if (auto found = row.find(column); found != row.end()) out += column + "=" + found->second + ",";
    out += "\n";
  }
  return out;
}

// A shell command's exit status and its stdout and stderr together (tests that drive the marl
// binary or another program).
struct CommandResult {
  int exit_code = -1;
  std::string output;
};
inline CommandResult run_command(const std::string& command_line) {
  CommandResult result;
  FILE* pipe = ::popen((command_line + " 2>&1").c_str(), "r");
  if (!pipe) return result;
  std::array<char, 4096> buffer;
  while (std::fgets(buffer.data(), buffer.size(), pipe)) result.output += buffer.data();
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return result;
}

}  // namespace marl::testing
