// IPPO and MAPPO: GAE against hand-computed values, masked actions (probability 0, never
// sampled), what each critic reads, one update's losses recomputed by hand, the lockstep
// collector's rounds (one update per round of num_envs episodes), the checkpoint of a
// half-collected rollout, and the acting guard.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <set>

#include "algorithms/ppo/ppo_learner.h"

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/registry.h"
#include "tests/framework/test_helpers.h"
#include "framework/train/episode.h"
#include "framework/train/experiment.h"

namespace marl::algorithms {
namespace {

using marl::testing::learner_context;
using marl::testing::learner_test_spec;

PpoConfig config_of(CriticInput input, const std::vector<std::string>& sets) {
  config::Table table;
  config::apply_overrides(table, sets);
  return PpoConfig::from_params(config::validate_section("algo", ippo_schema(), table), input);
}

TEST(Ppo, GeneralizedAdvantagesMatchAHandComputation) {
  const std::vector<float> rewards{1.0f, 0.0f, 2.0f}, values{0.5f, 0.2f, 0.1f}, next{0.2f, 0.1f, 0.7f};
  // gamma 0.9, lambda 0.8 (gamma * lambda = 0.72). Truncated at the end, so the last step
  // bootstraps from V(s_3) = 0.7:
  //   delta = (1 + 0.18 - 0.5, 0 + 0.09 - 0.2, 2 + 0.63 - 0.1) = (0.68, -0.11, 2.53)
  //   A_2 = 2.53, A_1 = -0.11 + 0.72 * 2.53 = 1.7116, A_0 = 0.68 + 0.72 * 1.7116 = 1.912352
  const auto truncated = generalized_advantages(rewards, values, next, {0, 0, 0}, 0.9, 0.8);
  EXPECT_NEAR(truncated[2], 2.53, 1e-5);
  EXPECT_NEAR(truncated[1], 1.7116, 1e-5);
  EXPECT_NEAR(truncated[0], 1.912352, 1e-5);
  // Terminated at the end: no bootstrap, delta_2 = 2 - 0.1 = 1.9; A_1 = -0.11 + 0.72 * 1.9 = 1.258;
  // A_0 = 0.68 + 0.72 * 1.258 = 1.58576.
  const auto terminated = generalized_advantages(rewards, values, next, {0, 0, 1}, 0.9, 0.8);
  EXPECT_NEAR(terminated[2], 1.9, 1e-5);
  EXPECT_NEAR(terminated[1], 1.258, 1e-5);
  EXPECT_NEAR(terminated[0], 1.58576, 1e-5);
  // lambda = 1, gamma = 1: the Monte-Carlo return minus the value.
  const auto monte_carlo = generalized_advantages(rewards, values, next, {0, 0, 1}, 1.0, 1.0);
  EXPECT_NEAR(monte_carlo[0], 3.0 - 0.5, 1e-5);
  EXPECT_NEAR(monte_carlo[1], 2.0 - 0.2, 1e-5);
  // lambda = 0: the one-step TD error.
  const auto td = generalized_advantages(rewards, values, next, {0, 0, 0}, 0.9, 0.0);
  EXPECT_NEAR(td[0], 0.68, 1e-5);
  EXPECT_NEAR(td[1], -0.11, 1e-5);
}

TEST(Ppo, MaskedActionsGetZeroProbabilityAndAreNeverSampled) {
  for (const bool shared : {false, true}) {
    const EnvSpec spec = learner_test_spec(3, 4, 5, 0);
    PpoLearner learner(spec, config_of(CriticInput::State, {"actor.hidden=[8]", "critic.hidden=[8]",
                                                            std::string("network.share_parameters=") + (shared ? "true" : "false")}),
                       learner_context(1));
    std::vector<float> observations(12, 0.3f);
    std::vector<std::uint8_t> masks = {0, 0, 0, 1, 0, 1, 1, 1, 1, 1, 0, 1, 0, 0, 1};
    const torch::Tensor probabilities =
        learner.policy(torch::from_blob(observations.data(), {3, 1, 4}).clone(),
                       torch::from_blob(masks.data(), {3, 1, 5}, torch::kUInt8).clone());
    for (int agent = 0; agent < 3; ++agent)
      for (int a = 0; a < 5; ++a) {
        const float p = probabilities[agent][0][a].item<float>();
        if (masks[agent * 5 + a]) EXPECT_GT(p, 0.0f);
        else EXPECT_EQ(p, 0.0f) << "agent " << agent << " action " << a;
      }
    const std::vector<float> rewards(3, 0.0f);
    StepView view;
    view.observations = observations;
    view.action_masks = masks;
    view.rewards = rewards;
    std::vector<int> actions(3);
    Rng rng(2);
    std::set<int> agent1_actions;
    for (int i = 0; i < 300; ++i) {
      learner.act(view, ActMode::Explore, rng, actions);
      EXPECT_EQ(actions[0], 3);
      EXPECT_TRUE(actions[2] == 1 || actions[2] == 4);
      agent1_actions.insert(actions[1]);
    }
    EXPECT_EQ(agent1_actions.size(), 5u) << "agent 1 may do anything and explores all of it";
    learner.act(view, ActMode::Greedy, rng, actions);
    EXPECT_EQ(actions[0], 3);
  }
}

TEST(Ppo, MappoCriticReadsTheStateIppoTheObservation) {
  const EnvSpec spec = learner_test_spec(2, 3, 2, 5);
  PpoLearner ippo(spec, config_of(CriticInput::Observation, {"critic.hidden=[8]"}), learner_context(1));
  PpoLearner mappo(spec, config_of(CriticInput::State, {"critic.hidden=[8]"}), learner_context(1));
  EXPECT_EQ(ippo.critic_input_dim(), 3);
  EXPECT_EQ(mappo.critic_input_dim(), 5);
  PpoLearner without_state(learner_test_spec(2, 3, 2, 0), config_of(CriticInput::State, {"critic.hidden=[8]"}), learner_context(1));
  EXPECT_EQ(without_state.critic_input_dim(), 6);  // the observations side by side
  torch::NoGradGuard no_grad;
  const torch::Tensor states = torch::randn({4, 5});
  const torch::Tensor a = torch::randn({2, 4, 3}), b = torch::randn({2, 4, 3});
  EXPECT_TRUE(torch::equal(mappo.values(a, states), mappo.values(b, states)));
  EXPECT_FALSE(torch::equal(ippo.values(a, states), ippo.values(b, states)));
}

// The clipped surrogate at ratios inside and outside [1 - clip, 1 + clip], for positive and
// negative advantages, against values worked by hand (clip = 0.2). One update's test below runs
// at ratio 1, where neither branch of the clip acts; this one checks both (a max in place of
// the min, or a clamp on the wrong side, fails it).
TEST(Ppo, TheClippedSurrogateKeepsThePessimisticTermOnBothSides) {
  torch::NoGradGuard no_grad;
  const torch::Tensor ratio = torch::tensor({1.5, 1.5, 0.5, 0.5, 1.1, 0.9, 1.0});
  const torch::Tensor advantage = torch::tensor({2.0, -2.0, 2.0, -2.0, 3.0, -3.0, 4.0});
  const torch::Tensor surrogate = clipped_surrogate(ratio, advantage, 0.2);
  const std::vector<double> expected = {
      1.2 * 2.0,     // r above the range, A > 0: clipped to 1 + clip (the gain is capped)
      1.5 * -2.0,    // r above the range, A < 0: unclipped (the loss is not capped)
      0.5 * 2.0,     // r below the range, A > 0: unclipped
      0.8 * -2.0,    // r below the range, A < 0: clipped to 1 - clip
      1.1 * 3.0,     // inside the range: r A
      0.9 * -3.0,
      4.0,           // r = 1
  };
  ASSERT_EQ(surrogate.numel(), static_cast<std::int64_t>(expected.size()));
  for (std::size_t i = 0; i < expected.size(); ++i)
    EXPECT_NEAR(surrogate[static_cast<std::int64_t>(i)].item<double>(), expected[i], 1e-6) << i;
  // A wider clip leaves r = 1.5 unclipped.
  EXPECT_NEAR(clipped_surrogate(torch::tensor({1.5}), torch::tensor({2.0}), 0.6).item<double>(), 3.0, 1e-6);
}

// One rollout fed to a learner and to its twin (the same seed: the same networks), one epoch of
// one minibatch: the reported losses are those computed by hand from the twin's networks. On the
// first pass the ratio is exactly 1 and the values are the old ones, so
//   actor  = sum_m (-mean_t A_mt - c mean_t H_mt) / M, A standardised over the whole rollout,
//   critic = sum_m mean_t huber(V_mt - (R_mt - mu) / sigma) / M, R = GAE + V, mu and sigma the
//            running moments after this rollout's returns.
// A rollout of T steps of M agents with random observations, states and rewards (one episode,
// truncated at its end), the update's targets worked by hand from a twin's critic before the
// update: GAE per agent, the returns, their running moments and the standardised advantages.
struct HandRollout {
  static constexpr int M = 2, D = 3, A = 3, S = 4, T = 6;
  static constexpr double kGamma = 0.9, kLambda = 0.8;
  std::vector<float> obs = std::vector<float>(T * M * D), next = obs, states = std::vector<float>(T * S),
                     next_states = states, rewards = std::vector<float>(T * M);
  std::vector<std::uint8_t> masks = std::vector<std::uint8_t>(T * M * A, 1);
  std::vector<int> actions = std::vector<int>(T * M);

  HandRollout() {
    Rng data(9);
    for (auto* field : {&obs, &next, &states, &next_states, &rewards})
      for (auto& x : *field) x = static_cast<float>(data.uniform(-1.0, 1.0));
    for (int i = 0; i < T * M; ++i) actions[i] = i % A;
    masks[2] = 0;  // agent 0 at t = 0 may not take action 2 (it takes action 0)
  }
  void feed(PpoLearner& learner) {
    for (int t = 0; t < T; ++t) {
      const auto slice = [&](auto& v, int width) { return std::span(v).subspan(static_cast<std::size_t>(t) * width, width); };
      learner.observe({slice(obs, M * D), slice(masks, M * A), slice(states, S), slice(actions, M), slice(rewards, M),
                       slice(next, M * D), slice(masks, M * A), slice(next_states, S), false, t == T - 1});
    }
  }
  // Agent-major tensors [M, T, ...] of the rollout.
  torch::Tensor observations() { return torch::from_blob(obs.data(), {T, M, D}).transpose(0, 1).contiguous(); }
  torch::Tensor state() { return torch::from_blob(states.data(), {T, S}).clone(); }
  torch::Tensor mask() { return torch::from_blob(masks.data(), {T, M, A}, torch::kUInt8).transpose(0, 1).contiguous(); }
  torch::Tensor taken() {
    return torch::from_blob(actions.data(), {T, M}, torch::kInt).transpose(0, 1).to(torch::kLong).contiguous();
  }

  // What the update learns from, by hand from `before`, a twin that has not updated (its value
  // moments empty: its values are the critic's outputs, sigma 1 and mu 0).
  struct Targets {
    torch::Tensor old_values, standardised_advantages, value_targets;  // [M, T]
    RunningMoments moments;
  };
  Targets targets(PpoLearner& before) {
    torch::NoGradGuard no_grad;
    const torch::Tensor o = observations();
    const torch::Tensor no = torch::from_blob(next.data(), {T, M, D}).transpose(0, 1).contiguous();
    const torch::Tensor ns = torch::from_blob(next_states.data(), {T, S}).clone();
    const torch::Tensor v = before.values(o, state()), nv = before.values(no, ns);
    std::vector<float> all_returns, all_advantages;
    for (int agent = 0; agent < M; ++agent) {
      std::vector<float> r(T), values(T), next_values(T);
      for (int t = 0; t < T; ++t) {
        r[t] = rewards[t * M + agent];
        values[t] = v[agent][t].item<float>();
        next_values[t] = nv[agent][t].item<float>();
      }
      const auto advantages =
          generalized_advantages(r, values, next_values, std::vector<std::uint8_t>(T, 0), kGamma, kLambda);
      for (int t = 0; t < T; ++t) {
        all_advantages.push_back(advantages[t]);
        all_returns.push_back(advantages[t] + values[t]);
      }
    }
    Targets out;
    out.old_values = v;
    out.moments.add(all_returns.data(), all_returns.size());
    const torch::Tensor adv = torch::from_blob(all_advantages.data(), {M, T}).clone();
    out.standardised_advantages = (adv - adv.mean()) / (adv.std() + 1e-8);
    out.value_targets = (torch::from_blob(all_returns.data(), {M, T}).clone() - out.moments.mean) / out.moments.stddev();
    return out;
  }
};

TEST(Ppo, OneUpdatesLossesAreThoseComputedByHand) {
  using R = HandRollout;
  const EnvSpec spec = learner_test_spec(R::M, R::D, R::A, R::S);
  const auto config = config_of(CriticInput::State, {"actor.hidden=[8]", "critic.hidden=[8]", "epochs=1", "minibatches=1",
                                                     "num_envs=1", "gamma=0.9", "gae_lambda=0.8", "entropy_coef=0.05"});
  PpoLearner learner(spec, config, learner_context(4)), twin(spec, config, learner_context(4));
  HandRollout rollout;
  rollout.feed(learner);
  const Stats stats = learner.end_episode();
  ASSERT_EQ(stats.at("rollout_steps"), R::T);

  const HandRollout::Targets expected = rollout.targets(twin);
  torch::NoGradGuard no_grad;
  const torch::Tensor logits = twin.actor().forward(rollout.observations());
  const torch::Tensor entropy = nn::masked_entropy(logits, rollout.mask());
  // Ratio 1 everywhere: the surrogate is the advantage itself.
  const double actor = (-expected.standardised_advantages.mean(1) - 0.05 * entropy.mean(1)).sum().item<double>() / R::M;
  const double critic = (0.5 * (expected.old_values - expected.value_targets).pow(2)).mean(1).sum().item<double>() /
                        R::M;  // |error| < 10: Huber's square
  EXPECT_NEAR(stats.at("actor_loss"), actor, 1e-5);
  EXPECT_NEAR(stats.at("critic_loss"), critic, 1e-5);
  EXPECT_EQ(stats.at("clip_fraction"), 0.0);
  EXPECT_NEAR(stats.at("approx_kl"), 0.0, 1e-7);
  EXPECT_EQ(learner.value_moments().count, R::M * R::T);
}

// Three epochs with every branch of the losses active: from the second epoch on the probability
// ratios leave [1 - clip, 1 + clip] on both sides, the values move by more than value_clip, and
// value errors fall on both sides of the Huber threshold. The learner's reported losses are the
// means over its epochs; each epoch's is worked by hand from the networks it started from (a
// twin trained for that many epochs on the same rollout: the same Adam steps and minibatch
// order) against the log-probabilities and values the rollout was collected with.
TEST(Ppo, SeveralEpochsLossesAreThoseComputedByHandWithEveryClipActive) {
  using R = HandRollout;
  const EnvSpec spec = learner_test_spec(R::M, R::D, R::A, R::S);
  constexpr int kEpochs = 3;
  constexpr double kClip = 0.1, kValueClip = 0.05, kHuberDelta = 0.3, kEntropy = 0.05;
  const auto config_for = [&](int epochs) {
    return config_of(CriticInput::State,
                     {"actor.hidden=[8]", "critic.hidden=[8]", "epochs=" + std::to_string(epochs), "minibatches=1",
                      "num_envs=1", "gamma=0.9", "gae_lambda=0.8", "entropy_coef=0.05", "clip=0.1", "value_clip=0.05",
                      "value_loss=\"huber\"", "huber_delta=0.3", "actor.learning_rate=0.05",
                      "critic.learning_rate=0.05", "grad_clip_norm=0"});
  };
  HandRollout rollout;
  PpoLearner learner(spec, config_for(kEpochs), learner_context(4));
  rollout.feed(learner);
  const Stats stats = learner.end_episode();

  // started_from[k]: the networks epoch k starts from.
  std::vector<std::unique_ptr<PpoLearner>> started_from;
  for (int k = 0; k < kEpochs; ++k) {
    started_from.push_back(std::make_unique<PpoLearner>(spec, config_for(std::max(k, 1)), learner_context(4)));
    if (k > 0) {
      rollout.feed(*started_from.back());
      started_from.back()->end_episode();
    }
  }
  const HandRollout::Targets expected = rollout.targets(*started_from[0]);
  torch::NoGradGuard no_grad;
  const torch::Tensor o = rollout.observations(), mask = rollout.mask(), taken = rollout.taken().unsqueeze(-1);
  const torch::Tensor old_log_probabilities =
      nn::masked_log_softmax(started_from[0]->actor().forward(o), mask).gather(2, taken).squeeze(-1);
  const auto huber = [&](const torch::Tensor& error) {
    const torch::Tensor magnitude = error.abs();
    return torch::where(magnitude <= kHuberDelta, 0.5 * error.pow(2), kHuberDelta * (magnitude - 0.5 * kHuberDelta));
  };
  double actor_loss = 0, critic_loss = 0, clip_fraction = 0, approx_kl = 0;
  bool ratio_above = false, ratio_below = false, value_clipped = false, huber_linear = false, huber_square = false;
  for (int k = 0; k < kEpochs; ++k) {
    PpoLearner& start = *started_from[k];
    const torch::Tensor logits = start.actor().forward(o);
    const torch::Tensor log_probabilities = nn::masked_log_softmax(logits, mask).gather(2, taken).squeeze(-1);
    const torch::Tensor ratio = (log_probabilities - old_log_probabilities).exp();
    const torch::Tensor advantage = expected.standardised_advantages;
    // eq. 7 of Schulman et al.: the smaller of the plain and the clipped objective
    const torch::Tensor surrogate = torch::minimum(ratio * advantage, ratio.clamp(1 - kClip, 1 + kClip) * advantage);
    actor_loss += (-surrogate.mean(1) - kEntropy * nn::masked_entropy(logits, mask).mean(1)).sum().item<double>() / R::M;
    // The value loss: the larger of the plain and the clipped value's (MAPPO's value clipping).
    const torch::Tensor predicted = start.values(o, rollout.state());  // normalised units, as the targets
    const torch::Tensor moved = predicted - expected.old_values;
    const torch::Tensor clipped_value = expected.old_values + moved.clamp(-kValueClip, kValueClip);
    const torch::Tensor value_losses =
        torch::maximum(huber(predicted - expected.value_targets), huber(clipped_value - expected.value_targets));
    critic_loss += value_losses.mean(1).sum().item<double>() / R::M;
    clip_fraction += ((ratio - 1).abs() > kClip).to(torch::kDouble).mean().item<double>();
    approx_kl += (old_log_probabilities - log_probabilities).mean().item<double>();
    ratio_above |= (ratio > 1 + kClip).any().item<bool>();
    ratio_below |= (ratio < 1 - kClip).any().item<bool>();
    value_clipped |= (moved.abs() > kValueClip).any().item<bool>();
    huber_linear |= ((predicted - expected.value_targets).abs() > kHuberDelta).any().item<bool>();
    huber_square |= ((predicted - expected.value_targets).abs() < kHuberDelta).any().item<bool>();
  }
  ASSERT_TRUE(ratio_above && ratio_below) << "the ratio never left the clip range on both sides";
  ASSERT_TRUE(value_clipped) << "no value moved by more than value_clip";
  ASSERT_TRUE(huber_linear && huber_square) << "the value errors do not straddle the Huber threshold";
  EXPECT_NEAR(stats.at("actor_loss"), actor_loss / kEpochs, 1e-5);
  EXPECT_NEAR(stats.at("critic_loss"), critic_loss / kEpochs, 1e-5);
  EXPECT_NEAR(stats.at("clip_fraction"), clip_fraction / kEpochs, 1e-6);
  EXPECT_NEAR(stats.at("approx_kl"), approx_kl / kEpochs, 1e-6);
}

// The trainer's rounds: num_envs copies stepped in lockstep fill one stream each, and the
// round's first end_episode() updates on all of it; the others find nothing left.
TEST(Ppo, ARoundOfLockstepEpisodesIsOneUpdateOnEveryCopysTrajectory) {
  const Experiment experiment = load_experiment("configs/tests/spread_mappo.toml", {"algo.num_envs=3"});
  std::vector<std::unique_ptr<MultiAgentEnv>> envs;
  for (int k = 0; k < 3; ++k) envs.push_back(experiment.scenario->make(experiment.scenario_params, 1));
  auto learner = make_learner(*experiment.algorithm, envs[0]->spec(), experiment.algo_params, learner_context(1));
  ASSERT_EQ(learner->parallel_envs(), 3);
  auto& ppo = dynamic_cast<PpoLearner&>(*learner);
  const std::vector<MultiAgentEnv*> pointers{envs[0].get(), envs[1].get(), envs[2].get()};
  const std::vector<std::uint64_t> seeds{5, 6, 7};
  Rng rng(3);
  const auto results = run_episodes_in_lockstep(pointers, *learner, rng, seeds);
  ASSERT_EQ(results.size(), 3u);
  const int horizon = envs[0]->spec().horizon;
  for (const auto& result : results) EXPECT_EQ(result.steps, horizon);
  EXPECT_NE(results[0].return_mean, results[1].return_mean) << "each copy plays its own seed";
  EXPECT_EQ(ppo.rollout_length(), static_cast<std::size_t>(3 * horizon));
  const Stats first = learner->end_episode();
  EXPECT_EQ(first.at("rollout_steps"), 3 * horizon);
  EXPECT_TRUE(learner->end_episode().empty());
  EXPECT_EQ(ppo.rollout_length(), 0u);
  // A transition of a copy the learner does not collect from is refused.
  const std::vector<float> o(envs[0]->spec().observation_size(), 0.0f), r(3, 0.0f), st(envs[0]->spec().state_dim, 0.0f);
  const std::vector<std::uint8_t> mk(envs[0]->spec().mask_size(), 1);
  const std::vector<int> a(3, 0);
  TransitionView stray{o, mk, st, a, r, o, mk, st, false, false, 3};
  EXPECT_THROW(learner->observe(stray), Error);
}

// A checkpoint taken with a rollout half collected continues exactly.
TEST(Ppo, ACheckpointOfAHalfCollectedRolloutContinuesExactly) {
  const Experiment experiment = load_experiment("configs/tests/spread_ippo.toml", {"algo.num_envs=2"});
  auto env = experiment.scenario->make(experiment.scenario_params, 1);
  auto a = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, learner_context(2));
  Rng rng(5);
  run_episode(*env, *a, ActMode::Explore, rng, 11, true);
  a->end_episode();  // stream 0 ended, stream 1 never opened: the update runs
  run_episode(*env, *a, ActMode::Explore, rng, 12, true);  // held, not yet updated on
  BinaryWriter saved;
  a->save(saved);
  auto b = make_learner(*experiment.algorithm, env->spec(), experiment.algo_params, learner_context(77));
  BinaryReader reader(saved.bytes(), "checkpoint");
  b->load(reader);
  Rng rng_a = rng, rng_b = rng;
  const Stats sa = a->end_episode(), sb = b->end_episode();
  ASSERT_FALSE(sa.empty());
  EXPECT_EQ(sa, sb);
  const auto ra = run_episode(*env, *a, ActMode::Explore, rng_a, 13, true);
  const auto rb = run_episode(*env, *b, ActMode::Explore, rng_b, 13, true);
  EXPECT_EQ(ra.agent_returns, rb.agent_returns);
}

TEST(Ppo, ANonFiniteLogitStopsActingNamingTheAgent) {
  const EnvSpec spec = learner_test_spec(2, 2, 3, 0);
  PpoLearner learner(spec, config_of(CriticInput::Observation, {"actor.hidden=[4]"}), learner_context(1));
  {
    torch::NoGradGuard no_grad;
    learner.actor()->parameters().back()[1].fill_(std::numeric_limits<float>::quiet_NaN());
  }
  std::vector<float> observations(4, 0.1f), rewards(2, 0.0f);
  std::vector<std::uint8_t> masks(6, 1);
  StepView view;
  view.observations = observations;
  view.action_masks = masks;
  view.rewards = rewards;
  std::vector<int> actions(2);
  Rng rng(1);
  try {
    learner.act(view, ActMode::Explore, rng, actions);
    FAIL() << "expected a NumericalError";
  } catch (const NumericalError& error) {
    EXPECT_EQ(error.fault().quantity, "policy_logit");
    EXPECT_EQ(error.fault().agent, 1);
  }
}

}  // namespace
}  // namespace marl::algorithms
