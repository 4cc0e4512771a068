// One update of the multi-agent Q-learner (sample, targets, loss, backward, Adam, target update,
// priority update) at uavbs sizes: 4 agents, observation 126, 47 actions, batch 256. The
// counters give the achieved GFLOP/s (3x the forward FLOPs for the online pass, backward
// included, plus the target and online next-state passes) and, for reference, the machine's
// single-precision matmul throughput through the same libtorch.

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cmath>

#include "algorithms/dqn/dqn_learner.h"
#include "framework/config/loader.h"
#include "framework/core/registry.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/threads.h"
#include "framework/train/episode.h"
#include "framework/train/experiment.h"

namespace marl::algorithms {
namespace {

// Keep freed tensor memory for reuse, as the marl binary does at start-up.
const bool kMallocTuned = nn::tune_malloc_for_tensors();

EnvSpec uavbs_sized_spec() {
  EnvSpec spec;
  spec.name = "bench";
  spec.num_agents = 4;
  spec.obs_dim = 126;
  spec.num_actions = 47;
  spec.horizon = 60;
  return spec;
}

std::unique_ptr<Learner> filled_learner(const std::vector<std::string>& sets, const EnvSpec& spec) {
  config::Table table;
  config::apply_overrides(table, sets);
  const DqnConfig config = DqnConfig::from_params(config::validate_section("algo", dqn_schema(), table));
  LearnerContext context;
  context.seed = 1;
  context.total_episodes = 1000;
  auto learner = make_dqn_learner(spec, config, context);
  Rng rng(2);
  const std::size_t obs = spec.observation_size(), masks = spec.mask_size();
  std::vector<float> observations(obs), next(obs), rewards(spec.num_agents);
  std::vector<std::uint8_t> mask(masks, 1);
  std::vector<int> actions(spec.num_agents);
  for (int i = 0; i < 5000; ++i) {
    for (auto& x : observations) x = static_cast<float>(rng.uniform());
    for (auto& x : next) x = static_cast<float>(rng.uniform());
    for (auto& r : rewards) r = static_cast<float>(rng.normal());
    for (auto& a : actions) a = static_cast<int>(rng.uniform_int(spec.num_actions));
    learner->observe({observations, mask, {}, actions, rewards, next, mask, {}, i % 60 == 59, false});
  }
  return learner;
}

// backend: network.backend, "torch" or "native" (framework/nn/native_mlp.h; its products by
// libxsmm where built, network.native_gemm = "auto"), or "native-blas": the native backend with
// its products by the BLAS (network.native_gemm = "blas").
std::vector<std::string> backend_sets(const std::string& backend) {
  if (backend == "native-blas") return {"network.backend=\"native\"", "network.native_gemm=\"blas\""};
  return {"network.backend=\"" + backend + "\""};
}

void run_update(benchmark::State& state, const std::vector<int>& hidden, bool prioritized, int batch = 256,
                const std::string& backend = "torch") {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const EnvSpec spec = uavbs_sized_spec();
  std::string widths = "[";
  for (std::size_t i = 0; i < hidden.size(); ++i) widths += (i ? "," : "") + std::to_string(hidden[i]);
  widths += "]";
  std::vector<std::string> sets{"network.hidden=" + widths,
                                 std::string("replay.kind=") + (prioritized ? "prioritized" : "uniform"),
                                 "replay.capacity=50000", "replay.warmup=1000", "batch_size=" + std::to_string(batch)};
  for (const std::string& set : backend_sets(backend)) sets.push_back(set);
  auto learner = filled_learner(sets, spec);
  for (auto _ : state) benchmark::DoNotOptimize(learner->update());
  nn::MlpShape shape{spec.obs_dim, hidden, spec.num_actions};
  // Online forward + backward (~3x forward) plus two next-state forwards (Double DQN).
  const double flops = 5.0 * static_cast<double>(nn::mlp_forward_flops(shape)) * batch * spec.num_agents;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

const std::vector<int> kPaperHidden{1024, 1024, 1024, 1024};
void BM_DqnUpdatePaper4x1024Uniform(benchmark::State& state) { run_update(state, kPaperHidden, false); }
void BM_DqnUpdatePaper4x1024Prioritized(benchmark::State& state) { run_update(state, kPaperHidden, true); }
void BM_DqnUpdatePaper4x1024PrioritizedNative(benchmark::State& state) {
  run_update(state, kPaperHidden, true, 256, "native");
}
void BM_DqnUpdatePaper4x1024PrioritizedNativeBlas(benchmark::State& state) {
  run_update(state, kPaperHidden, true, 256, "native-blas");
}
void BM_DqnUpdateCpu2x256Uniform(benchmark::State& state) { run_update(state, {256, 256}, false); }
void BM_DqnUpdateCpu2x256Prioritized(benchmark::State& state) { run_update(state, {256, 256}, true); }
void BM_DqnUpdateCpu2x256UniformNative(benchmark::State& state) { run_update(state, {256, 256}, false, 256, "native"); }
void BM_DqnUpdateCpu2x256PrioritizedNative(benchmark::State& state) {
  run_update(state, {256, 256}, true, 256, "native");
}
void BM_DqnUpdateCpu2x256PrioritizedNativeBlas(benchmark::State& state) {
  run_update(state, {256, 256}, true, 256, "native-blas");
}

// The proposed_cpu preset's learner: 2 x 128 hidden units, batch 64, prioritized replay.
void BM_DqnUpdateCpuPreset2x128Batch64Prioritized(benchmark::State& state) { run_update(state, {128, 128}, true, 64); }
void BM_DqnUpdateCpuPreset2x128Batch64PrioritizedNative(benchmark::State& state) {
  run_update(state, {128, 128}, true, 64, "native");
}
void BM_DqnUpdateCpuPreset2x128Batch64PrioritizedNativeBlas(benchmark::State& state) {
  run_update(state, {128, 128}, true, 64, "native-blas");
}
BENCHMARK(BM_DqnUpdateCpuPreset2x128Batch64Prioritized)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpuPreset2x128Batch64PrioritizedNative)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpuPreset2x128Batch64PrioritizedNativeBlas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

BENCHMARK(BM_DqnUpdatePaper4x1024Uniform)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DqnUpdatePaper4x1024Prioritized)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DqnUpdatePaper4x1024PrioritizedNative)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DqnUpdatePaper4x1024PrioritizedNativeBlas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_DqnUpdateCpu2x256Uniform)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpu2x256Prioritized)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpu2x256UniformNative)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpu2x256PrioritizedNative)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_DqnUpdateCpu2x256PrioritizedNativeBlas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

// The matrix work of a native update alone, what the update cannot go below with this BLAS:
// the same NativeBatchedMlp passes on networks of the same shapes (the online network over
// [s; s'], the target over s', the backward pass over s with each member's gradient norm) on
// random parameters, without replay, targets, loss, Adam or target update. The same FLOP count
// as the update's, so "update / passes" is what the rest of the update costs.
void run_native_passes(benchmark::State& state, const std::vector<int>& hidden, int batch,
                       nn::GemmLibrary library = nn::GemmLibrary::kAuto) {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const EnvSpec spec = uavbs_sized_spec();
  const int members = spec.num_agents;
  const nn::MlpShape shape{spec.obs_dim, hidden, spec.num_actions};
  const nn::NativeBatchedMlp network(members, shape, nn::Activation::kRelu, library);
  Rng rng(4);
  const auto random_values = [&](std::size_t count, double scale) {
    std::vector<float> values(count);
    for (auto& x : values) x = static_cast<float>(rng.uniform(-scale, scale));
    return values;
  };
  // Online, target and gradient tensors: [M, in, out] weights and [M, out] biases per layer.
  std::vector<std::vector<float>> storage;
  const auto tensors = [&](bool random) {
    nn::MlpTensors out;
    for (int layer = 0; layer < network.num_layers(); ++layer) {
      const double scale = 1.0 / std::sqrt(static_cast<double>(network.width(layer)));
      storage.push_back(random ? random_values(members * network.weight_size(layer), scale)
                               : std::vector<float>(members * network.weight_size(layer)));
      out.weights.push_back(storage.back().data());
      storage.push_back(random ? random_values(members * network.bias_size(layer), scale)
                               : std::vector<float>(members * network.bias_size(layer)));
      out.biases.push_back(storage.back().data());
    }
    return out;
  };
  storage.reserve(6 * static_cast<std::size_t>(network.num_layers()));
  const nn::MlpTensors online = tensors(true), target = tensors(true), gradients = tensors(false);
  const std::vector<float> online_input = random_values(static_cast<std::size_t>(members) * 2 * batch * spec.obs_dim, 1.0);
  const std::vector<float> target_input = random_values(static_cast<std::size_t>(members) * batch * spec.obs_dim, 1.0);
  // One TD gradient per row, on the taken action, as the update's.
  std::vector<float> grad_output(static_cast<std::size_t>(members) * batch * spec.num_actions, 0.0f);
  for (std::size_t row = 0; row < grad_output.size() / spec.num_actions; ++row)
    grad_output[row * spec.num_actions + rng.uniform_int(spec.num_actions)] = static_cast<float>(rng.normal()) / batch;
  nn::MlpWorkspace online_workspace, target_workspace;
  std::vector<double> norms(members);
  for (auto _ : state) {
    network.forward_pair(online, online_input.data(), 2 * batch, online_workspace, target, target_input.data(), batch,
                         target_workspace);
    network.backward(online, online_input.data(), batch, online_workspace, grad_output, gradients, norms);
    benchmark::DoNotOptimize(norms.data());
  }
  const double flops = 5.0 * static_cast<double>(nn::mlp_forward_flops(shape)) * batch * spec.num_agents;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}

// The native update's last pass alone (NativeBatchedMlp::finish_update): the Adam step of every
// parameter on its moments and the soft target update, no clipping, on networks of the same
// shapes. It reads and writes memory and computes little; the counter is the bytes it moves
// (parameters, gradients, both moments and the target read, four of them written).
void run_native_finish(benchmark::State& state, const std::vector<int>& hidden) {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const EnvSpec spec = uavbs_sized_spec();
  const int members = spec.num_agents;
  const nn::NativeBatchedMlp network(members, nn::MlpShape{spec.obs_dim, hidden, spec.num_actions}, nn::Activation::kRelu,
                                     nn::GemmLibrary::kAuto);
  Rng rng(5);
  // Per tensor (each layer's weights, then biases): online, target, gradient and both moments.
  std::vector<std::vector<float>> online_values, target_values, gradient_values, first, second;
  nn::MlpTensors online, target;
  std::vector<nn::AdamSlot> adam;
  std::int64_t floats = 0;
  for (int layer = 0; layer < network.num_layers(); ++layer)
    for (const std::int64_t member_size : {network.weight_size(layer), network.bias_size(layer)}) {
      const auto size = static_cast<std::size_t>(members * member_size);
      for (auto* field : {&online_values, &target_values, &gradient_values, &first, &second}) {
        field->emplace_back(size);
        for (auto& x : field->back()) x = static_cast<float>(rng.uniform(-0.1, 0.1));
      }
      for (auto& x : second.back()) x = std::abs(x);
      (member_size == network.bias_size(layer) ? online.biases : online.weights).push_back(online_values.back().data());
      (member_size == network.bias_size(layer) ? target.biases : target.weights).push_back(target_values.back().data());
      adam.push_back({online_values.back().data(), gradient_values.back().data(), first.back().data(),
                      second.back().data(), static_cast<std::int64_t>(size), member_size, 1});
      floats += static_cast<std::int64_t>(size);
    }
  const nn::AdamHyperparameters hyper(1e-4);
  for (auto _ : state) {
    network.finish_update({}, adam, hyper, &target, online, 0.01f);
    for (auto& slot : adam) ++slot.step;
  }
  state.counters["GB/s"] = benchmark::Counter(static_cast<double>(floats) * sizeof(float) * 9 * 1e-9,
                                              benchmark::Counter::kIsIterationInvariantRate);
}

void BM_NativeFinishCpuPreset2x128(benchmark::State& state) { run_native_finish(state, {128, 128}); }
void BM_NativeFinishCpu2x256(benchmark::State& state) { run_native_finish(state, {256, 256}); }
void BM_NativeFinishPaper4x1024(benchmark::State& state) { run_native_finish(state, kPaperHidden); }
BENCHMARK(BM_NativeFinishCpuPreset2x128)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativeFinishCpu2x256)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativeFinishPaper4x1024)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

void BM_NativePassesCpuPreset2x128Batch64(benchmark::State& state) { run_native_passes(state, {128, 128}, 64); }
void BM_NativePassesCpu2x256(benchmark::State& state) { run_native_passes(state, {256, 256}, 256); }
void BM_NativePassesPaper4x1024(benchmark::State& state) { run_native_passes(state, kPaperHidden, 256); }
void BM_NativePassesCpuPreset2x128Batch64Blas(benchmark::State& state) {
  run_native_passes(state, {128, 128}, 64, nn::GemmLibrary::kBlas);
}
void BM_NativePassesCpu2x256Blas(benchmark::State& state) {
  run_native_passes(state, {256, 256}, 256, nn::GemmLibrary::kBlas);
}
void BM_NativePassesPaper4x1024Blas(benchmark::State& state) {
  run_native_passes(state, kPaperHidden, 256, nn::GemmLibrary::kBlas);
}
BENCHMARK(BM_NativePassesCpuPreset2x128Batch64)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativePassesCpu2x256)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativePassesPaper4x1024)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_NativePassesCpuPreset2x128Batch64Blas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativePassesCpu2x256Blas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_NativePassesPaper4x1024Blas)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);

// The timed part of a training phase: 1,200 steps stored first (episodes from seed 100 on,
// exploration stream 3), then whole exploring episodes until 1,000 steps have run per iteration;
// the counter is seconds per 1,000 environment steps.
void time_training_phase(benchmark::State& state, MultiAgentEnv& env, Learner& learner) {
  Rng rng(3);
  std::uint64_t seed = 100;
  for (int stored = 0; stored < 1200;) stored += run_episode(env, learner, ActMode::Explore, rng, seed++, true).steps;
  std::int64_t steps = 0;
  for (auto _ : state) {
    std::int64_t ran = 0;
    while (ran < 1000) ran += run_episode(env, learner, ActMode::Explore, rng, seed++, true).steps;
    steps += ran;
  }
  state.counters["s_per_1000_env_steps"] =
      benchmark::Counter(static_cast<double>(steps) / 1000.0, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}

// The training phase end to end: uavbs with M = 4 UAVs and N = 40 users (observation 126, 47
// actions), the Double DQN learner with [256, 256] hidden units, batch 256, one update per
// environment step, exploring, the replay past its warm-up. Each iteration trains whole episodes
// until 1,000 steps have run; the counter is seconds per 1,000 environment steps, the figure to
// compare with another framework on the same machine.
void run_training_phase(benchmark::State& state, bool prioritized, const std::string& backend = "torch") {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const ScenarioInfo& info = registries().scenarios.get("uavbs");
  config::Table scenario;
  config::apply_overrides(scenario, {"users.count=40", "users.max_count=40", "users.layout=\"per_episode\""});
  auto env = info.make(validate_scenario_table(info, scenario), 1);
  config::Table algo;
  std::vector<std::string> sets{"network.hidden=[256,256]", "batch_size=256", "replay.warmup=1000",
                                 "replay.capacity=50000", "train_every=1", "updates_per_step=1",
                                 std::string("replay.kind=") + (prioritized ? "prioritized" : "uniform")};
  for (const std::string& set : backend_sets(backend)) sets.push_back(set);
  config::apply_overrides(algo, sets);
  LearnerContext context;
  context.seed = 1;
  context.total_episodes = 1000;
  context.threads = static_cast<int>(state.range(0));
  auto learner = make_dqn_learner(env->spec(), DqnConfig::from_params(config::validate_section("algo", dqn_schema(), algo)),
                                  context);
  time_training_phase(state, *env, *learner);
}

void BM_TrainingPhaseUavbs2x256Prioritized(benchmark::State& state) { run_training_phase(state, true); }
void BM_TrainingPhaseUavbs2x256Uniform(benchmark::State& state) { run_training_phase(state, false); }
void BM_TrainingPhaseUavbs2x256PrioritizedNative(benchmark::State& state) { run_training_phase(state, true, "native"); }
void BM_TrainingPhaseUavbs2x256UniformNative(benchmark::State& state) { run_training_phase(state, false, "native"); }
void BM_TrainingPhaseUavbs2x256PrioritizedNativeBlas(benchmark::State& state) {
  run_training_phase(state, true, "native-blas");
}
BENCHMARK(BM_TrainingPhaseUavbs2x256Prioritized)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);
BENCHMARK(BM_TrainingPhaseUavbs2x256Uniform)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);
BENCHMARK(BM_TrainingPhaseUavbs2x256PrioritizedNative)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);
BENCHMARK(BM_TrainingPhaseUavbs2x256UniformNative)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);
BENCHMARK(BM_TrainingPhaseUavbs2x256PrioritizedNativeBlas)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);

// One update of the entity network (network.kind = "entity", framework/nn/entity_network.h) as
// general_cpu.toml trains it: the shared encoder over every user slot, mean+max pooling, the
// per-entity association heads, batch 64, PER, at users.max_count = N slots (40 is the preset's,
// 64 the largest evaluation size) with N users in each layout; the torch backend (the native one
// computes MLPs only). The replay is filled by exploring
// real uavbs episodes (seeds from 100, exploration stream 3), the warm-up kept out of reach so
// that no update runs before the timed ones. GFLOP/s counts 5x the learner's acting FLOPs per
// sample (online forward and backward, and the two next-state passes of Double DQN), comparable
// with BM_TorchMatmul1024 as the MLP update's counter is.
// general_cpu.toml with N users in N slots and `sets` on top: its experiment, an environment and
// its learner (seed 1, 1,000 planned episodes) for the benchmark's thread count.
struct GeneralCpu {
  Experiment experiment;
  std::unique_ptr<MultiAgentEnv> env;
  std::unique_ptr<Learner> learner;
};
GeneralCpu general_cpu(benchmark::State& state, int slots, std::vector<std::string> sets = {}) {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const std::string n = std::to_string(slots);
  sets.push_back("scenario.users.count_range=[" + n + "," + n + "]");
  sets.push_back("scenario.users.max_count=" + n);
  GeneralCpu general{load_experiment("configs/uavbs/general_cpu.toml", sets), nullptr, nullptr};
  general.env = general.experiment.scenario->make(general.experiment.scenario_params, 1);
  LearnerContext context;
  context.seed = 1;
  context.total_episodes = 1000;
  context.threads = static_cast<int>(state.range(0));
  general.learner = make_learner(*general.experiment.algorithm, general.env->spec(), general.experiment.algo_params, context);
  return general;
}

void run_entity_update(benchmark::State& state, int slots) {
  auto [experiment, env, learner] = general_cpu(state, slots, {"algo.replay.capacity=100000", "algo.replay.warmup=100000"});
  Rng rng(3);
  std::uint64_t seed = 100;
  for (int stored = 0; stored < 2000;) stored += run_episode(*env, *learner, ActMode::Explore, rng, seed++, true).steps;
  for (auto _ : state) benchmark::DoNotOptimize(learner->update());
  const double batch = static_cast<double>(experiment.algo_params.get_int("batch_size"));
  const double flops = 5.0 * static_cast<double>(learner->inference_cost().flops_per_step) * batch;
  state.counters["GFLOP/s"] = benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(learner->inference_cost().networks);
}
void BM_EntityUpdateGeneralCpu(benchmark::State& state) { run_entity_update(state, static_cast<int>(state.range(1))); }
BENCHMARK(BM_EntityUpdateGeneralCpu)->ArgsProduct({{1, 2}, {40, 64}})->UseRealTime()->Unit(benchmark::kMillisecond);

// The training phase of general_cpu.toml end to end at N = 40 users in 40 slots: uavbs with its
// general features, a new layout every episode, the entity network (torch backend), batch 64,
// one update every 2 environment steps, exploring, the replay past its warm-up (1,200 stored
// steps from seed 100 on, exploration stream 3, as the MLP training phase). Seconds per 1,000
// environment steps, the figure benchmarks/python_peer/entity_training_phase.py gives.
void BM_TrainingPhaseGeneralCpu(benchmark::State& state) {
  auto general = general_cpu(state, 40);
  time_training_phase(state, *general.env, *general.learner);
}
BENCHMARK(BM_TrainingPhaseGeneralCpu)->Arg(1)->Arg(2)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);

// The machine's matmul throughput through libtorch: [1024 x 1024] x [1024 x 1024] in float.
void BM_TorchMatmul1024(benchmark::State& state) {
  nn::set_torch_threads(static_cast<int>(state.range(0)));
  const auto a = torch::rand({1024, 1024}), b = torch::rand({1024, 1024});
  for (auto _ : state) benchmark::DoNotOptimize(torch::mm(a, b));
  state.counters["GFLOP/s"] = benchmark::Counter(2.0 * 1024 * 1024 * 1024 * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_TorchMatmul1024)->Arg(1)->Arg(2)->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace marl::algorithms
