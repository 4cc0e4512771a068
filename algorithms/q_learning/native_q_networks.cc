#include "algorithms/q_learning/native_q_networks.h"

#include <algorithm>
#include <cmath>

namespace marl::algorithms {

int legal_argmax(const float* values, const std::uint8_t* mask, int num_actions) {
  const bool any_legal = std::any_of(mask, mask + num_actions, [](std::uint8_t legal) { return legal != 0; });
  int best = -1;
  for (int a = 0; a < num_actions; ++a)
    if ((!any_legal || mask[a] != 0) && (best < 0 || values[a] > values[best])) best = a;
  return best;
}

ElementwiseLoss elementwise_td_loss(float q, float target, LossKind loss, float huber_delta) {
  const float td = target - q;
  if (loss == LossKind::Huber) {
    const float x = -td;
    return {std::abs(x) <= huber_delta ? 0.5f * x * x : huber_delta * (std::abs(x) - 0.5f * huber_delta),
            std::clamp(x, -huber_delta, huber_delta)};
  }
  return {td * td, -2.0f * td};
}

torch::Tensor tensor_copy(std::span<const float> values, torch::IntArrayRef shape) {
  return torch::from_blob(const_cast<float*>(values.data()), shape, torch::kFloat).clone();
}

NativeQNetworks::NativeQNetworks(const EnvSpec& spec, const nn::BatchedMlpOptions& options, bool share_parameters,
                                 const nn::AdamHyperparameters& adam, nn::GemmLibrary gemm)
    : agents_(spec.num_agents),
      obs_dim_(spec.obs_dim),
      num_actions_(spec.num_actions),
      share_parameters_(share_parameters),
      adam_(adam),
      network_(share_parameters ? 1 : spec.num_agents, options.shape, options.activation, gemm) {}

std::size_t NativeQNetworks::row(int agent, int sample, int block, int blocks, int batch) const {
  const auto agents = static_cast<std::size_t>(agents_);
  const auto rows = static_cast<std::size_t>(batch);
  if (share_parameters_) return (static_cast<std::size_t>(block) * agents + agent) * rows + sample;
  return (static_cast<std::size_t>(agent) * blocks + block) * rows + sample;
}

std::size_t NativeQNetworks::input_size(int batch, int blocks) const {
  const int width = obs_dim_ + (share_parameters_ ? agents_ : 0);
  return static_cast<std::size_t>(agents_) * blocks * batch * width;
}

void NativeQNetworks::write_input(const float* observations, int batch, int block, int blocks, float* input) const {
  const int width = obs_dim_ + (share_parameters_ ? agents_ : 0);
  for (int agent = 0; agent < agents_; ++agent) {
    for (int sample = 0; sample < batch; ++sample) {
      const float* source = observations + (static_cast<std::size_t>(agent) * batch + sample) * obs_dim_;
      float* destination = input + row(agent, sample, block, blocks, batch) * width;
      std::copy(source, source + obs_dim_, destination);
      if (share_parameters_) {
        std::fill(destination + obs_dim_, destination + width, 0.0f);
        destination[obs_dim_ + agent] = 1.0f;
      }
    }
  }
}

const float* NativeQNetworks::act(nn::BatchedMlpImpl& online, const float* observations) {
  const float* input = observations;  // per-agent networks: already member-major rows
  if (share_parameters_) {
    act_input_.resize(input_size(1, 1));
    write_input(observations, 1, 0, 1, act_input_.data());
    input = act_input_.data();
  }
  return network_.forward(nn::native_parameters(online), input, share_parameters_ ? agents_ : 1, act_workspace_);
}

void NativeQNetworks::forward(nn::BatchedMlpImpl& online, nn::BatchedMlpImpl& target, const float* observations,
                              const float* next_observations, int batch, bool online_next) {
  batch_ = batch;
  online_blocks_ = online_next ? 2 : 1;
  // One online pass over [s; s'] when the target rule needs Q_online(s') (Double DQN), and one
  // target pass over s'. A member's rows are a block per input, so backward() takes block 0.
  online_input_.resize(input_size(batch, online_blocks_));
  write_input(observations, batch, 0, online_blocks_, online_input_.data());
  if (online_next) write_input(next_observations, batch, 1, online_blocks_, online_input_.data());
  const float* target_input = next_observations;  // already the layout of per-agent networks
  if (share_parameters_) {
    target_input_.resize(input_size(batch, 1));
    write_input(next_observations, batch, 0, 1, target_input_.data());
    target_input = target_input_.data();
  }
  const int block_rows = share_parameters_ ? agents_ * batch : batch;  // rows per member and block
  network_.forward_pair(nn::native_parameters(online), online_input_.data(), online_blocks_ * block_rows,
                        online_workspace_, nn::native_parameters(target), target_input, block_rows, target_workspace_);
}

const float* NativeQNetworks::online_q(int agent, int sample) const {
  return online_workspace_.outputs.back().data() + row(agent, sample, 0, online_blocks_, batch_) * num_actions_;
}

const float* NativeQNetworks::online_next_q(int agent, int sample) const {
  return online_workspace_.outputs.back().data() + row(agent, sample, 1, online_blocks_, batch_) * num_actions_;
}

const float* NativeQNetworks::target_next_q(int agent, int sample) const {
  return target_workspace_.outputs.back().data() + row(agent, sample, 0, 1, batch_) * num_actions_;
}

std::span<float> NativeQNetworks::zeroed_grad_output() {
  // [agents, batch, A]: for either network layout the rows of block 0 in (agent, sample) order.
  grad_output_.assign(static_cast<std::size_t>(agents_) * batch_ * num_actions_, 0.0f);
  return grad_output_;
}

std::span<const double> NativeQNetworks::backward(nn::BatchedMlpImpl& online) {
  const nn::MlpTensors gradients = nn::native_gradients(online);
  member_norms_.resize(static_cast<std::size_t>(network_.members()));
  const int block_rows = share_parameters_ ? agents_ * batch_ : batch_;
  network_.backward(nn::native_parameters(online), online_input_.data(), block_rows, online_workspace_, grad_output_,
                    gradients, member_norms_);
  return member_norms_;
}

void NativeQNetworks::finish(std::span<const float> scales, torch::optim::Adam& optimizer, nn::BatchedMlpImpl& online,
                             nn::BatchedMlpImpl* soft_target, float tau) {
  const std::vector<nn::AdamSlot> adam = nn::native_adam_slots(optimizer);
  const nn::MlpTensors online_tensors = nn::native_parameters(online);
  nn::MlpTensors target_tensors;
  if (soft_target != nullptr) target_tensors = nn::native_parameters(*soft_target);
  network_.finish_update(scales, adam, adam_, soft_target != nullptr ? &target_tensors : nullptr, online_tensors, tau);
}

}  // namespace marl::algorithms
