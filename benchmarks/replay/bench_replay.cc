// Replay sampling cost: uniform sampling against prioritised sampling plus the priority update
// that follows every learning step (capacity 100k, batch 256), and the cost of gathering a
// sampled batch of uavbs-sized transitions into contiguous buffers.

#include <benchmark/benchmark.h>

#include <vector>

#include "framework/core/rng.h"
#include "framework/replay/replay_buffer.h"
#include "framework/replay/replay_storage.h"
#include "framework/replay/samplers.h"

namespace marl {
namespace {

constexpr std::size_t kCapacity = 100000;
constexpr std::size_t kBatch = 256;
constexpr int kAgents = 4;

void BM_UniformSample(benchmark::State& state) {
  UniformSampler sampler;
  Rng rng(1);
  SampledIndices out;
  for (auto _ : state) {
    sampler.sample(kCapacity, kBatch, rng, 1.0, out);
    benchmark::DoNotOptimize(out.slots.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kBatch));
}
BENCHMARK(BM_UniformSample);

// A full sampler whose priorities have been spread out by earlier updates.
PrioritizedSampler filled_sampler(PriorityMode mode, Rng& rng) {
  PrioritizedConfig config;
  config.mode = mode;
  PrioritizedSampler sampler(kCapacity, kAgents, config);
  for (std::size_t slot = 0; slot < kCapacity; ++slot) sampler.on_add(slot);
  std::vector<std::size_t> slots(kCapacity);
  std::vector<float> td(kCapacity);
  for (std::size_t slot = 0; slot < kCapacity; ++slot) {
    slots[slot] = slot;
    td[slot] = static_cast<float>(rng.uniform() * 2.0);
  }
  for (std::size_t g = 0; g < sampler.groups(); ++g) sampler.update_priorities(g, slots, td);
  return sampler;
}

// Sampling (with importance weights) followed by the update of the sampled priorities, as one
// learning step does it. Shared mode: one tree, TD errors of all agents [N, B] reduced by max.
// Per-agent mode: one tree per agent, each agent samples and updates its own batch.
void BM_PrioritizedSampleAndUpdate(benchmark::State& state) {
  const auto mode = static_cast<PriorityMode>(state.range(0));
  Rng rng(2);
  PrioritizedSampler sampler = filled_sampler(mode, rng);
  SampledIndices out;
  const bool shared = mode != PriorityMode::kPerAgent;
  std::vector<float> td((shared ? kAgents : 1) * kBatch);
  for (auto _ : state) {
    sampler.sample(kCapacity, kBatch, rng, 0.4, out);
    for (float& error : td) error = static_cast<float>(rng.uniform() * 2.0);
    for (std::size_t g = 0; g < sampler.groups(); ++g) sampler.update_priorities(g, out.group_slots(g), td);
    benchmark::DoNotOptimize(out.weights.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kBatch * sampler.groups()));
  state.SetLabel(std::string(priority_mode_name(mode)));
}
BENCHMARK(BM_PrioritizedSampleAndUpdate)
    ->Arg(static_cast<int>(PriorityMode::kSharedMax))
    ->Arg(static_cast<int>(PriorityMode::kPerAgent));

void BM_PrioritizedSampleOnly(benchmark::State& state) {
  Rng rng(3);
  PrioritizedSampler sampler = filled_sampler(PriorityMode::kSharedMax, rng);
  SampledIndices out;
  for (auto _ : state) {
    sampler.sample(kCapacity, kBatch, rng, 0.4, out);
    benchmark::DoNotOptimize(out.weights.data());
  }
  state.SetItemsProcessed(state.iterations() * static_cast<std::int64_t>(kBatch));
}
BENCHMARK(BM_PrioritizedSampleOnly);

// Gathering a batch of 256 uavbs-sized transitions (4 agents, 126 observations, 47 actions)
// from a 20k-slot storage in agent-major layout, ready to become [M, B, in] tensors.
void BM_GatherAgentMajor(benchmark::State& state) {
  constexpr int kObs = 126, kActions = 47, kState = 64;
  constexpr std::size_t kSlots = 20000;
  ReplayStorage storage(kSlots, kAgents, kObs, kActions, kState);
  std::vector<float> obs(kAgents * kObs, 0.5f), state_values(kState, 0.25f), rewards(kAgents, 1.0f);
  std::vector<std::uint8_t> masks(kAgents * kActions, 1);
  std::vector<int> actions(kAgents, 3);
  for (std::size_t i = 0; i < kSlots; ++i)
    storage.add(TransitionView{obs, masks, state_values, actions, rewards, obs, masks, state_values, false, false});
  UniformSampler sampler;
  Rng rng(4);
  SampledIndices indices;
  ReplayBatch batch;
  for (auto _ : state) {
    sampler.sample(storage.size(), kBatch, rng, 1.0, indices);
    storage.gather(indices.gather_indices(), BatchLayout::kAgentMajor, batch);
    benchmark::DoNotOptimize(batch.observations.data());
  }
  const std::size_t bytes_per_transition =
      2 * (kAgents * kObs * sizeof(float) + kAgents * kActions + kState * sizeof(float)) +
      kAgents * (sizeof(int) + sizeof(float)) + 2;
  state.SetBytesProcessed(state.iterations() * static_cast<std::int64_t>(kBatch * bytes_per_transition));
}
BENCHMARK(BM_GatherAgentMajor);

}  // namespace
}  // namespace marl
