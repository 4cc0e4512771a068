// One update of VDN and of QMIX on a uavbs-sized problem (benchmarks/common: 4 agents,
// observation 126, 47 actions, state 504), Double-Q targets and prioritized replay, at the paper's
// size (Q-networks 4 x 1024, batch 256; configs/uavbs/vdn.toml) and the cpu presets' (2 x 128,
// batch 64; configs/uavbs/vdn_cpu.toml), from a replay filled with random transitions. QMIX's
// mixer: 32 wide, hypernetworks with a 64-unit hidden layer. BM_VdnUpdateNative is VDN with
// network.backend = "native". Torch and the native kernels run on 1 thread (the presets'
// setting); MARL_BENCH_THREADS overrides it.

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>
#include <string>

#include "algorithms/value_decomposition/value_decomposition_learner.h"
#include "benchmarks/common/synthetic_transitions.h"
#include "framework/nn/threads.h"

namespace marl::algorithms {
namespace {

const bool kMallocTuned = nn::tune_malloc_for_tensors();
const int kThreads = std::getenv("MARL_BENCH_THREADS") ? std::atoi(std::getenv("MARL_BENCH_THREADS")) : 1;

void update_benchmark(benchmark::State& state, MixerKind mixer, NetworkBackend backend = NetworkBackend::Torch) {
  nn::set_torch_threads(kThreads);
  const EnvSpec spec = benchmarks::uavbs_sized_spec();
  ValueDecompositionConfig config;
  config.mixer = mixer;
  config.backend = backend;
  const bool cpu = state.range(0) == 1;
  config.hidden = cpu ? std::vector<int>{128, 128} : std::vector<int>{1024, 1024, 1024, 1024};
  config.batch_size = cpu ? 64 : 256;
  config.capacity = 2000;
  config.warmup_transitions = 1000;
  ValueDecompositionLearner<PrioritizedSampler> learner(spec, config, LearnerContext{});
  benchmarks::SyntheticTransitions data(spec);
  for (int i = 0; i < 1000; ++i) learner.observe(data.next(false));
  for (auto _ : state) benchmark::DoNotOptimize(learner.update());
  state.SetLabel(std::string(cpu ? "cpu preset: 2x128, batch 64" : "paper: 4x1024, batch 256") + ", " +
                 std::to_string(kThreads) + " thread(s)" + (backend == NetworkBackend::Native ? ", native" : ""));
}

void BM_VdnUpdate(benchmark::State& state) { update_benchmark(state, MixerKind::Vdn); }
void BM_VdnUpdateNative(benchmark::State& state) { update_benchmark(state, MixerKind::Vdn, NetworkBackend::Native); }
void BM_QmixUpdate(benchmark::State& state) { update_benchmark(state, MixerKind::Qmix); }
BENCHMARK(BM_VdnUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_VdnUpdateNative)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_QmixUpdate)->ArgName("cpu")->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace marl::algorithms
