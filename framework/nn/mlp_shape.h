#pragma once
// Shapes, activations and cost arithmetic of the MLPs in framework/nn, without torch, so that
// configuration code and reports can size networks without including <torch/torch.h>.

#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "framework/core/error.h"

namespace marl::nn {

enum class Activation { kRelu, kTanh, kElu, kLeakyRelu };

// The names a config writes (network.activation), for BoundSchema::bind_choice.
inline std::vector<std::pair<std::string, Activation>> activation_choices() {
  return {{"relu", Activation::kRelu}, {"tanh", Activation::kTanh}, {"elu", Activation::kElu},
          {"leaky_relu", Activation::kLeakyRelu}};
}

// "relu", "tanh", "elu", "leaky_relu".
inline Activation parse_activation(std::string_view name) {
  if (name == "relu") return Activation::kRelu;
  if (name == "tanh") return Activation::kTanh;
  if (name == "elu") return Activation::kElu;
  if (name == "leaky_relu") return Activation::kLeakyRelu;
  throw Error("unknown activation '" + std::string(name) + "' (allowed: relu, tanh, elu, leaky_relu)");
}

inline std::string_view activation_name(Activation activation) {
  switch (activation) {
    case Activation::kRelu: return "relu";
    case Activation::kTanh: return "tanh";
    case Activation::kElu: return "elu";
    case Activation::kLeakyRelu: return "leaky_relu";
  }
  return "unknown";
}

// One MLP: input -> hidden[0] -> ... -> hidden.back() -> output, every hidden layer followed by
// the activation, the output layer linear.
struct MlpShape {
  int input_dim = 1;
  std::vector<int> hidden;
  int output_dim = 1;

  // Layer widths including input and output: {input, hidden..., output}.
  std::vector<int> widths() const {
    std::vector<int> result{input_dim};
    result.insert(result.end(), hidden.begin(), hidden.end());
    result.push_back(output_dim);
    return result;
  }
};

// Weights and biases of one MLP (one member of a batched MLP): sum of in*out + out per layer.
inline std::int64_t mlp_parameter_count(const MlpShape& shape) {
  const std::vector<int> widths = shape.widths();
  std::int64_t count = 0;
  for (std::size_t layer = 0; layer + 1 < widths.size(); ++layer)
    count += static_cast<std::int64_t>(widths[layer]) * widths[layer + 1] + widths[layer + 1];
  return count;
}

// Floating-point operations of one forward pass of one MLP on one sample: a multiply and an
// add per weight (2*in*out) plus the bias add (out), per layer. Activations are not counted.
// A training step (forward, backward to inputs and weights) costs about three times this.
inline std::int64_t mlp_forward_flops(const MlpShape& shape) {
  const std::vector<int> widths = shape.widths();
  std::int64_t flops = 0;
  for (std::size_t layer = 0; layer + 1 < widths.size(); ++layer)
    flops += 2 * static_cast<std::int64_t>(widths[layer]) * widths[layer + 1] + widths[layer + 1];
  return flops;
}

// Hidden activations of one forward pass on one sample (one per hidden unit).
inline std::int64_t mlp_activation_count(const MlpShape& shape) {
  std::int64_t count = 0;
  for (const int width : shape.hidden) count += width;
  return count;
}

// The inference cost convention of Table VIII (Learner::inference_cost): one forward pass of
// one MLP on one sample, counted from the layer shapes as 2*in*out (a multiply and an add per
// weight) + out (the bias) per layer, plus one operation per hidden activation whatever the
// activation function. For 4 -> [8] -> 2: 2*(4*8 + 8*2) + (8 + 2) + 8 = 114.
inline std::int64_t mlp_inference_flops(const MlpShape& shape) {
  return mlp_forward_flops(shape) + mlp_activation_count(shape);
}

// "126-128-128-47": the layer widths.
inline std::string mlp_shape_text(const MlpShape& shape) {
  std::string text;
  for (const int width : shape.widths()) {
    if (!text.empty()) text += '-';
    text += std::to_string(width);
  }
  return text;
}

}  // namespace marl::nn
