#pragma once
// Small helpers shared by the framework tests.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>
#include <unistd.h>

#include "framework/config/params.h"
#include "framework/core/error.h"
#include "framework/train/table_file.h"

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
// short on-policy rollouts. For contract tests that run every registered algorithm.
inline std::vector<std::string> small_learner_overrides(const std::vector<config::ParamSpec>& schema) {
  std::vector<std::string> sets;
  for (const auto& spec : schema) {
    if (spec.key == "network.hidden" || spec.key == "actor.hidden" || spec.key == "critic.hidden")
      sets.push_back(spec.key + "=[16]");
    if (spec.key == "replay.warmup") sets.push_back("replay.warmup=4");
    if (spec.key == "batch_size") sets.push_back("batch_size=4");
    if (spec.key == "minibatches") sets.push_back("minibatches=2");
    if (spec.key == "rollout_steps") sets.push_back("rollout_steps=8");
  }
  return sets;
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

}  // namespace marl::testing
