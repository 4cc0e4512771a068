#pragma once
// The Q-learning kit's native backend (network.backend = "native") for learners with per-agent
// networks, dqn and vdn: their agents' online and target Q-networks computed by framework/nn/native_mlp.h
// on the parameters of libtorch's BatchedMlp modules, so that checkpoints, export and the torch
// backend see the same weights. It does what is the same for both learners: the network input
// (with the one-hot agent id of a shared network), the forward passes of an update, the backward
// pass from dLoss/dQ, and clipping, Adam and the soft target update in one pass. The learners
// keep what differs: the TD target and the loss.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <span>
#include <vector>

#include "algorithms/q_learning/q_learning_params.h"
#include "framework/core/env.h"
#include "framework/nn/native_mlp.h"
#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// The legal action of largest value, the first on ties (as torch's argmax). A row with no legal
// action (only after a terminal state, where the value is multiplied by zero) counts as all legal,
// as usable_next_mask() has it.
int legal_argmax(const float* values, const std::uint8_t* mask, int num_actions);

// A TD loss of one sample and its derivative in q, for x = q - target: MSE x^2; Huber 0.5 x^2
// inside |x| <= delta and delta (|x| - delta / 2) outside.
struct ElementwiseLoss {
  float value = 0.0f;
  float slope = 0.0f;  // d value / d q
};
ElementwiseLoss elementwise_td_loss(float q, float target, LossKind loss, float huber_delta);

// A tensor holding a copy of `values` (the native update's host arrays, for the NumericalFault
// reports that read tensors).
torch::Tensor tensor_copy(std::span<const float> values, torch::IntArrayRef shape);

class NativeQNetworks {
 public:
  // The networks' shape and activation are `options`'; with share_parameters one member takes
  // every agent's rows, the one-hot agent id appended. `adam` is the learner's optimiser
  // configuration (its learning rate from the learner's config), `gemm` who computes the products.
  NativeQNetworks(const EnvSpec& spec, const nn::BatchedMlpOptions& options, bool share_parameters,
                  const nn::AdamHyperparameters& adam, nn::GemmLibrary gemm);

  // Greedy acting: the Q-values [agents, A] of one step's observations [agents, obs].
  const float* act(nn::BatchedMlpImpl& online, const float* observations);

  // An update's forward passes on a minibatch of observations and next observations
  // [agents, batch, obs]: the online network on s, and on s' too when `online_next` (Double DQN)
  // in the same pass, and the target network on s'.
  void forward(nn::BatchedMlpImpl& online, nn::BatchedMlpImpl& target, const float* observations,
               const float* next_observations, int batch, bool online_next);
  // The latest forward's Q-values [A] of (agent, sample): online on s, online on s' (forward with
  // online_next only), target on s'.
  const float* online_q(int agent, int sample) const;
  const float* online_next_q(int agent, int sample) const;
  const float* target_next_q(int agent, int sample) const;

  // dLoss/dQ of the latest forward's online values on s, [agents, batch, A], zeroed for the
  // caller to fill.
  std::span<float> zeroed_grad_output();
  // The gradients of the loss into online's .grad() from grad_output, and each member's L2
  // gradient norm (one per agent, or one for a shared network).
  std::span<const double> backward(nn::BatchedMlpImpl& online);

  // The rest of the update in one pass over each member's parameters: gradients times scales[m]
  // (empty: no clipping), the Adam step (the constructor's hyperparameters, on the moments and
  // step counts of `optimizer`, which steps online's parameters alone), and with `soft_target`
  // the soft update target += tau (online - target).
  void finish(std::span<const float> scales, torch::optim::Adam& optimizer, nn::BatchedMlpImpl& online,
              nn::BatchedMlpImpl* soft_target, float tau);

  int members() const { return network_.members(); }

 private:
  // Observations [agents, batch, obs] as network input rows, block `block` of `blocks` (an
  // online pass over [s; s'] has two): per-agent networks take agent m's rows in member m, a
  // shared network takes every agent's rows in its one member with the one-hot id appended.
  void write_input(const float* observations, int batch, int block, int blocks, float* input) const;
  std::size_t input_size(int batch, int blocks) const;
  // The output row of (agent, sample) in block `block` of `blocks` such blocks of `batch` rows.
  std::size_t row(int agent, int sample, int block, int blocks, int batch) const;

  int agents_, obs_dim_, num_actions_;
  bool share_parameters_;
  nn::AdamHyperparameters adam_;
  nn::NativeBatchedMlp network_;
  nn::MlpWorkspace online_workspace_, target_workspace_, act_workspace_;
  std::vector<float> online_input_, target_input_, act_input_, grad_output_;
  std::vector<double> member_norms_;
  int batch_ = 0, online_blocks_ = 1;
};

}  // namespace marl::algorithms
