// One batched MLP over M agents against M separate torch::nn::Sequential networks and against
// the torch-free kernels of native_mlp.h (BM_Native*): a training
// step (forward, backward, Adam) on a batch of 256 per agent, and the batch-1 forward pass of
// acting. Two shapes: the uavbs-sized [1024 x 4] network (in 126, out 47) and a small [128, 128]
// one, each with torch on 2 threads and on 1. GFLOP/s counts matmul and bias work only: 3 forward passes per
// training step (the backward pass computes gradients for inputs and weights, about twice the
// forward work); activations and Adam's per-parameter update are not counted.
//
// glibc malloc is tuned to keep freed tensor memory (nn::tune_malloc_for_tensors, as a trainer
// should do at startup); set MARL_BENCH_DEFAULT_MALLOC=1 to measure with glibc's defaults.

#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "framework/nn/mlp_shape.h"
#include "framework/nn/threads.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

const bool kMallocTuned = std::getenv("MARL_BENCH_DEFAULT_MALLOC") == nullptr && tune_malloc_for_tensors();

constexpr int kAgents = 4;
constexpr int kTrainBatch = 256;

MlpShape shape_for(std::int64_t which) {
  if (which == 0) return MlpShape{126, {1024, 1024, 1024, 1024}, 47};
  return MlpShape{126, {128, 128}, 47};
}

const char* shape_label(std::int64_t which) { return which == 0 ? "hidden 4x1024" : "hidden 2x128"; }

torch::nn::Sequential make_sequential(const MlpShape& shape) {
  torch::nn::Sequential net;
  const std::vector<int> widths = shape.widths();
  for (std::size_t layer = 0; layer + 1 < widths.size(); ++layer) {
    net->push_back(torch::nn::Linear(widths[layer], widths[layer + 1]));
    if (layer + 2 < widths.size()) net->push_back(torch::nn::ReLU());
  }
  return net;
}

// Arguments {shape, torch threads}: both shapes with 2 threads (the project's setting) and with
// 1 (on a 2-core machine shared with other work, OpenMP's 2-thread barriers can wait for a core
// the other work holds, which costs the many small ops of a training step dearly).
void shapes_and_threads(benchmark::internal::Benchmark* benchmark) {
  benchmark->ArgNames({"shape", "threads"});
  for (const int shape : {0, 1})
    for (const int threads : {2, 1}) benchmark->Args({shape, threads});
}

void report_flops(benchmark::State& state, double flops_per_iteration, const char* label) {
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops_per_iteration * static_cast<double>(state.iterations()) / 1e9, benchmark::Counter::kIsRate);
  state.SetLabel(std::string(label) + (kMallocTuned ? "" : ", default malloc"));
}

void BM_BatchedTrainStep(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  BatchedMlp net(BatchedMlpOptions{kAgents, shape, Activation::kRelu, 1});
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(1e-4));
  const torch::Tensor input = torch::randn({kAgents, kTrainBatch, shape.input_dim});
  const torch::Tensor target = torch::randn({kAgents, kTrainBatch, shape.output_dim});
  for (auto _ : state) {
    adam.zero_grad();
    torch::Tensor loss = (net->forward(input) - target).pow(2).mean();
    loss.backward();
    adam.step();
    benchmark::DoNotOptimize(loss.data_ptr());
  }
  report_flops(state, 3.0 * kAgents * kTrainBatch * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_BatchedTrainStep)->Apply(shapes_and_threads)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_SeparateTrainStep(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  std::vector<torch::nn::Sequential> nets;
  std::vector<torch::optim::Adam> optimizers;
  std::vector<torch::Tensor> inputs, targets;
  for (int agent = 0; agent < kAgents; ++agent) {
    nets.push_back(make_sequential(shape));
    optimizers.emplace_back(nets.back()->parameters(), torch::optim::AdamOptions(1e-4));
    inputs.push_back(torch::randn({kTrainBatch, shape.input_dim}));
    targets.push_back(torch::randn({kTrainBatch, shape.output_dim}));
  }
  for (auto _ : state) {
    for (int agent = 0; agent < kAgents; ++agent) {
      optimizers[agent].zero_grad();
      torch::Tensor loss = (nets[agent]->forward(inputs[agent]) - targets[agent]).pow(2).mean();
      loss.backward();
      optimizers[agent].step();
      benchmark::DoNotOptimize(loss.data_ptr());
    }
  }
  report_flops(state, 3.0 * kAgents * kTrainBatch * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_SeparateTrainStep)->Apply(shapes_and_threads)->Unit(benchmark::kMillisecond)->UseRealTime();

// The same training step through the torch-free kernels (native_mlp.h) on the same network's
// parameters: forward, backward to the weights, Adam.
void BM_NativeTrainStep(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  BatchedMlp net(BatchedMlpOptions{kAgents, shape, Activation::kRelu, 1});
  const NativeBatchedMlp native(kAgents, shape, Activation::kRelu, GemmLibrary::kAuto);
  const AdamHyperparameters hyper(1e-4);
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(hyper.learning_rate));
  const torch::Tensor input = torch::randn({kAgents, kTrainBatch, shape.input_dim});
  const torch::Tensor target = torch::randn({kAgents, kTrainBatch, shape.output_dim});
  const float* target_values = target.data_ptr<float>();
  MlpWorkspace workspace;
  std::vector<float> grad_output(static_cast<std::size_t>(target.numel()));
  const MlpTensors parameters = native_parameters(*net), gradients = native_gradients(*net);
  const float scale = 2.0f / static_cast<float>(target.numel());
  for (auto _ : state) {
    const float* output = native.forward(parameters, input.data_ptr<float>(), kTrainBatch, workspace);
    for (std::size_t i = 0; i < grad_output.size(); ++i) grad_output[i] = scale * (output[i] - target_values[i]);
    native.backward(parameters, input.data_ptr<float>(), kTrainBatch, workspace, grad_output, gradients);
    native_adam_step(adam, hyper);
    benchmark::DoNotOptimize(output);
  }
  report_flops(state, 3.0 * kAgents * kTrainBatch * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_NativeTrainStep)->Apply(shapes_and_threads)->Unit(benchmark::kMillisecond)->UseRealTime();

// Acting: one observation per agent, no gradient.
void BM_BatchedActForward(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  BatchedMlp net(BatchedMlpOptions{kAgents, shape, Activation::kRelu, 1});
  const torch::Tensor input = torch::randn({kAgents, 1, shape.input_dim});
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    torch::Tensor q = net->forward(input);
    benchmark::DoNotOptimize(q.data_ptr());
  }
  report_flops(state, kAgents * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_BatchedActForward)->Apply(shapes_and_threads)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_NativeActForward(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  BatchedMlp net(BatchedMlpOptions{kAgents, shape, Activation::kRelu, 1});
  const NativeBatchedMlp native(kAgents, shape, Activation::kRelu, GemmLibrary::kAuto);
  const torch::Tensor input = torch::randn({kAgents, 1, shape.input_dim});
  MlpWorkspace workspace;
  const MlpTensors parameters = native_parameters(*net);
  for (auto _ : state) benchmark::DoNotOptimize(native.forward(parameters, input.data_ptr<float>(), 1, workspace));
  report_flops(state, kAgents * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_NativeActForward)->Apply(shapes_and_threads)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_SeparateActForward(benchmark::State& state) {
  set_torch_threads(static_cast<int>(state.range(1)));
  const MlpShape shape = shape_for(state.range(0));
  std::vector<torch::nn::Sequential> nets;
  for (int agent = 0; agent < kAgents; ++agent) nets.push_back(make_sequential(shape));
  const torch::Tensor input = torch::randn({1, shape.input_dim});
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    for (auto& net : nets) {
      torch::Tensor q = net->forward(input);
      benchmark::DoNotOptimize(q.data_ptr());
    }
  }
  report_flops(state, kAgents * static_cast<double>(mlp_forward_flops(shape)), shape_label(state.range(0)));
}
BENCHMARK(BM_SeparateActForward)->Apply(shapes_and_threads)->Unit(benchmark::kMicrosecond)->UseRealTime();

}  // namespace
}  // namespace marl::nn
