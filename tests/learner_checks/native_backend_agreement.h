#pragma once
// The check that a learner's network.backend = "native" computes what its torch backend does,
// shared by dqn's and vdn's tests: two learners of one config but for the backend, fed the same
// transitions, agree over a few updates (the statistics, the online parameters and their
// gradients, to float rounding: the kernels sum in other orders), act alike greedily, and each
// backend's checkpoint loads into the other and updates on. The native backend is checked with
// each matrix-product library of the build (network.native_gemm).

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "framework/core/archive.h"
#include "framework/core/learner.h"
#include "framework/core/rng.h"
#include "framework/nn/native_mlp.h"

namespace marl::testing {

// `make(sets, seed)` builds a learner of the config under test from its [algo] overrides; the
// native one gets `sets`, network.backend = "native" and network.native_gemm = `gemm`, the torch
// one `sets` alone;
// `online_parameters` gives a learner's online network parameters; `fill` feeds it the same
// transitions each time; `stats` are the update statistics to compare.
inline void expect_native_backend_agrees_with(
    const std::string& gemm, const EnvSpec& spec, const std::vector<std::string>& sets,
    const std::function<std::unique_ptr<Learner>(const std::vector<std::string>& sets, std::uint64_t seed)>& make,
    const std::function<std::vector<torch::Tensor>(Learner&)>& online_parameters,
    const std::function<void(Learner&)>& fill, const std::vector<std::string>& stats) {
  std::vector<std::string> native_sets = sets;
  native_sets.push_back("network.backend=\"native\"");
  native_sets.push_back("network.native_gemm=\"" + gemm + "\"");
  auto torch_learner = make(sets, 7), native_learner = make(native_sets, 7);
  fill(*torch_learner);
  fill(*native_learner);
  for (int update = 0; update < 4; ++update) {
    const Stats a = torch_learner->update();
    const Stats b = native_learner->update();
    for (const std::string& key : stats)
      EXPECT_NEAR(a.at(key), b.at(key), 1e-4 * std::max(1.0, std::abs(a.at(key)))) << key << " at update " << update;
  }
  const std::vector<torch::Tensor> torch_parameters = online_parameters(*torch_learner);
  const std::vector<torch::Tensor> native_parameters = online_parameters(*native_learner);
  ASSERT_EQ(torch_parameters.size(), native_parameters.size());
  for (std::size_t i = 0; i < torch_parameters.size(); ++i) {
    EXPECT_TRUE(torch::allclose(torch_parameters[i], native_parameters[i], 1e-4, 1e-5)) << "parameter " << i;
    EXPECT_TRUE(torch::allclose(torch_parameters[i].grad(), native_parameters[i].grad(), 1e-3, 1e-5))
        << "gradient of parameter " << i;
  }
  // Each backend's checkpoint loads into the other (one format).
  BinaryWriter torch_bytes, native_bytes;
  torch_learner->save(torch_bytes);
  native_learner->save(native_bytes);
  auto native_from_torch = make(native_sets, 1), torch_from_native = make(sets, 1);
  BinaryReader torch_in(torch_bytes.bytes(), "torch"), native_in(native_bytes.bytes(), "native");
  native_from_torch->load(torch_in);
  torch_from_native->load(native_in);
  Rng rng(3);
  for (int probe = 0; probe < 20; ++probe) {
    std::vector<float> observations(spec.observation_size());
    for (auto& x : observations) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    std::vector<std::uint8_t> masks(spec.mask_size(), 1);
    masks[probe % masks.size()] = 0;
    const std::vector<float> rewards(spec.num_agents, 0.0f);
    StepView view;
    view.observations = observations;
    view.action_masks = masks;
    view.rewards = rewards;
    std::vector<int> from_torch(spec.num_agents), from_native(spec.num_agents), loaded(spec.num_agents);
    torch_learner->act(view, ActMode::Greedy, rng, from_torch);
    native_learner->act(view, ActMode::Greedy, rng, from_native);
    native_from_torch->act(view, ActMode::Greedy, rng, loaded);
    EXPECT_EQ(from_torch, from_native) << "probe " << probe;
    EXPECT_EQ(from_torch, loaded) << "probe " << probe;
  }
  const Stats continued_torch = torch_learner->update();
  const Stats continued_native = native_from_torch->update();
  EXPECT_NEAR(continued_torch.at("loss"), continued_native.at("loss"), 1e-4 * std::max(1.0, continued_torch.at("loss")));
  EXPECT_TRUE(std::isfinite(torch_from_native->update().at("loss")));
}

// The same, for the BLAS's products and, where built, libxsmm's.
inline void expect_native_backend_agrees(
    const EnvSpec& spec, const std::vector<std::string>& sets,
    const std::function<std::unique_ptr<Learner>(const std::vector<std::string>& sets, std::uint64_t seed)>& make,
    const std::function<std::vector<torch::Tensor>(Learner&)>& online_parameters,
    const std::function<void(Learner&)>& fill, const std::vector<std::string>& stats) {
  std::vector<std::string> libraries{"blas"};
  if (nn::libxsmm_built()) libraries.push_back("libxsmm");
  for (const std::string& gemm : libraries) {
    SCOPED_TRACE("network.native_gemm = " + gemm);
    expect_native_backend_agrees_with(gemm, spec, sets, make, online_parameters, fill, stats);
  }
}

}  // namespace marl::testing
