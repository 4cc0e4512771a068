#pragma once
// Small helpers shared by the framework tests.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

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
