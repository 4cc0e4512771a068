// The torch-free batched MLP (framework/nn/native_mlp.h) against libtorch on the same
// parameters: outputs against BatchedMlp::forward, gradients against autograd, Adam against
// torch::optim::Adam, for every activation.

#include <gtest/gtest.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include <vector>

#include "framework/core/error.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

constexpr Activation kAllActivations[] = {Activation::kRelu, Activation::kTanh, Activation::kElu,
                                          Activation::kLeakyRelu};

MlpTensors views_of(std::vector<torch::Tensor> weights, std::vector<torch::Tensor> biases) {
  MlpTensors views;
  for (auto& w : weights) views.weights.push_back(w.data_ptr<float>());
  for (auto& b : biases) views.biases.push_back(b.data_ptr<float>());
  return views;
}

MlpTensors parameters_of(BatchedMlp& net) {
  std::vector<torch::Tensor> weights, biases;
  for (int layer = 0; layer < net->num_layers(); ++layer) {
    weights.push_back(net->weight(layer));
    biases.push_back(net->bias(layer));
  }
  return views_of(weights, biases);
}

std::vector<float> values_of(const torch::Tensor& tensor) {
  const torch::Tensor flat = tensor.detach().contiguous().reshape({-1});
  return {flat.data_ptr<float>(), flat.data_ptr<float>() + flat.numel()};
}

void expect_near_relative(const std::vector<float>& actual, const torch::Tensor& expected, const std::string& what) {
  const std::vector<float> reference = values_of(expected);
  ASSERT_EQ(actual.size(), reference.size()) << what;
  float scale = 1e-6f;
  for (const float x : reference) scale = std::max(scale, std::abs(x));
  for (std::size_t i = 0; i < actual.size(); ++i)
    ASSERT_NEAR(actual[i], reference[i], 2e-5f * scale) << what << " at " << i;
}

// Gradient buffers shaped like the network's parameters, every value `fill`.
std::pair<std::vector<torch::Tensor>, std::vector<torch::Tensor>> gradient_buffers(BatchedMlp& net, float fill) {
  std::vector<torch::Tensor> weights, biases;
  for (int layer = 0; layer < net->num_layers(); ++layer) {
    weights.push_back(torch::full_like(net->weight(layer), fill));
    biases.push_back(torch::full_like(net->bias(layer), fill));
  }
  return {weights, biases};
}

BatchedMlpOptions options_for(Activation activation) {
  BatchedMlpOptions options;
  options.members = 3;
  options.shape = MlpShape{9, {16, 12}, 5};
  options.activation = activation;
  options.seed = 4;
  return options;
}

TEST(NativeMlp, ForwardEqualsTheTorchBatchedMlp) {
  for (const Activation activation : kAllActivations) {
    BatchedMlp net(options_for(activation));
    const NativeBatchedMlp native(3, net->options().shape, activation);
    torch::manual_seed(5);
    const torch::Tensor input = torch::randn({3, 11, 9});
    MlpWorkspace workspace;
    const float* output = native.forward(parameters_of(net), input.data_ptr<float>(), 11, workspace);
    const torch::Tensor expected = net->forward(input);
    expect_near_relative(std::vector<float>(output, output + expected.numel()), expected,
                         std::string(activation_name(activation)));
  }
}

TEST(NativeMlp, GradientsEqualTorchAutogradOnTheLeadingRowsOfAForward) {
  // The forward runs over 2 x 8 rows per member (as [s; s'] in a Q-learning update); the loss
  // uses the first 8 only, so backward() must ignore the other rows.
  for (const Activation activation : kAllActivations) {
    BatchedMlp net(options_for(activation));
    const NativeBatchedMlp native(3, net->options().shape, activation);
    torch::manual_seed(6);
    const torch::Tensor input = torch::randn({3, 16, 9});
    const torch::Tensor upstream = torch::randn({3, 8, 5});  // dLoss/dOutput of the first 8 rows

    const torch::Tensor output = net->forward(input.slice(1, 0, 8));
    (output * upstream).sum().backward();

    MlpWorkspace workspace;
    native.forward(parameters_of(net), input.data_ptr<float>(), 16, workspace);
    auto [weight_grads, bias_grads] = gradient_buffers(net, 7.0f);  // overwritten, not accumulated
    const std::vector<float> upstream_values = values_of(upstream);
    std::vector<double> norms(3);
    native.backward(parameters_of(net), input.data_ptr<float>(), 8, workspace, upstream_values,
                    views_of(weight_grads, bias_grads), norms);
    torch::Tensor squared = torch::zeros({3}, torch::kDouble);
    for (int layer = 0; layer < net->num_layers(); ++layer) {
      const std::string what = fmt::format("{} layer {}", activation_name(activation), layer);
      expect_near_relative(values_of(weight_grads[layer]), net->weight(layer).grad(), what + " weight");
      expect_near_relative(values_of(bias_grads[layer]), net->bias(layer).grad(), what + " bias");
      squared += net->weight(layer).grad().to(torch::kDouble).pow(2).sum({1, 2});
      squared += net->bias(layer).grad().to(torch::kDouble).pow(2).sum({1, 2});
    }
    // Each member's gradient norm over all its layers, as clipping uses it.
    for (int member = 0; member < 3; ++member)
      EXPECT_NEAR(norms[member], std::sqrt(squared[member].item<double>()), 1e-5 * norms[member]) << member;
  }
}

TEST(NativeMlp, RefusesABackwardOverMoreRowsThanTheForwardAndMisSizedGradients) {
  BatchedMlp net(options_for(Activation::kRelu));
  const NativeBatchedMlp native(3, net->options().shape, Activation::kRelu);
  const torch::Tensor input = torch::zeros({3, 4, 9});
  MlpWorkspace workspace;
  native.forward(parameters_of(net), input.data_ptr<float>(), 4, workspace);
  auto [weight_grads, bias_grads] = gradient_buffers(net, 0.0f);
  const std::vector<float> upstream(3 * 6 * 5, 1.0f);
  EXPECT_THROW(native.backward(parameters_of(net), input.data_ptr<float>(), 6, workspace, upstream,
                               views_of(weight_grads, bias_grads)),
               Error);
  const std::vector<float> short_upstream(3 * 4 * 5 - 1, 1.0f);
  EXPECT_THROW(native.backward(parameters_of(net), input.data_ptr<float>(), 4, workspace, short_upstream,
                               views_of(weight_grads, bias_grads)),
               Error);
  EXPECT_THROW(NativeBatchedMlp(0, net->options().shape, Activation::kRelu), Error);
}

TEST(NativeMlp, AdamStepsEqualTorchAdam) {
  torch::manual_seed(7);
  torch::Tensor parameter = torch::randn({257}).set_requires_grad(true);
  torch::optim::Adam optimizer({parameter}, torch::optim::AdamOptions(3e-3).betas({0.85, 0.995}).eps(1e-7));
  std::vector<float> native = values_of(parameter), first(257, 0.0f), second(257, 0.0f);
  AdamHyperparameters hyper(3e-3);
  hyper.beta1 = 0.85;
  hyper.beta2 = 0.995;
  hyper.eps = 1e-7;
  for (int step = 1; step <= 25; ++step) {
    const torch::Tensor gradient = torch::randn({257}) * (step % 3 == 0 ? 1e-3 : 1.0);
    parameter.mutable_grad() = gradient.clone();
    optimizer.step();
    const std::vector<float> g = values_of(gradient);
    adam_step(native, g, first, second, step, hyper);
  }
  expect_near_relative(native, parameter, "parameters after 25 Adam steps");
  EXPECT_THROW(adam_step(native, std::vector<float>(3), first, second, 1, hyper), Error);
  EXPECT_THROW(adam_step(native, values_of(parameter), first, second, 0, hyper), Error);
}

TEST(NativeMlp, GemmHandlesEveryTransposeAndAccumulatesWithBeta) {
  torch::manual_seed(8);
  const torch::Tensor a = torch::randn({5, 7}), b = torch::randn({7, 3}), c = torch::randn({5, 3});
  for (const bool transpose_a : {false, true}) {
    for (const bool transpose_b : {false, true}) {
      const torch::Tensor stored_a = transpose_a ? a.t().contiguous() : a;
      const torch::Tensor stored_b = transpose_b ? b.t().contiguous() : b;
      std::vector<float> result = values_of(c);
      gemm(transpose_a, transpose_b, 5, 3, 7, stored_a.data_ptr<float>(), static_cast<int>(stored_a.size(1)),
           stored_b.data_ptr<float>(), static_cast<int>(stored_b.size(1)), 0.5f, result.data(), 3);
      expect_near_relative(result, torch::mm(a, b) + 0.5 * c, fmt::format("transpose {} {}", transpose_a, transpose_b));
    }
  }
}

}  // namespace
}  // namespace marl::nn
