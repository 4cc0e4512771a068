#include "framework/train/population.h"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <memory>
#include <set>
#include <thread>

#include "framework/core/error.h"
#include "framework/core/compute_threads.h"

namespace marl {
namespace fs = std::filesystem;

namespace {

std::uint64_t parse_seed(const std::string& list, const std::string& text) {
  std::uint64_t value = 0;
  const char* end = text.data() + text.size();
  const auto [rest, error] = std::from_chars(text.data(), end, value);
  if (text.empty() || error != std::errc() || rest != end)
    throw Error(fmt::format("--seeds '{}': '{}' is not a seed (allowed: non-negative integers, ranges A-B, "
                            "separated by commas, e.g. 1-8 or 1,3,5-7)",
                            list, text));
  return value;
}

}  // namespace

std::vector<std::uint64_t> parse_seed_list(const std::string& text) {
  std::vector<std::uint64_t> seeds;
  std::set<std::uint64_t> seen;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string item = text.substr(start, comma - start);
    const std::size_t dash = item.find('-');
    std::uint64_t first = 0, last = 0;
    if (dash == std::string::npos) {
      first = last = parse_seed(text, item);
    } else {
      first = parse_seed(text, item.substr(0, dash));
      last = parse_seed(text, item.substr(dash + 1));
      if (last < first) throw Error(fmt::format("--seeds '{}': the range '{}' runs backwards", text, item));
      if (last - first >= 4096) throw Error(fmt::format("--seeds '{}': the range '{}' holds over 4,096 seeds", text, item));
    }
    for (std::uint64_t seed = first; seed <= last; ++seed) {
      if (!seen.insert(seed).second) throw Error(fmt::format("--seeds '{}': seed {} is given twice", text, seed));
      seeds.push_back(seed);
    }
    start = comma + 1;
  }
  return seeds;
}

std::vector<PopulationRun> train_population(const std::string& config, const std::vector<std::string>& overrides,
                                            const std::vector<std::uint64_t>& seeds, const PopulationOptions& options) {
  if (seeds.empty()) throw Error("--seeds: no seed given");
  // Resumed runs' plugins (their plugins.json) before their experiments are resolved, and here
  // rather than in the runs' threads: loading plugins changes the registries.
  if (options.resume && !options.root.empty())
    for (const std::uint64_t seed : seeds) {
      const fs::path run_dir = options.root / fmt::format("seed_{}", seed);
      if (fs::exists(run_dir / "config.toml")) load_recorded_plugins(run_dir);
    }
  // Every run's experiment first, so that an invalid config starts nothing.
  std::vector<Experiment> experiments;
  for (const std::uint64_t seed : seeds) {
    std::vector<std::string> sets = overrides;
    sets.push_back(fmt::format("run.seed={}", seed));
    experiments.push_back(load_experiment(config, sets));
  }
  const fs::path root = options.root.empty() ? fs::path(experiments.front().out_root) / experiments.front().run_name
                                             : options.root;
  if (options.resume && options.root.empty())
    for (const std::uint64_t seed : seeds) {
      const fs::path run_dir = root / fmt::format("seed_{}", seed);
      if (fs::exists(run_dir / "config.toml")) load_recorded_plugins(run_dir);
    }
  const int cores = options.cores > 0 ? options.cores : usable_cores();
  const int run_threads = std::max(1, cores / static_cast<int>(seeds.size()));

  std::vector<PopulationRun> runs(seeds.size());
  std::vector<std::thread> workers;
  for (std::size_t k = 0; k < seeds.size(); ++k) {
    runs[k].seed = seeds[k];
    runs[k].run_dir = root / fmt::format("seed_{}", seeds[k]);
    workers.emplace_back([&, k] {
      try {
        TrainOptions train;
        train.run_dir = runs[k].run_dir;
        train.resume = options.resume;
        train.stop_after_episodes = options.stop_after_episodes;
        train.quiet = true;
        train.compute_threads = std::min(run_threads, experiments[k].trainer.threads);
        runs[k].outcome = Trainer(std::move(experiments[k]), train).run();
      } catch (const std::exception& error) {
        runs[k].error = error.what();
      }
    });
  }
  for (auto& worker : workers) worker.join();
  return runs;
}

}  // namespace marl
