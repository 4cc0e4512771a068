// One update of IPPO and of MAPPO on a uavbs-sized problem (benchmarks/common: 4 agents,
// observation 126, 47 actions, state 504): the round of the presets, 8 environment copies of
// 60 steps (480 joint transitions), 5 epochs of 2 minibatches, at the paper-sized networks of
// configs/uavbs/ippo.toml (actor 4 x 1024, critic 2 x 512) and the cpu presets' (2 x 128). Torch
// runs on 1 thread; MARL_BENCH_THREADS overrides it.

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>
#include <string>

#include "algorithms/ppo/ppo_learner.h"
#include "benchmarks/common/synthetic_transitions.h"
#include "framework/nn/threads.h"

namespace marl::algorithms {
namespace {

const bool kMallocTuned = nn::tune_malloc_for_tensors();
const int kThreads = std::getenv("MARL_BENCH_THREADS") ? std::atoi(std::getenv("MARL_BENCH_THREADS")) : 1;

void update_benchmark(benchmark::State& state, CriticInput input) {
  nn::set_torch_threads(kThreads);
  const EnvSpec spec = benchmarks::uavbs_sized_spec();
  PpoConfig config;
  config.critic_input = input;
  const bool cpu = state.range(0) == 1;
  config.actor_hidden = cpu ? std::vector<int>{128, 128} : std::vector<int>{1024, 1024, 1024, 1024};
  config.critic_hidden = cpu ? std::vector<int>{128, 128} : std::vector<int>{512, 512};
  config.num_envs = 8;
  config.epochs = 5;
  config.minibatches = 2;
  PpoLearner learner(spec, config, LearnerContext{});
  benchmarks::SyntheticTransitions data(spec);
  for (auto _ : state) {
    state.PauseTiming();
    for (int copy = 0; copy < 8; ++copy)
      for (int t = 0; t < 60; ++t) learner.observe(data.next(t == 59, copy));
    state.ResumeTiming();
    benchmark::DoNotOptimize(learner.update());
  }
  state.SetLabel(std::string(cpu ? "cpu preset: 2x128" : "paper: actor 4x1024, critic 2x512") +
                 ", 8 x 60 transitions, 5 epochs x 2 minibatches, " + std::to_string(kThreads) + " thread(s)");
}

void BM_IppoUpdate(benchmark::State& state) { update_benchmark(state, CriticInput::Observation); }
void BM_MappoUpdate(benchmark::State& state) { update_benchmark(state, CriticInput::State); }
BENCHMARK(BM_IppoUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_MappoUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace marl::algorithms
