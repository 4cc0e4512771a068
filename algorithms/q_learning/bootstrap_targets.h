#pragma once
// The Q-learning kit's bootstrap targets on libtorch tensors: the rules of eq. (34) (DQN) and
// eq. (35) (Double DQN) as types a learner is templated on, the TD target y, and the next-state
// mask that keeps max and argmax defined. dqn applies them to each agent's value, vdn and qmix to
// the mixed team value. The native backend's host-array form is native_q_networks.h's
// legal_argmax.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include "framework/nn/torch_modules.h"

namespace marl::algorithms {

// eq. (34): the value of the next state is the target network's largest legal Q-value.
struct DqnTarget {
  static constexpr const char* kName = "dqn";
  static constexpr bool kUsesOnlineNext = false;
  static torch::Tensor next_value(const torch::Tensor& /*online_next*/, const torch::Tensor& target_next,
                                  const torch::Tensor& next_mask) {
    return nn::masked_max(target_next, next_mask);
  }
};

// eq. (35): the online network picks the legal argmax, the target network evaluates it.
struct DoubleDqnTarget {
  static constexpr const char* kName = "double";
  static constexpr bool kUsesOnlineNext = true;
  static torch::Tensor next_value(const torch::Tensor& online_next, const torch::Tensor& target_next,
                                  const torch::Tensor& next_mask) {
    const torch::Tensor best = nn::masked_argmax(online_next, next_mask);
    return target_next.gather(-1, best.unsqueeze(-1)).squeeze(-1);
  }
};

// y = r + gamma * (1 - terminated) * next_value. A truncated transition (the horizon, not a
// terminal state) still bootstraps.
inline torch::Tensor bootstrap_targets(const torch::Tensor& rewards, const torch::Tensor& next_value,
                                       const torch::Tensor& terminated, double gamma) {
  return rewards + gamma * (1.0 - terminated) * next_value;
}

// A next-state mask with no legal action (possible only after a terminal state, where the value
// is multiplied by 0) is replaced by an all-legal row so that max and argmax stay defined.
inline torch::Tensor usable_next_mask(const torch::Tensor& next_mask) {
  const torch::Tensor any_legal = next_mask.to(torch::kBool).any(-1, /*keepdim=*/true);
  return torch::logical_or(next_mask.to(torch::kBool), any_legal.logical_not());
}

}  // namespace marl::algorithms
