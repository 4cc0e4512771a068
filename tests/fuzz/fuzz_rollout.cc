// Fuzz target: the `marl rollout` actions file reader (scenarios/uavbs/uavbs_inputs.cc,
// read_rollout_actions) driving a uavbs episode: 4 UAVs and 8 users (fewer than the 40 user
// slots, so that absent users' slots are masked).
//
// Input: the actions file, one JSON array of per-agent action indices per line. A line that is
// accepted must hold exactly the indices returned (no wrapped or rounded numbers), each legal,
// and the environment must take the step; an episode that ends starts over.

#include <nlohmann/json.hpp>

#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_inputs.h"
#include "tests/fuzz/fuzz_support.h"

using namespace marl;

namespace {
uavbs::UavbsEnv* env = nullptr;
}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  static const Experiment experiment = load_experiment(MARL_SOURCE_DIR "/configs/uavbs/default.toml",
                                                       {"scenario.users.count=8", "scenario.episode.max_steps=12"});
  static auto instance = experiment.scenario->make(experiment.scenario_params, experiment.seed);
  env = dynamic_cast<uavbs::UavbsEnv*>(instance.get());
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  env->reset(7);
  int number = 0;
  for (const std::string& line : fuzz::split_lines(fuzz::as_text(data, size))) {
    ++number;
    if (env->terminated() || env->truncated()) env->reset(7 + number);
    std::vector<int> actions;
    if (!fuzz::accepted([&] { actions = uavbs::read_rollout_actions(line, "actions:" + std::to_string(number), *env); }))
      continue;
    const int A = env->spec().num_actions;
    fuzz::check(nlohmann::json::parse(line) == nlohmann::json(actions),
                "accepted actions differ from the line: " + line + " -> " + nlohmann::json(actions).dump());
    for (int m = 0; m < env->uav_count(); ++m)
      fuzz::check(actions[m] >= 0 && actions[m] < A && env->action_masks()[m * A + actions[m]],
                  "an accepted action is illegal: " + line);
    env->step(actions);  // legal actions: any exception here is a finding
  }
  env->metrics();
  return 0;
}
