// Fuzz target: `--set key=value` overrides (framework/config/loader.cc apply_override and
// parse_override_value) on a shipped preset, configs/uavbs/proposed_cpu.toml (uavbs + dqn, with
// its three-level `extends`), then validation as in `marl train`.
//
// Input: one override per line. An accepted result must build its scenario and dqn settings,
// and its resolved config.toml must load back to the same document.

#include "framework/config/loader.h"
#include "framework/train/experiment.h"
#include "tests/fuzz/fuzz_registry.h"
#include "tests/fuzz/fuzz_support.h"

using namespace marl;

namespace {
const std::string kPreset = MARL_SOURCE_DIR "/configs/uavbs/proposed_cpu.toml";
config::Table preset_tree;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::register_validation_only_algorithms();
  preset_tree = config::load_config_file(kPreset);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto overrides = fuzz::split_lines(fuzz::as_text(data, size));
  Experiment experiment;
  if (!fuzz::accepted([&] {
        config::Table tree = preset_tree;
        config::apply_overrides(tree, overrides);
        experiment = experiment_from_tree(tree, kPreset);
        fuzz::build_settings(experiment);
      }))
    return 0;
  fuzz::check_resolved_round_trip(experiment, fuzz::scratch_dir() / "resolved.toml");
  return 0;
}
