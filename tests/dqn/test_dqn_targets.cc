// DQN and Double DQN targets against hand computations, masked targets, the bootstrap rule for
// terminated vs truncated transitions, and a checkpoint round trip of the learner.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "algorithms/dqn/dqn_learner.h"

#include <fmt/format.h>
#include <fmt/ranges.h>
#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"
#include "tests/learner_checks/native_backend_agreement.h"
#include "tests/learner_checks/target_updates.h"

namespace marl::algorithms {
namespace {

// One agent, a batch of two next states with three actions; action 2 is illegal in row 0.
struct FixedBatch {
  torch::Tensor online_next = torch::tensor({{{1.0f, 5.0f, 9.0f}, {4.0f, 2.0f, 3.0f}}});
  torch::Tensor target_next = torch::tensor({{{2.0f, 1.0f, 7.0f}, {0.5f, 6.0f, 1.0f}}});
  torch::Tensor mask = torch::tensor({{{1, 1, 0}, {1, 1, 1}}}, torch::kUInt8);
  torch::Tensor rewards = torch::tensor({{1.0f, -1.0f}});
  torch::Tensor terminated = torch::tensor({{0.0f, 0.0f}});
};

TEST(DqnTargets, VanillaUsesTheTargetNetworksLegalMaximum) {
  FixedBatch b;
  // Row 0: legal target values {2, 1} -> 2 (the illegal 7 is ignored). Row 1: max {0.5, 6, 1} = 6.
  const auto next = DqnTarget::next_value(b.online_next, b.target_next, b.mask);
  EXPECT_TRUE(torch::allclose(next, torch::tensor({{2.0f, 6.0f}})));
  const auto y = bootstrap_targets(b.rewards, next, b.terminated, 0.9);
  // y = r + 0.9 * next: 1 + 1.8 = 2.8, -1 + 5.4 = 4.4
  EXPECT_TRUE(torch::allclose(y, torch::tensor({{2.8f, 4.4f}})));
}

TEST(DqnTargets, DoubleEvaluatesTheOnlineArgmaxWithTheTargetNetwork) {
  FixedBatch b;
  // Row 0: online legal argmax is action 1 (5 > 1; 9 is illegal) -> target value 1.
  // Row 1: online argmax is action 0 (4) -> target value 0.5.
  const auto next = DoubleDqnTarget::next_value(b.online_next, b.target_next, b.mask);
  EXPECT_TRUE(torch::allclose(next, torch::tensor({{1.0f, 0.5f}})));
  const auto y = bootstrap_targets(b.rewards, next, b.terminated, 0.9);
  EXPECT_TRUE(torch::allclose(y, torch::tensor({{1.9f, -0.55f}})));
}

TEST(DqnTargets, TerminatedStopsTheBootstrapTruncatedDoesNot) {
  const auto rewards = torch::tensor({{1.0f, 1.0f}});
  const auto next = torch::tensor({{10.0f, 10.0f}});
  // Column 0 terminated; column 1 only truncated (the trainer stores terminated = 0 for it).
  const auto y = bootstrap_targets(rewards, next, torch::tensor({{1.0f, 0.0f}}), 0.5);
  EXPECT_TRUE(torch::allclose(y, torch::tensor({{1.0f, 6.0f}})));
}

TEST(DqnTargets, EmptyNextMaskBecomesAllLegal) {
  const auto mask = torch::tensor({{{0, 0, 0}, {0, 1, 0}}}, torch::kUInt8);
  const auto usable = usable_next_mask(mask);
  EXPECT_TRUE(torch::equal(usable, torch::tensor({{{true, true, true}, {false, true, false}}})));
}

LearnerContext context_with_seed(std::uint64_t seed) {
  LearnerContext context;
  context.seed = seed;
  context.total_episodes = 10;
  return context;
}

config::Params dqn_params(const std::vector<std::string>& sets) {
  config::Table table;
  config::apply_overrides(table, sets);
  return config::validate_section("algo", dqn_schema(), table);
}

// A scenario's spec as a learner sees it (horizon 10).
EnvSpec spec_of(int agents, int obs_dim, int actions) {
  EnvSpec spec;
  spec.name = "test";
  spec.num_agents = agents;
  spec.obs_dim = obs_dim;
  spec.num_actions = actions;
  spec.horizon = 10;
  return spec;
}

TEST(DqnLearner, MaskedGreedyActionsAndSeededInitialisation) {
  const EnvSpec spec = spec_of(3, 4, 5);
  const auto params = dqn_params({"network.hidden=[16]", "replay.capacity=100", "replay.warmup=10"});
  auto a = make_dqn_learner(spec, DqnConfig::from_params(params), context_with_seed(1));
  auto b = make_dqn_learner(spec, DqnConfig::from_params(params), context_with_seed(1));
  auto c = make_dqn_learner(spec, DqnConfig::from_params(params), context_with_seed(2));
  std::vector<float> observations(12, 0.5f);
  // Only action 3 is legal for agent 0, only 1 for agent 2; agent 1 may do anything.
  std::vector<std::uint8_t> masks = {0, 0, 0, 1, 0, 1, 1, 1, 1, 1, 0, 1, 0, 0, 0};
  const std::vector<float> rewards(3, 0.0f);  // one per agent, as every environment's view holds
  StepView view;
  view.observations = observations;
  view.action_masks = masks;
  view.rewards = rewards;
  std::vector<int> actions(3), again(3);
  Rng rng(1);
  a->act(view, ActMode::Greedy, rng, actions);
  EXPECT_EQ(actions[0], 3);
  EXPECT_EQ(actions[2], 1);
  b->act(view, ActMode::Greedy, rng, again);
  EXPECT_EQ(actions, again);
  BinaryWriter wa, wc;
  a->save(wa);
  c->save(wc);
  EXPECT_NE(wa.bytes(), wc.bytes());
  // Exploring actions are legal too.
  for (int i = 0; i < 50; ++i) {
    a->act(view, ActMode::Explore, rng, actions);
    EXPECT_EQ(actions[0], 3);
    EXPECT_EQ(actions[2], 1);
  }
}

// One update's loss recomputed by hand from the networks, the stored transitions and the
// minibatch the learner drew: the sum over agents of the importance-weighted batch mean of the
// squared TD error, whose target follows the rule (DQN: the target network's legal maximum;
// Double DQN: the online network's legal argmax, valued by the target network). The online and
// target networks differ and the PER weights are unequal (both checked), so an update that
// dropped the weights or swapped the networks would give another loss.
template <typename Rule>
void expect_update_loss_by_hand(const std::string& rule, const std::string& backend) {
  SCOPED_TRACE(rule + " on " + backend);
  const int M = 2, D = 3, A = 4, batch = 6;
  const EnvSpec spec = spec_of(M, D, A);
  const auto params = dqn_params({"network.hidden=[8]", "replay.capacity=32", "replay.warmup=4", "batch_size=6",
                                  "gamma=0.9", "replay.kind=\"prioritized\"", "replay.priority=\"per_agent\"",
                                  "target_update=\"hard\"", "hard_update_every=1000", "grad_clip_norm=0",
                                  "loss=\"mse\"", "target=\"" + rule + "\"", "network.backend=\"" + backend + "\""});
  DqnLearner<Rule, PrioritizedSampler> learner(spec, DqnConfig::from_params(params), context_with_seed(5));
  Rng rng(11);
  const int stored = 10;
  for (int t = 0; t < stored; ++t) {
    std::vector<float> observations(M * D), next_observations(M * D), rewards(M);
    for (auto& x : observations) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    for (auto& x : next_observations) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    for (auto& r : rewards) r = static_cast<float>(rng.uniform(-2.0, 2.0));
    std::vector<std::uint8_t> masks(M * A, 1), next_masks(M * A, 1);
    next_masks[t % (M * A)] = 0;  // some next actions illegal
    if (t == 3) std::fill(next_masks.begin(), next_masks.begin() + A, 0);  // agent 0: none legal
    const std::vector<int> actions{t % A, (t + 1) % A};
    learner.observe({observations, masks, {}, actions, rewards, next_observations, next_masks, {}, t % 4 == 1, false});
  }
  learner.update();  // priorities from these TD errors: no longer equal
  {
    torch::NoGradGuard no_grad;
    auto parameters = learner.online()->parameters();
    for (auto& parameter : parameters)
      parameter.add_(torch::sin(torch::arange(parameter.numel(), torch::kFloat).reshape(parameter.sizes())) * 0.5);
    // The output bias (the last parameter) tilted towards the higher actions, so that the online
    // network's argmax differs from the target network's on many next states.
    parameters.back().add_(torch::arange(A, torch::kFloat) * 0.5);
  }
  // Every stored transition under both networks, before the update changes the online one.
  const ReplayStorage& storage = learner.buffer().storage();
  ASSERT_EQ(storage.size(), static_cast<std::size_t>(stored));
  torch::Tensor observations = torch::zeros({M, stored, D}), next_observations = torch::zeros({M, stored, D});
  for (int slot = 0; slot < stored; ++slot)
    for (int m = 0; m < M; ++m)
      for (int d = 0; d < D; ++d) {
        observations[m][slot][d] = storage.at(slot).observations[m * D + d];
        next_observations[m][slot][d] = storage.at(slot).next_observations[m * D + d];
      }
  const torch::Tensor q = learner.q_values(observations).detach();
  const torch::Tensor online_next = learner.q_values(next_observations).detach();
  const torch::Tensor target_next = learner.q_values(next_observations, /*target=*/true).detach();
  const Stats stats = learner.update();
  const SampledIndices& sample = learner.last_sample();
  ASSERT_EQ(sample.batch, static_cast<std::size_t>(batch));
  double loss = 0.0, lightest = 1.0;
  int rows_where_the_rules_differ = 0;
  for (int m = 0; m < M; ++m) {
    const std::size_t group = sample.groups == 1 ? 0 : static_cast<std::size_t>(m);
    for (int b = 0; b < batch; ++b) {
      const std::size_t slot = sample.group_slots(group)[b];
      const double weight = sample.group_weights(group)[b];
      lightest = std::min(lightest, weight);
      const TransitionView transition = storage.at(slot);
      bool any_legal = false;
      for (int a = 0; a < A; ++a) any_legal |= transition.next_masks[m * A + a] != 0;
      int online_best = -1, target_best = -1;
      for (int a = 0; a < A; ++a) {
        if (any_legal && transition.next_masks[m * A + a] == 0) continue;
        if (online_best < 0 || online_next[m][slot][a].item<float>() > online_next[m][slot][online_best].item<float>())
          online_best = a;
        if (target_best < 0 || target_next[m][slot][a].item<float>() > target_next[m][slot][target_best].item<float>())
          target_best = a;
      }
      rows_where_the_rules_differ += online_best != target_best;
      const int chosen = Rule::kUsesOnlineNext ? online_best : target_best;
      const double next = target_next[m][slot][chosen].item<float>();
      const double y = transition.rewards[m] + 0.9 * (transition.terminated ? 0.0 : next);
      const double td = y - q[m][slot][transition.actions[m]].item<float>();
      loss += weight * td * td / batch;
    }
  }
  ASSERT_LT(lightest, 0.9) << "the importance weights are all (nearly) 1: the test could not see them dropped";
  if (Rule::kUsesOnlineNext) {
    ASSERT_GT(rows_where_the_rules_differ, 0) << "online and target argmax agree everywhere";
  }
  EXPECT_NEAR(stats.at("loss"), loss, 1e-5 * std::max(1.0, loss));
}

TEST(DqnLearner, AnUpdatesLossIsTheWeightedTdErrorOfItsMinibatch) {
  for (const char* backend : {"torch", "native"}) {
    expect_update_loss_by_hand<DqnTarget>("dqn", backend);
    expect_update_loss_by_hand<DoubleDqnTarget>("double", backend);
  }
}

// Feeds the same transitions (random observations, rewards, partly illegal next actions, some
// terminal) to a learner.
void fill_with_transitions(Learner& learner, const EnvSpec& spec, int count, std::uint64_t seed) {
  Rng rng(seed);
  const int agents = spec.num_agents, obs_dim = spec.obs_dim, actions_count = spec.num_actions;
  for (int t = 0; t < count; ++t) {
    std::vector<float> observations(agents * obs_dim), next_observations(agents * obs_dim), rewards(agents);
    for (auto& x : observations) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    for (auto& x : next_observations) x = static_cast<float>(rng.uniform(-1.0, 1.0));
    for (auto& r : rewards) r = static_cast<float>(rng.uniform(-2.0, 2.0));
    std::vector<std::uint8_t> masks(agents * actions_count, 1), next_masks(agents * actions_count, 1);
    next_masks[t % (agents * actions_count)] = 0;
    if (t % 7 == 3) std::fill(next_masks.begin(), next_masks.begin() + actions_count, 0);  // agent 0: none legal
    std::vector<int> actions(agents);
    for (auto& a : actions) a = static_cast<int>(rng.uniform_int(actions_count));
    learner.observe({observations, masks, {}, actions, rewards, next_observations, next_masks, {}, t % 5 == 4, false});
  }
}

// The online network's parameters of whichever DqnLearner this is.
std::vector<torch::Tensor> online_parameters(Learner& learner) {
  if (auto* l = dynamic_cast<DqnLearner<DqnTarget, UniformSampler>*>(&learner)) return l->online()->parameters();
  if (auto* l = dynamic_cast<DqnLearner<DqnTarget, PrioritizedSampler>*>(&learner)) return l->online()->parameters();
  if (auto* l = dynamic_cast<DqnLearner<DoubleDqnTarget, UniformSampler>*>(&learner)) return l->online()->parameters();
  if (auto* l = dynamic_cast<DqnLearner<DoubleDqnTarget, PrioritizedSampler>*>(&learner)) return l->online()->parameters();
  throw Error("not a DqnLearner");
}

// network.backend = "native" computes what the torch backend computes (native_backend_agreement.h)
// for every target rule, sampler, loss, parameter sharing and clipping.
TEST(DqnLearner, NativeBackendUpdatesAndActsAsTheTorchBackend) {
  const EnvSpec spec = spec_of(3, 5, 4);
  const std::vector<std::vector<std::string>> variants = {
      {"target=\"double\"", "replay.kind=\"prioritized\""},
      {"target=\"dqn\"", "replay.kind=\"uniform\""},
      {"target=\"double\"", "replay.kind=\"uniform\"", "loss=\"huber\"", "huber_delta=0.5"},
      {"target=\"dqn\"", "replay.kind=\"prioritized\"", "replay.priority=\"max\"", "grad_clip_norm=0.05"},
      {"target=\"double\"", "replay.kind=\"prioritized\"", "network.share_parameters=true",
       "network.activation=\"tanh\"", "target_update=\"hard\"", "hard_update_every=2"},
  };
  for (const auto& variant : variants) {
    std::vector<std::string> sets{"network.hidden=[16,8]", "replay.capacity=64", "replay.warmup=8", "batch_size=8",
                                  "learning_rate=0.01"};
    sets.insert(sets.end(), variant.begin(), variant.end());
    SCOPED_TRACE(fmt::format("{}", fmt::join(variant, " ")));
    marl::testing::expect_native_backend_agrees(
        spec, sets,
        [&](const std::vector<std::string>& with, std::uint64_t seed) {
          return make_dqn_learner(spec, DqnConfig::from_params(dqn_params(with)), context_with_seed(seed));
        },
        online_parameters, [&](Learner& learner) { fill_with_transitions(learner, spec, 40, 12); },
        {"loss", "q_mean", "td_abs_mean", "grad_norm"});
  }
}

TEST(DqnLearner, NativeGemmNeedsTheNativeBackendAndABuildThatHasIt) {
  using marl::testing::error_of;
  using ::testing::HasSubstr;
  const std::string with_torch =
      error_of([] { DqnConfig::from_params(dqn_params({"network.native_gemm=\"blas\""})); });
  EXPECT_THAT(with_torch, HasSubstr("network.native_gemm"));
  EXPECT_THAT(with_torch, HasSubstr("network.backend = \"native\""));
  EXPECT_NO_THROW(DqnConfig::from_params(dqn_params({"network.backend=\"native\"", "network.native_gemm=\"blas\""})));
  const auto libxsmm = dqn_params({"network.backend=\"native\"", "network.native_gemm=\"libxsmm\""});
  if (nn::libxsmm_built()) {
    EXPECT_EQ(DqnConfig::from_params(libxsmm).native_gemm, nn::GemmLibrary::kLibxsmm);
  } else {
    EXPECT_THAT(error_of([&] { DqnConfig::from_params(libxsmm); }), HasSubstr("libxsmm-dev"));
  }
  const std::string unknown = error_of(
      [] { DqnConfig::from_params(dqn_params({"network.backend=\"native\"", "network.native_gemm=\"mkl\""})); });
  EXPECT_THAT(unknown, HasSubstr("network.native_gemm"));
  EXPECT_THAT(unknown, HasSubstr("libxsmm"));
}

TEST(DqnLearner, NativeBackendRefusesADeviceOtherThanTheCpu) {
  try {
    DqnConfig::from_params(dqn_params({"network.backend=\"native\"", "device=\"auto\""}));
    FAIL() << "native on device auto was accepted";
  } catch (const Error& error) {
    EXPECT_THAT(error.what(), ::testing::HasSubstr("network.backend"));
    EXPECT_THAT(error.what(), ::testing::HasSubstr("device = \"cpu\""));
  }
}

TEST(DqnLearner, CheckpointRoundTripRestoresEverything) {
  const ScenarioInfo& info = registries().scenarios.get("matrix_game");
  config::Table scenario;
  config::apply_overrides(scenario, {"steps=4", "noise_std=1.0"});
  auto env = info.make(validate_scenario_table(info, scenario), 1);
  for (const char* kind : {"uniform", "prioritized"}) {
    const auto params = dqn_params({"network.hidden=[8]", "replay.capacity=64", "replay.warmup=8", "batch_size=4",
                                    std::string("replay.kind=") + kind});
    auto learner = make_dqn_learner(env->spec(), DqnConfig::from_params(params), context_with_seed(3));
    Rng rng(4);
    std::vector<int> actions(2);
    StepView view = env->reset(1);
    for (int step = 0; step < 40; ++step) {
      learner->act(view, ActMode::Explore, rng, actions);
      std::vector<float> observations(view.observations.begin(), view.observations.end());
      std::vector<std::uint8_t> masks(view.action_masks.begin(), view.action_masks.end());
      StepView next = env->step(actions);
      learner->observe({observations, masks, {}, actions, next.rewards, next.observations, next.action_masks, {},
                        next.terminated, next.truncated});
      for (int due = learner->updates_due(); due > 0; --due) learner->update();
      view = (next.truncated || next.terminated) ? env->reset(step) : next;
    }
    BinaryWriter saved;
    learner->save(saved);
    auto restored = make_dqn_learner(env->spec(), DqnConfig::from_params(params), context_with_seed(99));
    BinaryReader in(saved.bytes(), "memory");
    restored->load(in);
    EXPECT_TRUE(in.at_end());
    // The restored learner continues exactly as the original: same losses, same priorities,
    // same sampling. (Checkpoint bytes are not compared: libtorch keys optimiser state by
    // tensor addresses, so two equal optimisers serialise differently.)
    for (int i = 0; i < 5; ++i) {
      const Stats a = learner->update();
      const Stats b = restored->update();
      EXPECT_EQ(a.at("loss"), b.at("loss")) << kind << " update " << i;
      EXPECT_EQ(a.at("td_abs_mean"), b.at("td_abs_mean")) << kind << " update " << i;
    }
    // A learner of another kind refuses the checkpoint.
    const auto other = dqn_params({"network.hidden=[8]", "replay.capacity=64", "replay.warmup=8", "target=dqn",
                                   std::string("replay.kind=") + kind});
    auto wrong = make_dqn_learner(env->spec(), DqnConfig::from_params(other), context_with_seed(3));
    BinaryReader in_wrong(saved.bytes(), "memory");
    EXPECT_THROW(wrong->load(in_wrong), Error);
  }
}

// The target network follows the online one at its rate on both backends: soft updates by
// tau = 0.3 after every update (the expected target worked from snapshots, target_updates.h), and
// hard copies at every third update with the target untouched in between.
TEST(DqnLearner, TheTargetNetworkFollowsTheOnlineOneAtItsRate) {
  using marl::testing::parameter_snapshot;
  const EnvSpec spec = spec_of(2, 3, 4);
  for (const char* backend : {"torch", "native"}) {
    SCOPED_TRACE(backend);
    const std::vector<std::string> common{"network.hidden=[8]", "replay.capacity=64", "replay.warmup=8",
                                          "batch_size=8", "learning_rate=0.01", "replay.kind=\"uniform\"",
                                          std::string("network.backend=\"") + backend + "\""};
    {
      std::vector<std::string> sets = common;
      sets.insert(sets.end(), {"target_update=\"soft\"", "tau=0.3"});
      DqnLearner<DqnTarget, UniformSampler> learner(spec, DqnConfig::from_params(dqn_params(sets)), context_with_seed(3));
      fill_with_transitions(learner, spec, 40, 12);
      learner.update();  // from here on the online and target networks differ
      for (int update = 0; update < 3; ++update) {
        const auto online_before = parameter_snapshot(*learner.online()), target_before = parameter_snapshot(*learner.target());
        learner.update();
        marl::testing::expect_soft_update("Q-networks, update " + std::to_string(update), online_before, target_before,
                                          parameter_snapshot(*learner.online()), parameter_snapshot(*learner.target()),
                                          0.3);
      }
    }
    {
      std::vector<std::string> sets = common;
      sets.insert(sets.end(), {"target_update=\"hard\"", "hard_update_every=3"});
      DqnLearner<DqnTarget, UniformSampler> learner(spec, DqnConfig::from_params(dqn_params(sets)), context_with_seed(3));
      fill_with_transitions(learner, spec, 40, 12);
      marl::testing::expect_identical("at the start", parameter_snapshot(*learner.online()),
                                      parameter_snapshot(*learner.target()));
      auto copied = parameter_snapshot(*learner.target());
      for (int update = 1; update <= 7; ++update) {
        learner.update();
        SCOPED_TRACE("update " + std::to_string(update));
        if (update % 3 == 0) {
          marl::testing::expect_identical("a copy update", parameter_snapshot(*learner.online()),
                                          parameter_snapshot(*learner.target()));
          copied = parameter_snapshot(*learner.target());
        } else {
          marl::testing::expect_unchanged("the target between copies", copied, parameter_snapshot(*learner.target()));
          EXPECT_GT(marl::testing::largest_difference(copied, parameter_snapshot(*learner.online())), 0.0);
        }
      }
    }
  }
}

}  // namespace
}  // namespace marl::algorithms
