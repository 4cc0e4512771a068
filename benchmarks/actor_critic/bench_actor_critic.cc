// One update of each actor-critic learner on a uavbs-sized problem (4 agents, observation 126,
// 47 actions, the sizes of benchmarks/nn), with the paper's sizes (actor 4 x 1024, critic
// 2 x 512) and the cpu presets' (actor and critic 2 x 128, configs/uavbs/*_cpu.toml):
//   MADDPG: one update (critic step, actor step, soft target updates) on a batch of 256 from
//           a replay filled with random transitions; the critic input is the 4 observations
//           and the 4 one-hot actions (692 wide).
//   IAC:    the end-of-episode update from a 60-step episode (returns, actor and critic steps).
// Torch runs on 1 thread (the tests' setting on a shared 2-core machine); MARL_BENCH_THREADS
// overrides it.

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "algorithms/iac/iac_learner.h"
#include "algorithms/maddpg/maddpg_learner.h"
#include "benchmarks/common/synthetic_transitions.h"
#include "framework/nn/threads.h"

namespace marl::algorithms {
namespace {

const bool kMallocTuned = nn::tune_malloc_for_tensors();
const int kThreads = std::getenv("MARL_BENCH_THREADS") ? std::atoi(std::getenv("MARL_BENCH_THREADS")) : 1;

// The observation-only spec the actor-critic benchmarks have always used (no global state).
EnvSpec bench_spec() {
  EnvSpec spec = benchmarks::uavbs_sized_spec();
  spec.state_dim = 0;
  return spec;
}

using Synthetic = benchmarks::SyntheticTransitions;

// The networks of `label`: the paper's (Section V-A, the uavbs presets') or the cpu presets'.
template <typename Config>
void size_networks(Config& config, std::int64_t which) {
  config.actor_hidden = which == 0 ? std::vector<int>{1024, 1024, 1024, 1024} : std::vector<int>{128, 128};
  config.critic_hidden = which == 0 ? std::vector<int>{512, 512} : std::vector<int>{128, 128};
}

const char* label(std::int64_t which) { return which == 0 ? "paper: actor 4x1024, critic 2x512" : "cpu presets: actor 2x128, critic 2x128"; }

void BM_MaddpgUpdate(benchmark::State& state) {
  nn::set_torch_threads(kThreads);
  const EnvSpec spec = bench_spec();
  MaddpgConfig config;
  size_networks(config, state.range(0));
  config.batch_size = 256;
  config.capacity = 2000;
  config.warmup_transitions = 1000;
  MaddpgLearner learner(spec, config, LearnerContext{});
  Synthetic data(spec);
  for (int i = 0; i < 1000; ++i) learner.observe(data.next(false));
  for (auto _ : state) benchmark::DoNotOptimize(learner.update());
  state.SetLabel(std::string(label(state.range(0))) + ", batch 256, " + std::to_string(kThreads) + " thread(s)");
}
BENCHMARK(BM_MaddpgUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

void BM_IacEpisodeUpdate(benchmark::State& state) {
  nn::set_torch_threads(kThreads);
  const EnvSpec spec = bench_spec();
  IacConfig config;
  size_networks(config, state.range(0));
  IacLearner learner(spec, config, LearnerContext{});
  Synthetic data(spec);
  for (auto _ : state) {
    state.PauseTiming();
    for (int t = 0; t < 60; ++t) learner.observe(data.next(t == 59));
    state.ResumeTiming();
    benchmark::DoNotOptimize(learner.end_episode());
  }
  state.SetLabel(std::string(label(state.range(0))) + ", 60-step episode, " + std::to_string(kThreads) + " thread(s)");
}
BENCHMARK(BM_IacEpisodeUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace marl::algorithms
