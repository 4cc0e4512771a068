#pragma once
// The torch side of framework/nn, for translation units that already use torch (algorithms and
// their tests). Everything else includes the torch-free headers threads.h and mlp_shape.h.
//
// BatchedMlp evaluates M independent MLPs (one per agent, or an ensemble) as one network: each
// layer's weights are stacked into [M, in, out] and applied with one batched matmul
// (torch::baddbmm) for all members, instead of M small matmuls that each leave most of the
// BLAS kernel idle.

#include <torch/torch.h>

#include <cstdint>
#include <span>
#include <vector>

#include "framework/core/policy_export.h"
#include "framework/nn/mlp_shape.h"
#include "framework/nn/native_mlp.h"

namespace marl::nn {

struct BatchedMlpOptions {
  int members = 1;  // M independent networks
  MlpShape shape;   // the shape every member has
  Activation activation = Activation::kRelu;
  std::uint64_t seed = 0;  // initialisation seed (a private generator; torch's global one is untouched)
};

class BatchedMlpImpl : public torch::nn::Cloneable<BatchedMlpImpl> {
 public:
  explicit BatchedMlpImpl(BatchedMlpOptions options);

  // [M, B, in] -> [M, B, out]. A [B, in] input is shared by all members (broadcast).
  torch::Tensor forward(const torch::Tensor& input);

  // Registers the parameters and initialises them from options().seed (Cloneable's contract;
  // clone() then overwrites them with copies).
  void reset() override;
  // Re-draws every parameter as torch::nn::Linear's default initialisation does it:
  // kaiming-uniform with a = sqrt(5) for weights, which is U(-1/sqrt(fan_in), 1/sqrt(fan_in)),
  // and the same bound for biases, fan_in = the layer's input width. The draws come from a CPU
  // generator seeded with `seed`, so the same seed gives the same network on every run.
  void reset_parameters(std::uint64_t seed);

  const BatchedMlpOptions& options() const { return options_; }
  int members() const { return options_.members; }
  int num_layers() const { return static_cast<int>(weights_.size()); }
  const torch::Tensor& weight(int layer) const { return weights_.at(static_cast<std::size_t>(layer)); }  // [M, in, out]
  const torch::Tensor& bias(int layer) const { return biases_.at(static_cast<std::size_t>(layer)); }     // [M, 1, out]

  void pretty_print(std::ostream& stream) const override;

 private:
  BatchedMlpOptions options_;
  std::vector<torch::Tensor> weights_;
  std::vector<torch::Tensor> biases_;
};
TORCH_MODULE(BatchedMlp);

// A host buffer as a tensor on `device` (copied: the tensor does not alias the buffer).
template <typename T>
torch::Tensor to_tensor(const std::vector<T>& values, torch::IntArrayRef shape, torch::ScalarType type,
                        const torch::Device& device) {
  auto host = torch::from_blob(const_cast<T*>(values.data()), shape, type);
  return device.is_cpu() ? host.clone() : host.to(device);
}

// An online network and its target copy, as the replay learners keep them: both built from
// `options` (the same seeded initialisation), the target a copy of the online network with no
// gradients, both on `device`.
void make_online_and_target(const BatchedMlpOptions& options, const torch::Device& device, BatchedMlp& online,
                            BatchedMlp& target);

// Per-agent outputs [M, B, out] of observations [M, B, in] (M agents): member m of a network of
// M members takes agent m's rows; a one-member network shared by the agents takes all of them
// in one batch, each row with the agent's one-hot id appended (input width in + M).
torch::Tensor agent_network_forward(BatchedMlpImpl& net, const torch::Tensor& observations, bool shared);

// The parameters of a CPU BatchedMlp as NativeBatchedMlp sees them (the same memory), and their
// gradients (each parameter's grad(), allocated as zeros on first use), for code that computes
// the network without libtorch's dispatch (native_mlp.h). marl::Error when the network is not a
// contiguous float network on the CPU.
MlpTensors native_parameters(BatchedMlpImpl& net);
MlpTensors native_gradients(BatchedMlpImpl& net);

// The activation, out of place and in place (in place is safe for autograd right after a
// matmul: these activations' backward needs only their output).
torch::Tensor activate(const torch::Tensor& values, Activation activation);
void activate_(torch::Tensor& values, Activation activation);

// target <- tau * online + (1 - tau) * target for every parameter, in place and without
// gradient tracking; buffers are copied. The modules must have the same parameter list
// (marl::Error otherwise).
void soft_update(torch::nn::Module& target, const torch::nn::Module& online, double tau);
// target <- online for every parameter and buffer.
void hard_copy(torch::nn::Module& target, const torch::nn::Module& online);

// Masked action selection. `logits` is [..., A] floating point; `mask` has the same shape,
// uint8 or bool, nonzero meaning legal. Every row must have at least one legal action
// (marl::Error otherwise).
// Logits with illegal entries replaced by -inf.
torch::Tensor mask_logits(const torch::Tensor& logits, const torch::Tensor& mask);
// Index of the largest legal logit, int64 [...].
torch::Tensor masked_argmax(const torch::Tensor& logits, const torch::Tensor& mask);
// The largest legal logit, [...] (for max_a Q(s', a) targets).
torch::Tensor masked_max(const torch::Tensor& logits, const torch::Tensor& mask);
// Softmax over legal actions; illegal actions get exactly probability 0 and zero gradient.
torch::Tensor masked_softmax(const torch::Tensor& logits, const torch::Tensor& mask);
// Log-softmax over legal actions; illegal entries are -inf. Gather legal actions from it, or
// use masked_entropy: multiplying the -inf entries by their zero probabilities gives NaN.
torch::Tensor masked_log_softmax(const torch::Tensor& logits, const torch::Tensor& mask);
// Entropy of the masked softmax distribution, [...], with finite gradients.
torch::Tensor masked_entropy(const torch::Tensor& logits, const torch::Tensor& mask);

// The network as plain weights for `marl export` (framework/core/policy_export.h): `role` says
// what its outputs are ("q_network", "actor"); `agent_id_input` that its one shared member reads
// the one-hot agent id after the observation (agent_network_forward's shared layout).
ExportedNetwork export_network(const BatchedMlpImpl& net, const std::string& role, bool agent_id_input);
// Its layers alone (one part of an exported network).
ExportedLayers export_layers(const BatchedMlpImpl& net);

// Number of scalar parameters (all parameters, recursively).
std::int64_t parameter_count(const torch::nn::Module& module);

// For the numerical guards' report, once a check has failed (not on the healthy path): the
// first index along dim 0 (the member / agent) whose slice holds a NaN or an infinity, or -1;
// and the largest |value| of one such slice (NaN when it holds a NaN).
std::int64_t first_non_finite_row(const torch::Tensor& values);
double row_abs_max(const torch::Tensor& values, std::int64_t row);

// A module's parameters and buffers as bytes (torch's archive format), and back. Loading
// checks that every parameter and buffer is present with the same shape and dtype before it
// changes anything, and throws marl::Error otherwise; values are copied into the existing
// tensors, so optimisers keep pointing at them.
std::vector<std::uint8_t> save_module_bytes(const torch::nn::Module& module);
void load_module_bytes(torch::nn::Module& module, std::span<const std::uint8_t> bytes);

// An optimiser's state (Adam: step counts and moment estimates) as bytes, and back. The
// optimiser must be constructed over the same parameters in the same order as the saved one;
// for Adam the moment shapes are checked against the parameters (marl::Error on mismatch).
// algo.device: "cpu", "cuda" (throws marl::Error when this libtorch has no usable CUDA device)
// or "auto" (CUDA when there is one).
torch::Device resolve_device(const std::string& device);

// One step of `optimizer` through native_mlp.h's adam_step (one fused loop per parameter instead
// of libtorch's several passes and temporaries) with `hyper`, on the gradients in each
// parameter's grad().
// The moments and step counts are the optimiser's own state, created as torch::optim::Adam
// creates them, so save_optimizer_bytes and a later optimizer.step() carry on from it. CPU
// float parameters only. Plain Adam only, which is what every learner builds: an optimiser with
// weight decay or amsgrad is refused (marl::Error), rather than stepped as something else.
void native_adam_step(torch::optim::Adam& optimizer, const AdamHyperparameters& hyper);
// The same preparation for code that steps the parameters itself (NativeBatchedMlp::finish_update,
// member by member): each parameter's state is created if missing and its step count advanced,
// and the slots say where values, gradients and moments are (member_size: numel / size(0)).
// The hyperparameters are the caller's (its config's), not read back out of the optimiser: one
// parameter group of plain Adam (marl::Error otherwise).
std::vector<AdamSlot> native_adam_slots(torch::optim::Adam& optimizer);

std::vector<std::uint8_t> save_optimizer_bytes(const torch::optim::Optimizer& optimizer);
void load_optimizer_bytes(torch::optim::Optimizer& optimizer, std::span<const std::uint8_t> bytes);

}  // namespace marl::nn
