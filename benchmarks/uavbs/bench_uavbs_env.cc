// The uavbs environment: observation building (candidates, masks, observations), a full step()
// and reset(), for M = 4 UAVs and N in {20, 40, 160, 640} users (users.max_count = N). The
// target is a full step under 2 us at M = 4, N = 40.
//
// The step benchmark replays recorded episodes of seeded random legal joint actions; only the
// step() calls are timed (manual timing), resets between episodes are not.

#include <benchmark/benchmark.h>

#include <chrono>
#include <memory>
#include <vector>

#include "framework/config/loader.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "scenarios/uavbs/uavbs_env.h"

namespace marl::uavbs {
namespace {

std::unique_ptr<UavbsEnv> make_env(int users) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table table;
  config::apply_overrides(table, {"users.count=" + std::to_string(users), "users.max_count=" + std::to_string(users)});
  return std::make_unique<UavbsEnv>(UavbsConfig::from_params(validate_scenario_table(info, table)), 2024);
}

// One episode of random legal joint actions from reset(seed).
std::vector<int> record_episode(UavbsEnv& env, std::uint64_t seed) {
  Rng rng(seed + 17);
  std::vector<int> actions;
  StepView view = env.reset(seed);
  const int M = env.spec().num_agents, A = env.spec().num_actions;
  std::vector<int> joint(M), legal;
  while (!view.terminated && !view.truncated) {
    for (int m = 0; m < M; ++m) {
      legal.clear();
      for (int a = 0; a < A; ++a)
        if (view.action_masks[m * A + a]) legal.push_back(a);
      joint[m] = legal[rng.uniform_int(legal.size())];
    }
    actions.insert(actions.end(), joint.begin(), joint.end());
    view = env.step(joint);
  }
  return actions;
}

void BM_Observation(benchmark::State& state) {
  auto env = make_env(static_cast<int>(state.range(0)));
  env->reset(1);
  for (auto _ : state) {
    const StepView view = env->refresh_observations();
    benchmark::DoNotOptimize(view.observations.data());
    benchmark::ClobberMemory();
  }
}

void BM_Step(benchmark::State& state) {
  auto env = make_env(static_cast<int>(state.range(0)));
  const int M = env->spec().num_agents;
  std::vector<std::vector<int>> episodes;
  for (std::uint64_t e = 0; e < 8; ++e) episodes.push_back(record_episode(*env, e));
  std::size_t episode = 0, position = 0;
  env->reset(episode);
  std::int64_t steps = 0;
  for (auto _ : state) {
    if (position >= episodes[episode].size()) {
      episode = (episode + 1) % episodes.size();
      position = 0;
      env->reset(episode);
    }
    const std::span<const int> joint(episodes[episode].data() + position, M);
    const auto start = std::chrono::steady_clock::now();
    const StepView view = env->step(joint);
    const auto stop = std::chrono::steady_clock::now();
    benchmark::DoNotOptimize(view.rewards.data());
    state.SetIterationTime(std::chrono::duration<double>(stop - start).count());
    position += M;
    ++steps;
  }
  state.SetItemsProcessed(steps);
}

void BM_Reset(benchmark::State& state) {
  auto env = make_env(static_cast<int>(state.range(0)));
  std::uint64_t seed = 0;
  for (auto _ : state) {
    const StepView view = env->reset(seed++);
    benchmark::DoNotOptimize(view.observations.data());
  }
}

void BM_ResetPerEpisodeLayout(benchmark::State& state) {
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table table;
  const int n = static_cast<int>(state.range(0));
  config::apply_overrides(table, {"users.count=" + std::to_string(n), "users.max_count=" + std::to_string(n),
                                  "users.layout=per_episode"});
  UavbsEnv env(UavbsConfig::from_params(validate_scenario_table(info, table)), 2024);
  std::uint64_t seed = 0;
  for (auto _ : state) {
    const StepView view = env.reset(seed++);
    benchmark::DoNotOptimize(view.observations.data());
  }
}

BENCHMARK(BM_Observation)->Arg(20)->Arg(40)->Arg(160)->Arg(640);
BENCHMARK(BM_Step)->Arg(20)->Arg(40)->Arg(160)->Arg(640)->UseManualTime();
BENCHMARK(BM_Reset)->Arg(20)->Arg(40)->Arg(160)->Arg(640);
BENCHMARK(BM_ResetPerEpisodeLayout)->Arg(20)->Arg(40)->Arg(160)->Arg(640);

}  // namespace
}  // namespace marl::uavbs
