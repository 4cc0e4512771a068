#pragma once
// The mixing networks of value decomposition: how per-agent values Q_m(o_m, a_m) of one joint
// transition become the team's Q_tot(s, a).
//   VDN  (Sunehag et al., 2018): Q_tot = sum_m Q_m.
//   QMIX (Rashid et al., 2018, eqs. (4)-(5) and Fig. 2): a two-layer network of the Q_m,
//     h = elu(q W1 + b1),   Q_tot = h W2 + V(s),
//   whose weights are produced from the global state s by hypernetworks, W1 = |f1(s)| and
//   W2 = |f2(s)| (absolute values), so that dQ_tot / dQ_m >= 0: the team's greedy joint action
//   is every agent's own greedy action. The biases b1 = g1(s) and V(s) (one hidden layer) may
//   be negative. Every hypernetwork is a one-member nn::BatchedMlp, seeded like the agents'
//   networks (a private generator; torch's global one is untouched).
//
// A torch header: torch translation units only.

#include <torch/torch.h>

#include <cstdint>

#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// Q_tot [B] of per-agent values [B, M] (VDN's sum).
inline torch::Tensor vdn_mix(const torch::Tensor& agent_values) { return agent_values.sum(-1); }

struct QmixMixerOptions {
  int agents = 2;
  int state_dim = 1;
  int embed_dim = 32;        // width of the mixing layer
  int hypernet_hidden = 64;  // hidden width of f1 and f2 (0: one linear layer each)
  std::uint64_t seed = 0;
};

class QmixMixerImpl : public torch::nn::Cloneable<QmixMixerImpl> {
 public:
  explicit QmixMixerImpl(QmixMixerOptions options);

  // Q_tot [B] of per-agent values [B, M] in states [B, state_dim].
  torch::Tensor forward(const torch::Tensor& agent_values, const torch::Tensor& states);
  // The non-negative mixing weights of states [B, state_dim]: W1 [B, M, E] and W2 [B, E, 1].
  std::pair<torch::Tensor, torch::Tensor> mixing_weights(const torch::Tensor& states);

  void reset() override;
  const QmixMixerOptions& options() const { return options_; }

 private:
  QmixMixerOptions options_;
  nn::BatchedMlp weights1_{nullptr}, bias1_{nullptr}, weights2_{nullptr}, value_{nullptr};
};
TORCH_MODULE(QmixMixer);

}  // namespace marl::algorithms
