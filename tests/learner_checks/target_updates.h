#pragma once
// Checks of a target network's update, shared by the tests of every learner that keeps one (dqn,
// value_decomposition, maddpg): the expected target is worked from parameter snapshots taken
// around one update, never by the learner's own update code.
//   soft:  target' = target + tau * (online' - target)    (online' after the optimiser step)
//   hard:  target' = target between copies, online' exactly at every k-th update
// A tau other than 0.5 tells tau from 1 - tau; a target that differs from its online network
// before the update tells "online into target" from "target into online".

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <string>
#include <vector>

namespace marl::testing {

// Detached copies of a module's parameters, in the module's order.
inline std::vector<torch::Tensor> parameter_snapshot(const torch::nn::Module& module) {
  std::vector<torch::Tensor> copies;
  for (const auto& parameter : module.parameters()) copies.push_back(parameter.detach().clone());
  return copies;
}

// Largest |a - b| over every parameter.
inline double largest_difference(const std::vector<torch::Tensor>& a, const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(a.size(), b.size());
  double largest = 0.0;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
    largest = std::max(largest, (a[i].to(torch::kDouble) - b[i].to(torch::kDouble)).abs().max().item<double>());
  return largest;
}

// `target_after` is the soft update of `target_before` towards `online_after` by tau, to float
// rounding; the online network moved in the update, and so the target moved too.
inline void expect_soft_update(const std::string& network, const std::vector<torch::Tensor>& online_before,
                               const std::vector<torch::Tensor>& target_before,
                               const std::vector<torch::Tensor>& online_after,
                               const std::vector<torch::Tensor>& target_after, double tau) {
  SCOPED_TRACE(network);
  ASSERT_EQ(online_after.size(), target_after.size());
  ASSERT_GT(largest_difference(online_before, online_after), 1e-4) << "the online network did not move";
  ASSERT_GT(largest_difference(online_before, target_before), 1e-4)
      << "online and target agree before the update: the direction of the update would not show";
  for (std::size_t i = 0; i < target_after.size(); ++i) {
    const torch::Tensor before = target_before[i].to(torch::kDouble);
    const torch::Tensor expected = before + tau * (online_after[i].to(torch::kDouble) - before);
    const double error = (target_after[i].to(torch::kDouble) - expected).abs().max().item<double>();
    EXPECT_LT(error, 1e-6) << "parameter " << i << " is not target + " << tau << " * (online - target)";
  }
}

inline void expect_unchanged(const std::string& network, const std::vector<torch::Tensor>& before,
                             const std::vector<torch::Tensor>& after) {
  EXPECT_EQ(largest_difference(before, after), 0.0) << network << " changed";
}

inline void expect_identical(const std::string& network, const std::vector<torch::Tensor>& a,
                             const std::vector<torch::Tensor>& b) {
  EXPECT_EQ(largest_difference(a, b), 0.0) << network << ": target is not a copy of the online network";
}

}  // namespace marl::testing
