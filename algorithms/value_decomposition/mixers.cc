#include "algorithms/value_decomposition/mixers.h"

#include "framework/core/rng.h"

namespace marl::algorithms {

QmixMixerImpl::QmixMixerImpl(QmixMixerOptions options) : options_(options) { reset(); }

void QmixMixerImpl::reset() {
  const auto make = [&](int output, std::vector<int> hidden, std::uint64_t stream) {
    nn::BatchedMlpOptions net;
    net.members = 1;
    net.shape = {options_.state_dim, std::move(hidden), output};
    net.activation = nn::Activation::kRelu;
    net.seed = derive_seed(options_.seed, stream);
    return nn::BatchedMlp(net);
  };
  const std::vector<int> hyper_hidden =
      options_.hypernet_hidden > 0 ? std::vector<int>{options_.hypernet_hidden} : std::vector<int>{};
  weights1_ = register_module("weights1", make(options_.agents * options_.embed_dim, hyper_hidden, 1));
  bias1_ = register_module("bias1", make(options_.embed_dim, {}, 2));
  weights2_ = register_module("weights2", make(options_.embed_dim, hyper_hidden, 3));
  value_ = register_module("value", make(1, {options_.embed_dim}, 4));
}

std::pair<torch::Tensor, torch::Tensor> QmixMixerImpl::mixing_weights(const torch::Tensor& states) {
  const auto batch = states.size(0);
  // The one-member networks return [1, B, out].
  torch::Tensor w1 = weights1_->forward(states).squeeze(0).abs().view({batch, options_.agents, options_.embed_dim});
  torch::Tensor w2 = weights2_->forward(states).squeeze(0).abs().view({batch, options_.embed_dim, 1});
  return {w1, w2};
}

torch::Tensor QmixMixerImpl::forward(const torch::Tensor& agent_values, const torch::Tensor& states) {
  const auto batch = agent_values.size(0);
  const auto [w1, w2] = mixing_weights(states);
  const torch::Tensor b1 = bias1_->forward(states).squeeze(0).view({batch, 1, options_.embed_dim});
  const torch::Tensor hidden = torch::elu(torch::bmm(agent_values.view({batch, 1, options_.agents}), w1) + b1);
  const torch::Tensor v = value_->forward(states).squeeze(0).view({batch, 1, 1});
  return (torch::bmm(hidden, w2) + v).view({batch});
}

}  // namespace marl::algorithms
