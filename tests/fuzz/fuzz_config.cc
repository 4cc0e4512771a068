// Fuzz target: loading a config file with `extends` over several files, `--set` overrides and
// validation against the declared parameters of the trainer, the uavbs and matrix_game
// scenarios and the dqn and random algorithms (framework/config, framework/train/experiment.cc).
//
// Input: up to four parts separated by lines "%%" (fuzz_support.h): config.toml, base.toml,
// presets/other.toml (so `extends` can name one, two or all of them, relative to the including
// file) and one `--set key=value` per line. An accepted config must also build its scenario
// (the cross-key checks of UavbsConfig::from_params) and its learner's settings, and its
// resolved config.toml must load back to the same document (what --resume and `marl eval` read).

#include "algorithms/dqn/dqn_config.h"
#include "framework/config/loader.h"
#include "framework/config/value.h"
#include "framework/train/experiment.h"
#include "tests/fuzz/fuzz_support.h"
#include "tests/fuzz/fuzz_registry.h"

using namespace marl;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::register_validation_only_algorithms();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto parts = fuzz::split_parts(fuzz::as_text(data, size), 4);
  const auto& dir = fuzz::scratch_dir();
  const char* names[] = {"config.toml", "base.toml", "presets/other.toml"};
  for (std::size_t i = 0; i < 3; ++i) {
    std::filesystem::remove(dir / names[i]);
    if (i < parts.size()) fuzz::write_file(dir / names[i], parts[i]);
  }
  const std::vector<std::string> overrides = parts.size() > 3 ? fuzz::split_lines(parts[3]) : std::vector<std::string>{};

  Experiment experiment;
  if (!fuzz::accepted([&] {
        experiment = load_experiment((dir / "config.toml").string(), overrides);
        fuzz::build_settings(experiment);
      }))
    return 0;
  fuzz::check_resolved_round_trip(experiment, dir / "resolved.toml");
  return 0;
}
