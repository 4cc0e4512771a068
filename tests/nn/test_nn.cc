// Tests of framework/nn: the batched MLP against per-member reference computations, target
// updates, masked action helpers, serialisation, seeding and thread control.

#include <gtest/gtest.h>

#include <dlfcn.h>

#include <cmath>
#include <limits>
#include <vector>

#include "framework/core/error.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/threads.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

constexpr Activation kAllActivations[] = {Activation::kRelu, Activation::kTanh, Activation::kElu,
                                          Activation::kLeakyRelu};

BatchedMlpOptions small_options(int members = 3, Activation activation = Activation::kRelu, std::uint64_t seed = 1) {
  BatchedMlpOptions options;
  options.members = members;
  options.shape = MlpShape{7, {6, 4}, 2};
  options.activation = activation;
  options.seed = seed;
  return options;
}

// Member m of `net` evaluated on its own, layer by layer with plain 2-D matmuls, from copies of
// its weights that are leaves of their own (so their gradients can be compared).
struct ReferenceMember {
  std::vector<torch::Tensor> weights, biases;  // [in, out], [out]

  ReferenceMember(const BatchedMlp& net, int member) {
    for (int layer = 0; layer < net->num_layers(); ++layer) {
      weights.push_back(net->weight(layer)[member].detach().clone().requires_grad_(true));
      biases.push_back(net->bias(layer)[member][0].detach().clone().requires_grad_(true));
    }
  }
  torch::Tensor forward(torch::Tensor x, Activation activation_kind) const {
    for (std::size_t layer = 0; layer < weights.size(); ++layer) {
      x = torch::matmul(x, weights[layer]) + biases[layer];
      if (layer + 1 < weights.size()) x = activate(x, activation_kind);
    }
    return x;
  }
};

bool same_parameters(const torch::nn::Module& a, const torch::nn::Module& b) {
  const auto pa = a.parameters();
  const auto pb = b.parameters();
  if (pa.size() != pb.size()) return false;
  for (std::size_t i = 0; i < pa.size(); ++i)
    if (!torch::equal(pa[i], pb[i])) return false;
  return true;
}

// ---------------------------------------------------------------------------------------------
// BatchedMlp

TEST(NumericalGuardHelpers, FindTheFirstMemberWithANonFiniteValue) {
  torch::Tensor values = torch::zeros({3, 2, 4});
  EXPECT_EQ(first_non_finite_row(values), -1);
  values[2][1][3] = std::numeric_limits<float>::infinity();
  values[1][0][0] = -7.0f;
  EXPECT_EQ(first_non_finite_row(values), 2);
  values[1][0][1] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(first_non_finite_row(values), 1);
  EXPECT_TRUE(std::isnan(row_abs_max(values, 1)));
  EXPECT_EQ(row_abs_max(values, 0), 0.0);
  EXPECT_EQ(first_non_finite_row(torch::tensor({1.0f, 2.0f})), -1);
  EXPECT_EQ(first_non_finite_row(torch::tensor(std::numeric_limits<float>::infinity())), 0);
}

// algo.device: "cpu" is the CPU, "auto" CUDA when this libtorch has a usable device, and "cuda"
// without one is refused with what to do (Debian's libtorch is CPU-only).
TEST(Device, ResolvesCpuAutoAndCuda) {
  EXPECT_EQ(resolve_device("cpu"), torch::Device(torch::kCPU));
  if (torch::cuda::is_available()) {
    EXPECT_EQ(resolve_device("auto"), torch::Device(torch::kCUDA));
    EXPECT_EQ(resolve_device("cuda"), torch::Device(torch::kCUDA));
  } else {
    EXPECT_EQ(resolve_device("auto"), torch::Device(torch::kCPU));
    try {
      resolve_device("cuda");
      ADD_FAILURE() << "device \"cuda\" without a CUDA device was accepted";
    } catch (const Error& error) {
      EXPECT_NE(std::string(error.what()).find("no usable CUDA device"), std::string::npos) << error.what();
      EXPECT_NE(std::string(error.what()).find("scripts/build_torch2.sh"), std::string::npos) << error.what();
    }
  }
}

TEST(BatchedMlp, ShapesAndCounts) {
  BatchedMlp net(small_options(3));
  EXPECT_EQ(net->num_layers(), 3);
  EXPECT_EQ(net->weight(0).sizes(), (std::vector<std::int64_t>{3, 7, 6}));
  EXPECT_EQ(net->bias(0).sizes(), (std::vector<std::int64_t>{3, 1, 6}));
  EXPECT_EQ(net->weight(2).sizes(), (std::vector<std::int64_t>{3, 4, 2}));
  const MlpShape shape{7, {6, 4}, 2};
  EXPECT_EQ(mlp_parameter_count(shape), 7 * 6 + 6 + 6 * 4 + 4 + 4 * 2 + 2);
  EXPECT_EQ(parameter_count(*net), 3 * mlp_parameter_count(shape));
  EXPECT_EQ(mlp_forward_flops(shape), 2 * (7 * 6 + 6 * 4 + 4 * 2) + (6 + 4 + 2));
  const MlpShape uavbs{126, {1024, 1024, 1024, 1024}, 47};
  EXPECT_EQ(mlp_forward_flops(uavbs), 2 * (126 * 1024 + 3 * 1024 * 1024 + 1024 * 47) + (4 * 1024 + 47));
  // Table VIII's convention adds one operation per hidden activation: 4 -> [8] -> 2 is
  // 2*(4*8 + 8*2) + (8 + 2) + 8 = 114.
  EXPECT_EQ(mlp_inference_flops(MlpShape{4, {8}, 2}), 114);
  EXPECT_EQ(mlp_inference_flops(shape), mlp_forward_flops(shape) + 6 + 4);
  EXPECT_EQ(mlp_shape_text(shape), "7-6-4-2");
  const torch::Tensor output = net->forward(torch::randn({3, 5, 7}));
  EXPECT_EQ(output.sizes(), (std::vector<std::int64_t>{3, 5, 2}));
  EXPECT_THROW(net->forward(torch::randn({2, 5, 7})), Error);
  EXPECT_THROW(net->forward(torch::randn({3, 5, 8})), Error);
  BatchedMlpOptions bad = small_options();
  bad.shape.hidden = {0};
  EXPECT_THROW(BatchedMlp{bad}, Error);
  std::ostringstream text;
  net->pretty_print(text);
  EXPECT_EQ(text.str(), "marl::nn::BatchedMlp(members=3, 7 -> [6, 4] -> 2, relu)");
}

TEST(BatchedMlp, ForwardEqualsSeparatePerMemberForwards) {
  for (const Activation kind : kAllActivations) {
    BatchedMlp net(small_options(3, kind, 42));
    const torch::Tensor input = torch::randn({3, 5, 7});
    const torch::Tensor batched = net->forward(input);
    for (int m = 0; m < 3; ++m) {
      const torch::Tensor reference = ReferenceMember(net, m).forward(input[m], kind);
      EXPECT_TRUE(torch::allclose(batched[m], reference, 1e-5, 1e-6))
          << activation_name(kind) << " member " << m << "\n" << batched[m] << "\n" << reference;
    }
  }
}

TEST(BatchedMlp, SharedInputBroadcastsToAllMembers) {
  BatchedMlp net(small_options(4));
  const torch::Tensor input = torch::randn({6, 7});
  const torch::Tensor shared = net->forward(input);
  const torch::Tensor stacked = net->forward(input.unsqueeze(0).expand({4, 6, 7}).contiguous());
  EXPECT_TRUE(torch::allclose(shared, stacked, 1e-6, 1e-6));
}

TEST(BatchedMlp, GradientsOfEachMemberComeOnlyFromItsOwnData) {
  for (const Activation kind : kAllActivations) {
    BatchedMlp net(small_options(3, kind, 9));
    const torch::Tensor input = torch::randn({3, 5, 7});
    // Only member 1's output enters the loss: members 0 and 2 must get exactly zero gradient.
    net->forward(input)[1].pow(2).sum().backward();
    for (int layer = 0; layer < net->num_layers(); ++layer) {
      const torch::Tensor grad = net->weight(layer).grad();
      ASSERT_TRUE(grad.defined());
      EXPECT_EQ(grad[0].abs().max().item<float>(), 0.0f) << activation_name(kind);
      EXPECT_EQ(grad[2].abs().max().item<float>(), 0.0f) << activation_name(kind);
      EXPECT_EQ(net->bias(layer).grad()[0].abs().max().item<float>(), 0.0f);
      EXPECT_GT(grad[1].abs().max().item<float>(), 0.0f) << activation_name(kind) << " layer " << layer;
    }

    // With every member in the loss, member m's gradient equals that of its separate reference.
    for (auto& parameter : net->parameters()) parameter.mutable_grad() = torch::Tensor();
    std::vector<ReferenceMember> references;
    for (int m = 0; m < 3; ++m) references.emplace_back(net, m);
    const torch::Tensor target = torch::randn({3, 5, 2});
    (net->forward(input) - target).pow(2).sum().backward();
    for (int m = 0; m < 3; ++m) {
      (references[m].forward(input[m], kind) - target[m]).pow(2).sum().backward();
      for (int layer = 0; layer < net->num_layers(); ++layer) {
        EXPECT_TRUE(torch::allclose(net->weight(layer).grad()[m], references[m].weights[layer].grad(), 1e-4, 1e-5))
            << activation_name(kind) << " member " << m << " layer " << layer;
        EXPECT_TRUE(torch::allclose(net->bias(layer).grad()[m][0], references[m].biases[layer].grad(), 1e-4, 1e-5));
      }
    }
  }
}

TEST(BatchedMlp, SameSeedSameInitialisationDifferentSeedDifferent) {
  BatchedMlp a(small_options(3, Activation::kRelu, 123));
  BatchedMlp b(small_options(3, Activation::kRelu, 123));
  BatchedMlp c(small_options(3, Activation::kRelu, 124));
  EXPECT_TRUE(same_parameters(*a, *b));
  EXPECT_FALSE(torch::equal(a->weight(0), c->weight(0)));
  EXPECT_FALSE(torch::equal(a->bias(1), c->bias(1)));
  // Members of one network are drawn independently.
  EXPECT_FALSE(torch::equal(a->weight(0)[0], a->weight(0)[1]));
  // Re-initialising with the first seed reproduces the first network.
  c->reset_parameters(123);
  EXPECT_TRUE(same_parameters(*a, *c));
}

TEST(BatchedMlp, InitialisationLeavesTorchGlobalGeneratorAlone) {
  torch::manual_seed(5);
  const torch::Tensor expected = torch::rand({8});
  torch::manual_seed(5);
  BatchedMlp net(small_options(3, Activation::kRelu, 77));
  EXPECT_TRUE(torch::equal(torch::rand({8}), expected));
}

TEST(BatchedMlp, InitialisationFollowsLinearDefaultBounds) {
  BatchedMlpOptions options;
  options.members = 4;
  options.shape = MlpShape{64, {256}, 16};
  options.seed = 3;
  BatchedMlp net(options);
  for (int layer = 0; layer < net->num_layers(); ++layer) {
    const double bound = 1.0 / std::sqrt(static_cast<double>(net->weight(layer).size(1)));
    for (const torch::Tensor& values : {net->weight(layer), net->bias(layer)}) {
      EXPECT_LE(values.abs().max().item<double>(), bound);
      // U(-b, b) has standard deviation b / sqrt(3).
      EXPECT_NEAR(values.std().item<double>(), bound / std::sqrt(3.0), 0.12 * bound);
    }
  }
}

TEST(BatchedMlp, CloneIsIndependentDeepCopy) {
  BatchedMlp net(small_options());
  auto copy = std::dynamic_pointer_cast<BatchedMlpImpl>(net->clone());
  ASSERT_TRUE(copy);
  EXPECT_TRUE(same_parameters(*net, *copy));
  {
    torch::NoGradGuard no_grad;
    copy->weight(0).add_(1.0);
  }
  EXPECT_FALSE(torch::equal(net->weight(0), copy->weight(0)));
}

// ---------------------------------------------------------------------------------------------
// Target updates

TEST(TargetUpdates, SoftUpdateArithmetic) {
  BatchedMlp online(small_options(2, Activation::kRelu, 1));
  BatchedMlp target(small_options(2, Activation::kRelu, 2));
  std::vector<torch::Tensor> before;
  for (const auto& p : target->parameters()) before.push_back(p.detach().clone());
  const double tau = 0.25;
  soft_update(*target, *online, tau);
  const auto target_parameters = target->parameters();
  const auto online_parameters = online->parameters();
  for (std::size_t i = 0; i < target_parameters.size(); ++i) {
    const torch::Tensor expected = tau * online_parameters[i].detach() + (1.0 - tau) * before[i];
    EXPECT_TRUE(torch::allclose(target_parameters[i], expected, 1e-6, 1e-7));
    // Still a leaf parameter: the update is not part of any graph.
    EXPECT_TRUE(target_parameters[i].is_leaf());
    EXPECT_TRUE(target_parameters[i].requires_grad());
  }
  soft_update(*target, *online, 1.0);
  EXPECT_TRUE(same_parameters(*target, *online));
  EXPECT_THROW(soft_update(*target, *online, 1.5), Error);
}

TEST(TargetUpdates, HardCopyAndMismatch) {
  BatchedMlp online(small_options(2, Activation::kRelu, 1));
  BatchedMlp target(small_options(2, Activation::kRelu, 2));
  hard_copy(*target, *online);
  EXPECT_TRUE(same_parameters(*target, *online));
  BatchedMlp other(small_options(3));
  EXPECT_THROW(hard_copy(*other, *online), Error);
  EXPECT_THROW(soft_update(*other, *online, 0.5), Error);
}

// ---------------------------------------------------------------------------------------------
// Masked helpers

TEST(MaskedActions, ArgmaxAndMaxIgnoreIllegalActions) {
  // [M=2, B=2, A=4]; the unmasked maximum is always illegal.
  const torch::Tensor logits = torch::tensor({5.0f, 1.0f, 3.0f, 2.0f,  /**/ 0.0f, 9.0f, -1.0f, -2.0f,
                                              1.0f, 2.0f, 3.0f, 4.0f,  /**/ -5.0f, -4.0f, -3.0f, -2.0f})
                                   .reshape({2, 2, 4});
  const torch::Tensor mask = torch::tensor({0, 1, 1, 1, /**/ 1, 0, 0, 1, /**/ 1, 1, 1, 0, /**/ 1, 0, 0, 0},
                                           torch::kUInt8)
                                 .reshape({2, 2, 4});
  const torch::Tensor expected = torch::tensor({2, 0, 2, 0}, torch::kInt64).reshape({2, 2});
  EXPECT_TRUE(torch::equal(masked_argmax(logits, mask), expected));
  EXPECT_TRUE(torch::equal(masked_argmax(logits, mask.to(torch::kBool)), expected));
  const torch::Tensor expected_max = torch::tensor({3.0f, 0.0f, 3.0f, -5.0f}).reshape({2, 2});
  EXPECT_TRUE(torch::equal(masked_max(logits, mask), expected_max));
  const torch::Tensor filled = mask_logits(logits, mask);
  EXPECT_TRUE(std::isinf(filled[0][0][0].item<float>()));
  EXPECT_LT(filled[0][0][0].item<float>(), 0.0f);

  torch::Tensor no_legal = mask.clone();
  no_legal[1][1].zero_();
  EXPECT_THROW(masked_argmax(logits, no_legal), Error);
  EXPECT_THROW(masked_argmax(logits, mask.reshape({4, 4})), Error);
}

TEST(MaskedActions, SoftmaxGivesIllegalActionsZeroProbabilityAndGradient) {
  const torch::Tensor logits = torch::tensor({0.5f, 2.0f, -1.0f, 10.0f, 0.0f, 1.0f}).reshape({1, 2, 3}).requires_grad_(true);
  const torch::Tensor mask = torch::tensor({1, 0, 1, 0, 1, 1}, torch::kUInt8).reshape({1, 2, 3});
  const torch::Tensor probabilities = masked_softmax(logits, mask);
  EXPECT_EQ(probabilities[0][0][1].item<float>(), 0.0f);
  EXPECT_EQ(probabilities[0][1][0].item<float>(), 0.0f);
  EXPECT_TRUE(torch::allclose(probabilities.sum(-1), torch::ones({1, 2})));
  // Row 0 is a softmax over logits {0.5, -1} alone.
  const double e0 = std::exp(0.5), e2 = std::exp(-1.0);
  EXPECT_NEAR(probabilities[0][0][0].item<double>(), e0 / (e0 + e2), 1e-6);

  // Gradient of a weighted sum of probabilities: zero and finite at illegal logits, and equal
  // to the gradient of the legal-only softmax at legal ones.
  const torch::Tensor weights = torch::tensor({1.0f, 5.0f, -2.0f, 3.0f, 0.5f, 2.0f}).reshape({1, 2, 3});
  (probabilities * weights).sum().backward();
  const torch::Tensor grad = logits.grad();
  EXPECT_TRUE(torch::isfinite(grad).all().item<bool>());
  EXPECT_EQ(grad[0][0][1].item<float>(), 0.0f);
  EXPECT_EQ(grad[0][1][0].item<float>(), 0.0f);
  const torch::Tensor legal_logits = torch::tensor({0.5f, -1.0f}).requires_grad_(true);
  (torch::softmax(legal_logits, 0) * torch::tensor({1.0f, -2.0f})).sum().backward();
  EXPECT_NEAR(grad[0][0][0].item<float>(), legal_logits.grad()[0].item<float>(), 1e-6);
  EXPECT_NEAR(grad[0][0][2].item<float>(), legal_logits.grad()[1].item<float>(), 1e-6);
}

TEST(MaskedActions, LogSoftmaxAndEntropy) {
  const torch::Tensor logits = torch::tensor({0.5f, 2.0f, -1.0f, 3.0f}).reshape({1, 4}).requires_grad_(true);
  const torch::Tensor mask = torch::tensor({1, 0, 1, 1}, torch::kBool).reshape({1, 4});
  const torch::Tensor log_probabilities = masked_log_softmax(logits, mask);
  const torch::Tensor probabilities = masked_softmax(logits, mask);
  EXPECT_TRUE(std::isinf(log_probabilities[0][1].item<float>()));
  EXPECT_NEAR(log_probabilities[0][3].item<float>(), std::log(probabilities[0][3].item<float>()), 1e-6);

  const torch::Tensor entropy = masked_entropy(logits, mask);
  const torch::Tensor legal = torch::softmax(torch::tensor({0.5f, -1.0f, 3.0f}), 0);
  const double expected = -(legal * legal.log()).sum().item<double>();
  EXPECT_NEAR(entropy[0].item<double>(), expected, 1e-6);
  entropy.sum().backward();
  EXPECT_TRUE(torch::isfinite(logits.grad()).all().item<bool>());
  EXPECT_EQ(logits.grad()[0][1].item<float>(), 0.0f);
  // A legal action's log-probability has a finite gradient too.
  logits.mutable_grad() = torch::Tensor();
  masked_log_softmax(logits, mask)[0][2].backward();
  EXPECT_TRUE(torch::isfinite(logits.grad()).all().item<bool>());
  EXPECT_EQ(logits.grad()[0][1].item<float>(), 0.0f);
}

// ---------------------------------------------------------------------------------------------
// Serialisation

TEST(Serialization, ModuleAndAdamRoundTrip) {
  BatchedMlp net(small_options(2, Activation::kTanh, 10));
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(1e-2));
  const torch::Tensor input = torch::randn({2, 8, 7});
  const torch::Tensor target = torch::randn({2, 8, 2});
  const auto train_step = [&](BatchedMlp& model, torch::optim::Adam& optimizer) {
    optimizer.zero_grad();
    (model->forward(input) - target).pow(2).mean().backward();
    optimizer.step();
  };
  for (int step = 0; step < 3; ++step) train_step(net, adam);

  const std::vector<std::uint8_t> module_bytes = save_module_bytes(*net);
  const std::vector<std::uint8_t> optimizer_bytes = save_optimizer_bytes(adam);

  BatchedMlp restored(small_options(2, Activation::kTanh, 99));
  torch::optim::Adam restored_adam(restored->parameters(), torch::optim::AdamOptions(1e-2));
  const torch::Tensor restored_weight = restored->weight(0);  // the optimiser holds this tensor
  load_module_bytes(*restored, module_bytes);
  load_optimizer_bytes(restored_adam, optimizer_bytes);
  EXPECT_TRUE(same_parameters(*net, *restored));
  EXPECT_TRUE(restored_weight.is_same(restored->weight(0)));

  // One more step on both: identical only if Adam's moments and step counts came back.
  train_step(net, adam);
  train_step(restored, restored_adam);
  EXPECT_TRUE(same_parameters(*net, *restored));

  // A fresh Adam (no moments) would diverge from the original at the next step.
  BatchedMlp fresh(small_options(2, Activation::kTanh, 99));
  torch::optim::Adam fresh_adam(fresh->parameters(), torch::optim::AdamOptions(1e-2));
  load_module_bytes(*fresh, save_module_bytes(*net));
  train_step(net, adam);
  train_step(fresh, fresh_adam);
  EXPECT_FALSE(same_parameters(*net, *fresh));
}

TEST(Serialization, SequentialModuleRoundTrip) {
  torch::nn::Sequential a(torch::nn::Linear(4, 8), torch::nn::ReLU(), torch::nn::Linear(8, 3));
  torch::nn::Sequential b(torch::nn::Linear(4, 8), torch::nn::ReLU(), torch::nn::Linear(8, 3));
  load_module_bytes(*b, save_module_bytes(*a));
  EXPECT_TRUE(same_parameters(*a, *b));
}

TEST(Serialization, LoadRefusesMismatchedOrCorruptData) {
  BatchedMlp net(small_options(2));
  const std::vector<std::uint8_t> bytes = save_module_bytes(*net);
  BatchedMlp wider(BatchedMlpOptions{2, MlpShape{7, {8, 4}, 2}, Activation::kRelu, 5});
  const torch::Tensor before = wider->weight(0).detach().clone();
  EXPECT_THROW(load_module_bytes(*wider, bytes), Error);
  // Refused before anything was copied.
  EXPECT_TRUE(torch::equal(wider->weight(0), before));
  BatchedMlp deeper(BatchedMlpOptions{2, MlpShape{7, {6, 4, 4}, 2}, Activation::kRelu, 5});
  EXPECT_THROW(load_module_bytes(*deeper, bytes), Error);

  std::vector<std::uint8_t> truncated(bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(bytes.size() / 2));
  EXPECT_THROW(load_module_bytes(*net, truncated), Error);
  EXPECT_THROW(load_module_bytes(*net, std::vector<std::uint8_t>{}), Error);
  const std::vector<std::uint8_t> garbage(100, 0x5a);
  EXPECT_THROW(load_module_bytes(*net, garbage), Error);

  torch::optim::Adam adam(net->parameters());
  EXPECT_THROW(load_optimizer_bytes(adam, garbage), Error);
  // Adam state for another network's parameters is refused.
  torch::optim::Adam other_adam(wider->parameters());
  other_adam.zero_grad();
  wider->forward(torch::randn({2, 3, 7})).sum().backward();
  other_adam.step();
  EXPECT_THROW(load_optimizer_bytes(adam, save_optimizer_bytes(other_adam)), Error);
}

// ---------------------------------------------------------------------------------------------
// Threads and names

TEST(Threads, SetAndQuery) {
  const int original = torch_threads();
  set_torch_threads(1);
  EXPECT_EQ(torch_threads(), 1);
  set_torch_threads(2);
  EXPECT_EQ(torch_threads(), 2);
  EXPECT_THROW(set_torch_threads(0), Error);
  set_torch_threads(original);
  // Under AddressSanitizer (whose runtime is in the process even where this file is compiled
  // without instrumentation) the allocator replaces glibc's and ignores mallopt(): the tuning
  // must then report that it did not take effect.
  const bool address_sanitizer = ::dlsym(RTLD_DEFAULT, "__asan_init") != nullptr;
  EXPECT_EQ(tune_malloc_for_tensors(), !address_sanitizer);
}

TEST(Activations, NamesRoundTrip) {
  for (const Activation kind : kAllActivations) EXPECT_EQ(parse_activation(activation_name(kind)), kind);
  EXPECT_THROW(parse_activation("gelu"), Error);
}

}  // namespace
}  // namespace marl::nn
