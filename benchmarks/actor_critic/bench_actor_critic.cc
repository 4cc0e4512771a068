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
#include "framework/nn/threads.h"

namespace marl::algorithms {
namespace {

const bool kMallocTuned = nn::tune_malloc_for_tensors();
const int kThreads = std::getenv("MARL_BENCH_THREADS") ? std::atoi(std::getenv("MARL_BENCH_THREADS")) : 1;

EnvSpec bench_spec() {
  EnvSpec spec;
  spec.name = "bench";
  spec.num_agents = 4;
  spec.obs_dim = 126;
  spec.num_actions = 47;
  spec.horizon = 60;
  return spec;
}

// Random transitions with every action legal except a random ~third.
struct Synthetic {
  explicit Synthetic(const EnvSpec& spec) : spec(spec), rng(7) {
    observations.resize(spec.observation_size());
    next_observations.resize(spec.observation_size());
    masks.resize(spec.mask_size());
    next_masks.resize(spec.mask_size());
    actions.resize(spec.num_agents);
    rewards.resize(spec.num_agents);
  }
  TransitionView next(bool last) {
    for (auto& v : observations) v = static_cast<float>(rng.uniform(-1, 1));
    for (auto& v : next_observations) v = static_cast<float>(rng.uniform(-1, 1));
    for (auto* m : {&masks, &next_masks})
      for (std::size_t i = 0; i < m->size(); ++i) (*m)[i] = i % spec.num_actions == 0 || rng.uniform() < 0.67;
    for (int a = 0; a < spec.num_agents; ++a) {
      int action;
      do action = static_cast<int>(rng.uniform_int(spec.num_actions));
      while (!masks[static_cast<std::size_t>(a) * spec.num_actions + action]);
      actions[a] = action;
      rewards[a] = static_cast<float>(rng.uniform(-1, 1));
    }
    return {observations, masks, {}, actions, rewards, next_observations, next_masks, {}, false, last};
  }
  EnvSpec spec;
  Rng rng;
  std::vector<float> observations, next_observations, rewards;
  std::vector<std::uint8_t> masks, next_masks;
  std::vector<int> actions;
};

const char* label(std::int64_t which) { return which == 0 ? "paper: actor 4x1024, critic 2x512" : "cpu presets: actor 2x128, critic 2x128"; }

void BM_MaddpgUpdate(benchmark::State& state) {
  nn::set_torch_threads(kThreads);
  const EnvSpec spec = bench_spec();
  MaddpgConfig config;
  if (state.range(0) == 1) config.actor_hidden = config.critic_hidden = {128, 128};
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
  if (state.range(0) == 1) config.actor_hidden = config.critic_hidden = {128, 128};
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
