// Every preset shipped in configs/ loads and validates (run configs through load_experiment,
// sweep files through load_sweep), so a renamed key or a broken extends never ships.

#include <gtest/gtest.h>

#include <filesystem>

#include "framework/config/loader.h"
#include "framework/core/error.h"
#include "framework/core/plugin.h"
#include "framework/train/experiment.h"
#include "framework/experiments/sweep.h"

namespace marl {
namespace {

TEST(Presets, EveryShippedConfigValidates) {
  load_plugin(MARL_EXAMPLE_PLUGIN_PATH);  // configs/examples/ uses the example plugin's scenario
  int run_configs = 0, sweeps = 0;
  for (const auto& entry : std::filesystem::recursive_directory_iterator("configs")) {
    if (!entry.is_regular_file() || entry.path().extension() != ".toml") continue;
    const std::string path = entry.path().string();
    const config::Table tree = config::load_config_file(path);
    try {
      if (tree.count("sweep")) {
        EXPECT_FALSE(load_sweep(path).runs.empty()) << path;
        ++sweeps;
      } else if (tree.count("scenario") && tree.at("scenario").is_table() && tree.at("scenario").as_table().count("name")) {
        load_experiment(path, {});
        ++run_configs;
      }
      // Anything else is a fragment meant for extends (cpu.toml, without a scenario name): it
      // must at least parse.
    } catch (const Error& error) {
      ADD_FAILURE() << path << ": " << error.what();
    }
  }
  std::printf("validated %d run configs and %d sweeps\n", run_configs, sweeps);
  EXPECT_GT(run_configs, 20);
  EXPECT_GT(sweeps, 0);
}

}  // namespace
}  // namespace marl
