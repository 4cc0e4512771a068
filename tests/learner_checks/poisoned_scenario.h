#pragma once
// A tiny test scenario for the numerical guards: N agents, 3 actions, `steps` steps per
// episode, reward 1 when agent a picks action (step + a) mod 3. In one chosen training episode
// it hands one agent a poisoned value at one step:
//   huge_reward      reward 3e38 (finite, but its squared TD error overflows float: the update's loss)
//   nan_reward       reward NaN (caught when the transition is observed)
//   nan_observation  the observation after that step (0: the reset's) is NaN (caught when acting)
// The episode is the trainer's training episode `poison_episode` (1-based), recognised by its
// seed: the trainer seeds training episode e (0-based) with derive_seed(run.seed, e)
// (training_episode_seed, framework/train/trainer.h). With `poison_seed` > 0 the episode is
// instead the one reset with that seed: evaluation episode i uses trainer.eval_seed + i, so
// an evaluation episode can be poisoned. Registered by the tests that use it,
// which also share the helpers below.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <optional>
#include <regex>
#include <string>
#include <vector>

#include "framework/config/params.h"
#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/trainer.h"

namespace marl::testing {

class PoisonedScenario final : public MultiAgentEnv {
 public:
  PoisonedScenario(const config::Params& params, std::uint64_t run_seed)
      : poison_episode_(params.get_int("poison_episode")),
        poison_seed_(static_cast<std::uint64_t>(params.get_int("poison_seed"))),
        poison_step_(static_cast<int>(params.get_int("poison_step"))),
        poison_agent_(static_cast<int>(params.get_int("poison_agent"))),
        poison_(params.get_string("poison")),
        run_seed_(run_seed) {
    spec_.name = "poisoned";
    spec_.num_agents = static_cast<int>(params.get_int("agents"));
    spec_.obs_dim = 3;
    spec_.num_actions = 3;
    spec_.horizon = static_cast<int>(params.get_int("steps"));
    if (poison_agent_ >= spec_.num_agents) params.fail("poison_agent", "must name one of the agents");
    observations_.assign(spec_.observation_size(), 0.0f);
    masks_.assign(spec_.mask_size(), 1);
    rewards_.assign(spec_.num_agents, 0.0f);
  }

  const EnvSpec& spec() const override { return spec_; }

  StepView reset(std::uint64_t seed) override {
    armed_ = poison_seed_ > 0 ? seed == poison_seed_
                              : poison_episode_ > 0 &&
                                    seed == derive_seed(run_seed_, static_cast<std::uint64_t>(poison_episode_ - 1));
    rng_.seed(seed);
    step_ = 0;
    total_reward_ = 0;
    std::fill(rewards_.begin(), rewards_.end(), 0.0f);
    write_observations();
    return view();
  }

  StepView step(std::span<const int> actions) override {
    check_joint_action(spec_, masks_, actions, step_);
    ++step_;
    for (int agent = 0; agent < spec_.num_agents; ++agent)
      rewards_[agent] = actions[agent] == (step_ - 1 + agent) % 3 ? 1.0f : 0.0f;
    write_observations();
    if (armed_ && step_ == poison_step_) {
      if (poison_ == "huge_reward") rewards_[poison_agent_] = 3e38f;
      if (poison_ == "nan_reward") rewards_[poison_agent_] = std::numeric_limits<float>::quiet_NaN();
    }
    for (float r : rewards_) total_reward_ += r;
    return view();
  }

  EpisodeMetrics metrics() const override { return {{{"total_reward", total_reward_}}, {}}; }

 private:
  void write_observations() {
    for (int agent = 0; agent < spec_.num_agents; ++agent) {
      float* o = observations_.data() + static_cast<std::size_t>(agent) * 3;
      o[0] = static_cast<float>(step_) / static_cast<float>(spec_.horizon);
      o[1] = static_cast<float>(agent);
      o[2] = static_cast<float>(rng_.uniform());
    }
    if (armed_ && poison_ == "nan_observation" && step_ == poison_step_)
      observations_[static_cast<std::size_t>(poison_agent_) * 3 + 2] = std::numeric_limits<float>::quiet_NaN();
  }

  StepView view() const {
    StepView v;
    v.observations = observations_;
    v.action_masks = masks_;
    v.rewards = rewards_;
    v.truncated = step_ >= spec_.horizon;
    v.step = step_;
    return v;
  }

  std::int64_t poison_episode_;
  std::uint64_t poison_seed_;
  int poison_step_, poison_agent_;
  std::string poison_;
  std::uint64_t run_seed_;
  EnvSpec spec_;
  Rng rng_;
  bool armed_ = false;
  int step_ = 0;
  double total_reward_ = 0;
  std::vector<float> observations_, rewards_;
  std::vector<std::uint8_t> masks_;
};

// Registers "poisoned" once per process.
inline void register_poisoned_scenario() {
  if (registries().scenarios.contains("poisoned")) return;
  using namespace config;
  ScenarioInfo info;
  info.name = "poisoned";
  info.description = "test scenario that hands one agent a non-finite or overflowing value once";
  info.params = {
      param_int("agents", 2, "agents").range(1, 8),
      param_int("steps", 5, "steps per episode").range(1, 100),
      param_int("poison_episode", 0, "1-based training episode that is poisoned (0: none)").at_least(0),
      param_int("poison_seed", 0, "poison the episode reset with this seed instead (0: use poison_episode)").at_least(0),
      param_int("poison_step", 1, "step of that episode (0: the reset observation)").at_least(0),
      param_int("poison_agent", 1, "the agent that gets the poisoned value").at_least(0),
      param_string("poison", "huge_reward", "what is poisoned").one_of({"huge_reward", "nan_reward", "nan_observation"}),
  };
  info.make = [](const Params& params, std::uint64_t seed) -> std::unique_ptr<MultiAgentEnv> {
    return std::make_unique<PoisonedScenario>(params, seed);
  };
  registries().scenarios.add(std::move(info));
}

// Trains `config` (a file) into `run_dir` (resuming when asked) and returns the numerical
// fault that stopped it with the error's message, or nothing when training finished.
struct FaultSeen {
  NumericalFault fault;
  std::string message;
};
inline std::optional<FaultSeen> train_until_fault(const std::filesystem::path& config,
                                                  const std::filesystem::path& run_dir, bool resume = false) {
  TrainOptions options;
  options.run_dir = run_dir;
  options.resume = resume;
  try {
    Trainer(load_experiment(config.string(), {}), options).run();
  } catch (const NumericalError& error) {
    return FaultSeen{error.fault(), error.what()};
  }
  return std::nullopt;
}

// Episode counts of the checkpoints in a run folder, ascending.
inline std::vector<std::int64_t> checkpoint_episodes(const std::filesystem::path& run_dir) {
  std::vector<std::int64_t> episodes;
  static const std::regex pattern("episode_([0-9]{9})\\.ckpt");
  for (const auto& entry : std::filesystem::directory_iterator(run_dir / "checkpoints")) {
    std::smatch match;
    const std::string name = entry.path().filename().string();
    if (std::regex_match(name, match, pattern)) episodes.push_back(std::stoll(match[1]));
  }
  std::sort(episodes.begin(), episodes.end());
  return episodes;
}

}  // namespace marl::testing
