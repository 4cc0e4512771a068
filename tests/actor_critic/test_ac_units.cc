// Unit tests of the actor-critic learners (iac, maddpg): the masked softmax policy and its
// gradient, the straight-through Gumbel-Softmax, the critics' input assembly, the return
// estimates, soft target updates and checkpoint round trips.

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <array>

#include "algorithms/iac/iac_learner.h"
#include "algorithms/maddpg/maddpg_learner.h"
#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/registry.h"
#include "framework/train/experiment.h"
#include "framework/train/trainer.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

using algorithms::critic_input;
using algorithms::critic_inputs_with_own_actions;
using algorithms::global_critic_input;
using algorithms::gumbel_noise;
using algorithms::gumbel_softmax_st;

// A learner and its environment, built from a test config (plus overrides).
struct Built {
  Experiment experiment;
  std::unique_ptr<MultiAgentEnv> env;
  std::unique_ptr<Learner> learner;
};

Built build(const std::string& config, const std::vector<std::string>& sets) {
  Built b{load_experiment(config, sets), nullptr, nullptr};
  b.env = b.experiment.scenario->make(b.experiment.scenario_params, b.experiment.seed);
  LearnerContext context;
  context.seed = b.experiment.seed;
  context.total_episodes = b.experiment.trainer.episodes;
  b.learner = make_learner(*b.experiment.algorithm, b.env->spec(), b.experiment.algo_params, context);
  return b;
}

TEST(ActorCritic, MaskedSoftmaxPolicyGivesIllegalActionsZeroProbabilityAndGradient) {
  torch::manual_seed(0);
  const torch::Tensor logits = torch::randn({2, 4, 5}).set_requires_grad(true);
  const torch::Tensor mask = torch::tensor({1, 0, 1, 0, 1}, torch::kUInt8).expand({2, 4, 5}).contiguous();
  const torch::Tensor p = nn::masked_softmax(logits, mask);
  EXPECT_TRUE(torch::allclose(p.sum(-1), torch::ones({2, 4})));
  EXPECT_EQ(p.index({"...", 1}).abs().max().item<float>(), 0.0f);
  EXPECT_EQ(p.index({"...", 3}).abs().max().item<float>(), 0.0f);
  // Policy-gradient and entropy terms as the IAC loss forms them.
  const torch::Tensor actions = torch::tensor({0, 2, 4, 2}, torch::kLong).expand({2, 4});
  const torch::Tensor log_p = nn::masked_log_softmax(logits, mask).gather(2, actions.unsqueeze(-1)).squeeze(-1);
  const torch::Tensor loss = -(log_p * torch::randn({2, 4})).sum() - nn::masked_entropy(logits, mask).sum() +
                             (p * torch::randn({2, 4, 5})).sum();
  loss.backward();
  const torch::Tensor grad = logits.grad();
  EXPECT_TRUE(torch::isfinite(grad).all().item<bool>());
  EXPECT_EQ(grad.index({"...", 1}).abs().max().item<float>(), 0.0f);
  EXPECT_EQ(grad.index({"...", 3}).abs().max().item<float>(), 0.0f);
  EXPECT_GT(grad.index({"...", 0}).abs().max().item<float>(), 0.0f);
}

TEST(ActorCritic, IacSamplesOnlyLegalActionsAndItsPolicyIsMasked) {
  auto b = build("configs/tests/climbing_iac.toml", {});
  auto& iac = dynamic_cast<algorithms::IacLearner&>(*b.learner);
  std::vector<float> obs(b.env->spec().observation_size(), 0.0f);
  std::vector<std::uint8_t> masks = {0, 1, 1, 1, 0, 1};
  std::vector<float> rewards(2, 0.0f);
  StepView view;
  view.observations = obs;
  view.action_masks = masks;
  view.rewards = rewards;
  Rng rng(3);
  std::vector<int> actions(2);
  std::array<int, 6> counts{};
  for (int i = 0; i < 2000; ++i) {
    iac.act(view, ActMode::Explore, rng, actions);
    ++counts[actions[0]];
    ++counts[3 + actions[1]];
  }
  EXPECT_EQ(counts[0], 0);
  EXPECT_EQ(counts[4], 0);
  EXPECT_GT(counts[1], 0);
  EXPECT_GT(counts[2], 0);
  iac.act(view, ActMode::Greedy, rng, actions);
  EXPECT_NE(actions[0], 0);
  EXPECT_NE(actions[1], 1);
  torch::NoGradGuard no_grad;
  const auto p = iac.policy(torch::zeros({2, 1, b.env->spec().obs_dim}),
                            torch::tensor({0, 1, 1, 1, 0, 1}, torch::kUInt8).view({2, 1, 3}));
  EXPECT_EQ(p[0][0][0].item<float>(), 0.0f);
  EXPECT_EQ(p[1][0][1].item<float>(), 0.0f);
}

TEST(ActorCritic, StraightThroughGumbelSoftmaxIsOneHotLegalAndPassesGradients) {
  torch::manual_seed(1);
  const int agents = 3, batch = 64, actions = 6;
  const torch::Tensor logits = (3 * torch::randn({agents, batch, actions})).set_requires_grad(true);
  torch::Tensor mask = torch::rand({agents, batch, actions}) < 0.5;
  mask.index_put_({"...", 2}, true);  // at least one legal action per row
  mask = mask.to(torch::kUInt8);
  Rng rng(5);
  const torch::Tensor noise = gumbel_noise(rng, {agents, batch, actions});
  const torch::Tensor y = gumbel_softmax_st(logits, mask, noise, 0.7);
  // Forward: one-hot, on a legal action, the legal argmax of logits + noise.
  const torch::Tensor hot = y.detach();
  EXPECT_TRUE(torch::allclose(hot.sum(-1), torch::ones({agents, batch}), 0, 1e-6));
  EXPECT_TRUE(torch::allclose(std::get<0>(hot.max(-1)), torch::ones({agents, batch}), 0, 1e-6));
  EXPECT_EQ((hot * (1 - mask.to(torch::kFloat))).abs().max().item<float>(), 0.0f);
  const torch::Tensor expected = nn::masked_argmax(logits.detach() + noise, mask);
  EXPECT_TRUE(torch::equal(hot.argmax(-1), expected));
  // Backward: the relaxed softmax's gradient reaches the legal logits, none the illegal ones.
  (y * torch::randn({agents, batch, actions})).sum().backward();
  const torch::Tensor grad = logits.grad();
  EXPECT_GT(grad.abs().sum().item<float>(), 0.0f);
  EXPECT_EQ((grad * (1 - mask.to(torch::kFloat))).abs().max().item<float>(), 0.0f);
  // The noise draws are reproducible from the seed.
  Rng again(5);
  EXPECT_TRUE(torch::equal(noise, gumbel_noise(again, {agents, batch, actions})));
}

TEST(ActorCritic, CriticInputIsGlobalStateThenJointOneHotActionsInAgentOrder) {
  const int agents = 3, batch = 2, actions = 4, obs = 2, state_dim = 5;
  const torch::Tensor state = torch::arange(batch * state_dim, torch::kFloat).view({batch, state_dim});
  const torch::Tensor chosen = torch::tensor({{1, 3}, {0, 2}, {3, 3}}, torch::kLong);  // [N, B]
  const torch::Tensor joint = torch::one_hot(chosen, actions).to(torch::kFloat);
  const torch::Tensor observations = torch::arange(agents * batch * obs, torch::kFloat).view({agents, batch, obs});
  const torch::Tensor global = global_critic_input(observations, state);
  EXPECT_TRUE(torch::equal(global, state));
  const torch::Tensor x = critic_input(global, joint);
  ASSERT_EQ(x.sizes(), (std::vector<std::int64_t>{batch, state_dim + agents * actions}));
  for (int b = 0; b < batch; ++b) {
    for (int s = 0; s < state_dim; ++s) EXPECT_EQ(x[b][s].item<float>(), state[b][s].item<float>());
    for (int agent = 0; agent < agents; ++agent)
      for (int a = 0; a < actions; ++a)
        EXPECT_EQ(x[b][state_dim + agent * actions + a].item<float>(), chosen[agent][b].item<std::int64_t>() == a ? 1.f : 0.f)
            << "batch " << b << " agent " << agent << " action " << a;
  }
  // Without a state: all observations, agent 0 first.
  const torch::Tensor fallback = global_critic_input(observations, torch::Tensor());
  ASSERT_EQ(fallback.sizes(), (std::vector<std::int64_t>{batch, agents * obs}));
  for (int b = 0; b < batch; ++b)
    for (int agent = 0; agent < agents; ++agent)
      for (int o = 0; o < obs; ++o)
        EXPECT_EQ(fallback[b][agent * obs + o].item<float>(), observations[agent][b][o].item<float>());
  // The actors' inputs: member i carries its own (relaxed) action in slot i.
  const torch::Tensor own = torch::full({agents, batch, actions}, 0.25f);
  const torch::Tensor xs = critic_inputs_with_own_actions(global, joint, own);
  ASSERT_EQ(xs.sizes(), (std::vector<std::int64_t>{agents, batch, state_dim + agents * actions}));
  for (int m = 0; m < agents; ++m)
    for (int b = 0; b < batch; ++b) {
      for (int s = 0; s < state_dim; ++s) EXPECT_EQ(xs[m][b][s].item<float>(), state[b][s].item<float>());
      for (int agent = 0; agent < agents; ++agent)
        for (int a = 0; a < actions; ++a) {
          const float want = agent == m ? 0.25f : (chosen[agent][b].item<std::int64_t>() == a ? 1.f : 0.f);
          EXPECT_EQ(xs[m][b][state_dim + agent * actions + a].item<float>(), want);
        }
    }
}

TEST(ActorCritic, SegmentReturnsAreNStepOrMonteCarloAndStopAtTerminals) {
  const std::vector<float> r = {1, 2, 3, 4};
  const std::vector<float> v = {10, 20, 30, 40};  // V(o_{t+1})
  const std::vector<std::uint8_t> none = {0, 0, 0, 0};
  const double g = 0.5;
  // Monte-Carlo to the end of the segment, bootstrapped from V at the cut.
  auto mc = algorithms::segment_returns(r, v, none, g, 0);
  EXPECT_FLOAT_EQ(mc[3], 4 + 0.5f * 40);
  EXPECT_FLOAT_EQ(mc[0], 1 + 0.5f * 2 + 0.25f * 3 + 0.125f * 4 + 0.0625f * 40);
  // Two-step returns.
  auto two = algorithms::segment_returns(r, v, none, g, 2);
  EXPECT_FLOAT_EQ(two[0], 1 + 0.5f * 2 + 0.25f * 20);
  EXPECT_FLOAT_EQ(two[2], 3 + 0.5f * 4 + 0.25f * 40);
  EXPECT_FLOAT_EQ(two[3], 4 + 0.5f * 40);
  // A terminal transition ends the sum without a bootstrap.
  auto terminal = algorithms::segment_returns(r, v, {0, 1, 0, 0}, g, 0);
  EXPECT_FLOAT_EQ(terminal[0], 1 + 0.5f * 2);
  EXPECT_FLOAT_EQ(terminal[1], 2);
}

TEST(ActorCritic, MaddpgTargetsStartEqualAndFollowBySoftUpdates) {
  auto b = build("configs/tests/spread_maddpg.toml", {"algo.replay.warmup=50", "algo.batch_size=32", "algo.tau=0.1",
                                                       "algo.train_every=1000000"});
  auto& maddpg = dynamic_cast<algorithms::MaddpgLearner&>(*b.learner);
  auto params = [](auto& net) {
    std::vector<torch::Tensor> copies;
    for (const auto& p : net->parameters()) copies.push_back(p.detach().clone());
    return copies;
  };
  const auto actor0 = params(maddpg.actor()), target_actor0 = params(maddpg.target_actor());
  const auto critic0 = params(maddpg.critic()), target_critic0 = params(maddpg.target_critic());
  for (std::size_t i = 0; i < actor0.size(); ++i) EXPECT_TRUE(torch::equal(actor0[i], target_actor0[i]));
  for (std::size_t i = 0; i < critic0.size(); ++i) EXPECT_TRUE(torch::equal(critic0[i], target_critic0[i]));
  Rng rng(1);
  for (int e = 0; e < 3; ++e) run_episode(*b.env, maddpg, ActMode::Explore, rng, 100 + e, true);
  ASSERT_GE(maddpg.buffer().size(), 50u);
  maddpg.update();
  const auto actor1 = params(maddpg.actor()), target_actor1 = params(maddpg.target_actor());
  const auto critic1 = params(maddpg.critic()), target_critic1 = params(maddpg.target_critic());
  bool actor_moved = false, critic_moved = false;
  for (std::size_t i = 0; i < actor1.size(); ++i) {
    actor_moved |= !torch::equal(actor1[i], actor0[i]);
    EXPECT_TRUE(torch::allclose(target_actor1[i], 0.1 * actor1[i] + 0.9 * target_actor0[i], 1e-5, 1e-6));
  }
  for (std::size_t i = 0; i < critic1.size(); ++i) {
    critic_moved |= !torch::equal(critic1[i], critic0[i]);
    EXPECT_TRUE(torch::allclose(target_critic1[i], 0.1 * critic1[i] + 0.9 * target_critic0[i], 1e-5, 1e-6));
  }
  EXPECT_TRUE(actor_moved);
  EXPECT_TRUE(critic_moved);
}

// One update's critic loss worked by hand from the stored transitions and the minibatch the
// learner drew: y_i = r_i + gamma (1 - terminated) Q'_i(x', a'), a'_j the legal argmax of target
// actor j on o'_j, and the loss sum_i mean_b (y_i - Q_i(x, a))^2 / N. The target actor and critic
// are moved away from the online ones first, so an update that bootstrapped from the online
// networks (or valued the next actions of the online actor) gives another loss.
TEST(ActorCritic, MaddpgCriticLossIsTheTdErrorOfTheTargetNetworksByHand) {
  const int M = 2, D = 3, A = 3, S = 4, stored = 12, batch = 6;
  const EnvSpec spec = marl::testing::learner_test_spec(M, D, A, S);
  config::Table table;
  config::apply_overrides(table, {"actor.hidden=[8]", "critic.hidden=[8]", "replay.capacity=32", "replay.warmup=4",
                                  "batch_size=6", "gamma=0.9", "target_actions=\"greedy\""});
  algorithms::MaddpgLearner learner(
      spec, algorithms::MaddpgConfig::from_params(config::validate_section("algo", algorithms::maddpg_schema(), table)),
      marl::testing::learner_context(5));
  Rng data(13);
  for (int t = 0; t < stored; ++t) {
    std::vector<float> observations(M * D), next_observations(M * D), rewards(M), state(S), next_state(S);
    for (auto* field : {&observations, &next_observations, &rewards, &state, &next_state})
      for (auto& x : *field) x = static_cast<float>(data.uniform(-1.0, 1.0));
    std::vector<std::uint8_t> masks(M * A, 1), next_masks(M * A, 1);
    next_masks[t % (M * A)] = 0;  // a next action of one agent illegal
    const std::vector<int> actions{t % A, (t + 1) % A};
    learner.observe({observations, masks, state, actions, rewards, next_observations, next_masks, next_state,
                     t % 4 == 3, false});
  }
  {
    torch::NoGradGuard no_grad;
    for (torch::nn::Module* target : {static_cast<torch::nn::Module*>(&*learner.target_actor()),
                                      static_cast<torch::nn::Module*>(learner.target_critic().ptr().get())})
      for (auto& parameter : target->parameters())
        parameter.add_(torch::cos(torch::arange(parameter.numel(), torch::kFloat).reshape(parameter.sizes())) * 0.4);
  }
  // Every stored transition's values under the networks before the update changes them.
  const ReplayStorage& storage = learner.buffer().storage();
  const auto one_hot = [&](int action) { return torch::one_hot(torch::tensor(action), A).to(torch::kFloat); };
  std::vector<std::array<double, M>> q(stored), y(stored);
  int next_actions_differ = 0;
  {
    torch::NoGradGuard no_grad;
    for (int slot = 0; slot < stored; ++slot) {
      const TransitionView t = storage.at(slot);
      std::vector<torch::Tensor> taken{torch::tensor(std::vector<float>(t.state.begin(), t.state.end()))};
      std::vector<torch::Tensor> next{torch::tensor(std::vector<float>(t.next_state.begin(), t.next_state.end()))};
      for (int j = 0; j < M; ++j) {
        const torch::Tensor next_observation =
            torch::tensor(std::vector<float>(t.next_observations.begin() + j * D, t.next_observations.begin() + (j + 1) * D));
        const torch::Tensor target_logits = learner.target_actor().forward(next_observation.view({1, 1, D}).expand({M, 1, D}))[j][0];
        const torch::Tensor online_logits = learner.actor().forward(next_observation.view({1, 1, D}).expand({M, 1, D}))[j][0];
        int best = -1, online_best = -1;
        for (int a = 0; a < A; ++a) {
          if (!t.next_masks[j * A + a]) continue;
          if (best < 0 || target_logits[a].item<float>() > target_logits[best].item<float>()) best = a;
          if (online_best < 0 || online_logits[a].item<float>() > online_logits[online_best].item<float>()) online_best = a;
        }
        next_actions_differ += best != online_best;
        taken.push_back(one_hot(t.actions[j]));
        next.push_back(one_hot(best));
      }
      const torch::Tensor online_q = learner.critic()->forward(torch::cat(taken).unsqueeze(0)).squeeze(-1);   // [M, 1]
      const torch::Tensor target_q = learner.target_critic()->forward(torch::cat(next).unsqueeze(0)).squeeze(-1);
      for (int i = 0; i < M; ++i) {
        q[slot][i] = online_q[i][0].item<double>();
        y[slot][i] = t.rewards[i] + 0.9 * (t.terminated ? 0.0 : target_q[i][0].item<double>());
      }
    }
  }
  ASSERT_GT(next_actions_differ, 0) << "target and online actors agree on every next action";
  const Stats stats = learner.update();
  const SampledIndices& sample = learner.last_sample();
  ASSERT_EQ(sample.batch, static_cast<std::size_t>(batch));
  double loss = 0.0;
  for (int i = 0; i < M; ++i)
    for (int b = 0; b < batch; ++b) {
      const std::size_t slot = sample.slots[b];
      loss += std::pow(y[slot][i] - q[slot][i], 2) / batch;
    }
  EXPECT_NEAR(stats.at("critic_loss"), loss / M, 1e-5 * std::max(1.0, loss));
}

// One IAC update's losses worked by hand from a twin that did not update: 2-step returns
// bootstrapped by the critic on the next observations, each agent's advantages standardised over
// its own steps (unbiased std), the policy-gradient loss with its entropy bonus and the weighted
// value loss, each a sum over agents of per-agent means, reported per agent.
TEST(ActorCritic, IacUpdatesLossesAreThoseComputedByHand) {
  const int M = 2, D = 3, A = 3, T = 6;
  const double gamma = 0.9, entropy_coef = 0.05, value_coef = 0.5;
  const EnvSpec spec = marl::testing::learner_test_spec(M, D, A, 0);
  config::Table table;
  config::apply_overrides(table, {"actor.hidden=[8]", "critic.hidden=[8]", "gamma=0.9", "returns=\"nstep\"",
                                  "n_steps=2", "entropy_coef=0.05", "value_coef=0.5", "normalize_advantage=true"});
  const auto config = algorithms::IacConfig::from_params(config::validate_section("algo", algorithms::iac_schema(), table));
  algorithms::IacLearner learner(spec, config, marl::testing::learner_context(6)), twin(spec, config, marl::testing::learner_context(6));
  Rng data(17);
  std::vector<float> obs(T * M * D), next(T * M * D), rewards(T * M);
  for (auto* field : {&obs, &next, &rewards})
    for (auto& x : *field) x = static_cast<float>(data.uniform(-1.0, 1.0));
  std::vector<std::uint8_t> masks(T * M * A, 1);
  masks[4] = 0;  // agent 1 at t = 0 may not take action 1
  std::vector<int> actions(T * M);
  for (int i = 0; i < T * M; ++i) actions[i] = (i * 2) % A;
  for (int t = 0; t < T; ++t) {
    const auto slice = [&](auto& v, int width) { return std::span(v).subspan(static_cast<std::size_t>(t) * width, width); };
    learner.observe({slice(obs, M * D), slice(masks, M * A), {}, slice(actions, M), slice(rewards, M),
                     slice(next, M * D), slice(masks, M * A), {}, false, t == T - 1});
  }
  const Stats stats = learner.end_episode();

  torch::NoGradGuard no_grad;
  const auto agent_major = [&](std::vector<float>& v) { return torch::from_blob(v.data(), {T, M, D}).transpose(0, 1).contiguous(); };
  const torch::Tensor values = twin.critic()->forward(agent_major(obs)).squeeze(-1);        // [M, T]
  const torch::Tensor next_values = twin.critic()->forward(agent_major(next)).squeeze(-1);  // [M, T]
  const torch::Tensor logits = twin.actor().forward(agent_major(obs));                      // [M, T, A]
  const torch::Tensor mask = torch::from_blob(masks.data(), {T, M, A}, torch::kUInt8).transpose(0, 1).contiguous();
  const torch::Tensor log_policy = nn::masked_log_softmax(logits, mask), entropy = nn::masked_entropy(logits, mask);
  double actor_loss = 0, critic_loss = 0;
  for (int i = 0; i < M; ++i) {
    std::vector<double> advantage(T), log_probability(T);
    double value_error = 0;
    for (int t = 0; t < T; ++t) {
      // G_t = r_t + gamma r_{t+1} + gamma^2 V(o_{t+2}); the last step bootstraps at once.
      const double r = rewards[t * M + i];
      const double g = t + 1 < T ? r + gamma * rewards[(t + 1) * M + i] + gamma * gamma * next_values[i][t + 1].item<double>()
                                 : r + gamma * next_values[i][t].item<double>();
      advantage[t] = g - values[i][t].item<double>();
      value_error += advantage[t] * advantage[t] / T;
      log_probability[t] = log_policy[i][t][actions[t * M + i]].item<double>();
    }
    double mean = 0, variance = 0;
    for (double a : advantage) mean += a / T;
    for (double a : advantage) variance += (a - mean) * (a - mean) / (T - 1);
    double policy_term = 0;
    for (int t = 0; t < T; ++t) policy_term += (advantage[t] - mean) / (std::sqrt(variance) + 1e-8) * log_probability[t] / T;
    actor_loss += -policy_term - entropy_coef * entropy[i].mean().item<double>();
    critic_loss += value_coef * value_error;
  }
  EXPECT_NEAR(stats.at("actor_loss"), actor_loss / M, 1e-5);
  EXPECT_NEAR(stats.at("critic_loss"), critic_loss / M, 1e-5);
}

// Trains a learner for a few episodes, checkpoints it into a second learner, then runs both on
// the same episodes and exploration stream: they must act and learn identically.
void expect_round_trip(const std::string& config, const std::vector<std::string>& sets) {
  auto a = build(config, sets);
  auto b = build(config, sets);
  Rng rng(11);
  for (int e = 0; e < 6; ++e) {
    run_episode(*a.env, *a.learner, ActMode::Explore, rng, 200 + e, true);
    a.learner->end_episode();
  }
  BinaryWriter writer;
  a.learner->save(writer);
  BinaryReader reader(writer.bytes(), "test checkpoint");
  b.learner->load(reader);
  Rng rng_b = rng;
  for (int e = 0; e < 4; ++e) {
    const auto ra = run_episode(*a.env, *a.learner, ActMode::Explore, rng, 300 + e, true);
    const auto rb = run_episode(*b.env, *b.learner, ActMode::Explore, rng_b, 300 + e, true);
    EXPECT_EQ(ra.return_mean, rb.return_mean) << "episode " << e;
    EXPECT_EQ(ra.update_means, rb.update_means) << "episode " << e;
    EXPECT_EQ(a.learner->end_episode(), b.learner->end_episode()) << "episode " << e;
  }
  const auto ea = evaluate(*a.env, *a.learner, 1000, 3), eb = evaluate(*b.env, *b.learner, 1000, 3);
  for (std::size_t i = 0; i < ea.size(); ++i) EXPECT_EQ(ea[i].return_mean, eb[i].return_mean);
  // (Torch's module archives are not byte-reproducible, so the comparison is behavioural.)
}

TEST(ActorCritic, IacCheckpointRoundTripContinuesIdentically) {
  expect_round_trip("configs/tests/spread_iac.toml", {"algo.update_every=10"});
}

TEST(ActorCritic, MaddpgCheckpointRoundTripContinuesIdentically) {
  expect_round_trip("configs/tests/spread_maddpg.toml", {"algo.replay.warmup=60", "algo.batch_size=16",
                                                        "algo.epsilon.start=0.3"});
}

}  // namespace
}  // namespace marl
