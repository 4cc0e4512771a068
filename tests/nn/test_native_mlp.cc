// The torch-free batched MLP (framework/nn/native_mlp.h) against libtorch on the same
// parameters: outputs against BatchedMlp::forward, gradients against autograd, Adam against
// torch::optim::Adam, for every activation and with every matrix-product library of the build;
// and gemm() itself against products summed by hand.

#include <gtest/gtest.h>
#include <fmt/format.h>
#include <torch/torch.h>

#include <random>
#include <vector>

#include "framework/core/error.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

constexpr Activation kAllActivations[] = {Activation::kRelu, Activation::kTanh, Activation::kElu,
                                          Activation::kLeakyRelu};

// The matrix-product libraries this build has: the BLAS, and libxsmm where built.
std::vector<GemmLibrary> built_gemm_libraries() {
  if (libxsmm_built()) return {GemmLibrary::kBlas, GemmLibrary::kLibxsmm};
  return {GemmLibrary::kBlas};
}
const char* library_name(GemmLibrary library) { return library == GemmLibrary::kLibxsmm ? "libxsmm" : "blas"; }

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
  for (const GemmLibrary library : built_gemm_libraries())
  for (const Activation activation : kAllActivations) {
    SCOPED_TRACE(library_name(library));
    BatchedMlp net(options_for(activation));
    const NativeBatchedMlp native(3, net->options().shape, activation, library);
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
  for (const GemmLibrary library : built_gemm_libraries())
  for (const Activation activation : kAllActivations) {
    SCOPED_TRACE(library_name(library));
    BatchedMlp net(options_for(activation));
    const NativeBatchedMlp native(3, net->options().shape, activation, library);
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
  const NativeBatchedMlp native(3, net->options().shape, Activation::kRelu, GemmLibrary::kAuto);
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
  EXPECT_THROW(NativeBatchedMlp(0, net->options().shape, Activation::kRelu, GemmLibrary::kAuto), Error);
}

// c = op(a) op(b) + beta c summed by hand in double, for row-major a, b, c with row strides.
std::vector<float> product_by_hand(bool transpose_a, bool transpose_b, int rows, int cols, int inner,
                                   const std::vector<float>& a, int lda, const std::vector<float>& b, int ldb,
                                   float beta, std::vector<float> c, int ldc) {
  for (int i = 0; i < rows; ++i)
    for (int j = 0; j < cols; ++j) {
      double sum = 0.0;
      for (int k = 0; k < inner; ++k) {
        const float a_ik = transpose_a ? a[k * lda + i] : a[i * lda + k];
        const float b_kj = transpose_b ? b[j * ldb + k] : b[k * ldb + j];
        sum += static_cast<double>(a_ik) * b_kj;
      }
      c[i * ldc + j] = static_cast<float>(sum + beta * static_cast<double>(c[i * ldc + j]));
    }
  return c;
}

TEST(NativeMlp, EveryLibrarysProductEqualsTheProductByHandForEveryTranspositionStrideAndBeta) {
  // Odd sizes (no kernel's natural block), row strides wider than the rows (the padding must be
  // neither read nor written), both betas libxsmm takes and one it hands to the BLAS.
  std::mt19937 generator(11);
  std::normal_distribution<float> normal;
  const int rows = 13, cols = 7, inner = 19, pad = 3;
  for (const GemmLibrary library : built_gemm_libraries())
    for (const bool transpose_a : {false, true})
      for (const bool transpose_b : {false, true})
        for (const float beta : {0.0f, 1.0f, 0.5f}) {
          SCOPED_TRACE(fmt::format("{} transpose_a {} transpose_b {} beta {}", library_name(library), transpose_a,
                                   transpose_b, beta));
          const int lda = (transpose_a ? rows : inner) + pad, ldb = (transpose_b ? inner : cols) + pad,
                    ldc = cols + pad;
          std::vector<float> a((transpose_a ? inner : rows) * lda), b((transpose_b ? cols : inner) * ldb),
              c(rows * ldc);
          for (auto* values : {&a, &b, &c})
            for (float& x : *values) x = normal(generator);
          const std::vector<float> expected =
              product_by_hand(transpose_a, transpose_b, rows, cols, inner, a, lda, b, ldb, beta, c, ldc);
          const GemmLibrary computed_by = gemm(library, transpose_a, transpose_b, rows, cols, inner, a.data(), lda,
                                               b.data(), ldb, beta, c.data(), ldc);
          // libxsmm computes every product it is given but those of another beta.
          EXPECT_EQ(computed_by, beta == 0.5f ? GemmLibrary::kBlas : library);
          for (int i = 0; i < rows; ++i)
            for (int j = 0; j < ldc; ++j) {
              const std::size_t at = static_cast<std::size_t>(i) * ldc + j;
              EXPECT_NEAR(c[at], expected[at], 1e-5f * (1.0f + std::abs(expected[at]))) << i << ", " << j;
            }
        }
}

TEST(NativeMlp, AutoChoosesLibxsmmWhereBuiltAndAnUnbuiltLibraryIsRefused) {
  EXPECT_EQ(resolve_gemm_library(GemmLibrary::kBlas), GemmLibrary::kBlas);
  if (libxsmm_built()) {
    EXPECT_EQ(resolve_gemm_library(GemmLibrary::kAuto), GemmLibrary::kLibxsmm);
    EXPECT_EQ(resolve_gemm_library(GemmLibrary::kLibxsmm), GemmLibrary::kLibxsmm);
  } else {
    EXPECT_EQ(resolve_gemm_library(GemmLibrary::kAuto), GemmLibrary::kBlas);
    EXPECT_THROW(resolve_gemm_library(GemmLibrary::kLibxsmm), Error);
  }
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

}  // namespace
}  // namespace marl::nn
