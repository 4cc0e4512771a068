// VDN and QMIX: the mixers (VDN's sum; QMIX's non-negative weights and monotonicity), one
// update's loss by hand for both mixers and both team rewards, what the mixer reads, the
// checkpoint round trip, the numerical guard, and the parameters each algorithm declares.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <limits>
#include <set>

#include "algorithms/value_decomposition/value_decomposition_learner.h"

#include "framework/config/loader.h"
#include "framework/core/archive.h"
#include "framework/core/registry.h"
#include "tests/learner_checks/native_backend_agreement.h"
#include "tests/learner_checks/target_updates.h"
#include "tests/framework/test_helpers.h"

namespace marl::algorithms {
namespace {

using marl::testing::learner_context;
using marl::testing::learner_test_spec;

using ::testing::HasSubstr;

ValueDecompositionConfig config_of(MixerKind mixer, const std::vector<std::string>& sets) {
  config::Table table;
  config::apply_overrides(table, sets);
  const auto params =
      config::validate_section("algo", mixer == MixerKind::Qmix ? qmix_schema() : vdn_schema(), table);
  return ValueDecompositionConfig::from_params(params, mixer);
}

TEST(Vdn, TheTeamValueIsTheSumOfTheAgentValues) {
  const torch::Tensor values = torch::tensor({{1.0f, -2.0f, 4.5f}, {0.0f, 3.0f, -1.0f}});
  EXPECT_TRUE(torch::allclose(vdn_mix(values), torch::tensor({3.5f, 2.0f})));
  // Through the learner: mix() ignores the state and sums.
  ValueDecompositionLearner<UniformSampler> learner(learner_test_spec(3, 2, 2, 4), config_of(MixerKind::Vdn, {"network.hidden=[4]"}),
                                                    learner_context(1));
  EXPECT_TRUE(torch::allclose(learner.mix(values, torch::randn({2, 4})), torch::tensor({3.5f, 2.0f})));
  EXPECT_FALSE(learner.mixer());
}

// The hypernetworks' raw outputs are driven negative on purpose (every parameter of the mixer
// set below zero): the mixing weights stay non-negative, and every dQ_tot / dQ_m is >= 0 at
// random values and states, while Q_tot is not a plain sum (the mixer is not VDN in disguise).
TEST(Qmix, MixingWeightsAreNonNegativeAndQTotalIsMonotonicInEveryAgentValue) {
  QmixMixerOptions options;
  options.agents = 3;
  options.state_dim = 5;
  options.embed_dim = 8;
  options.hypernet_hidden = 16;
  options.seed = 7;
  for (const bool negative : {false, true}) {
    QmixMixer mixer(options);
    if (negative) {
      torch::NoGradGuard no_grad;
      for (auto& parameter : mixer->parameters()) parameter.copy_(-parameter.abs() - 0.1);
    }
    torch::manual_seed(3);
    const torch::Tensor states = torch::randn({64, 5}) * 3.0;
    const auto [w1, w2] = mixer->mixing_weights(states);
    EXPECT_EQ(w1.sizes(), (std::vector<std::int64_t>{64, 3, 8}));
    EXPECT_EQ(w2.sizes(), (std::vector<std::int64_t>{64, 8, 1}));
    EXPECT_GE(w1.min().item<float>(), 0.0f);
    EXPECT_GE(w2.min().item<float>(), 0.0f);
    torch::Tensor values = (torch::randn({64, 3}) * 5.0).set_requires_grad(true);
    const torch::Tensor total = mixer->forward(values, states);
    ASSERT_EQ(total.sizes(), (std::vector<std::int64_t>{64}));
    total.sum().backward();
    EXPECT_GE(values.grad().min().item<float>(), 0.0f) << (negative ? "negative hypernetworks" : "as initialised");
    EXPECT_GT(values.grad().max().item<float>(), 0.0f);
    // Raising one agent's value never lowers Q_tot.
    torch::NoGradGuard no_grad;
    for (int m = 0; m < 3; ++m) {
      torch::Tensor raised = values.detach().clone();
      raised.select(1, m).add_(2.0);
      EXPECT_TRUE((mixer->forward(raised, states) >= mixer->forward(values.detach(), states) - 1e-5).all().item<bool>());
    }
    EXPECT_FALSE(torch::allclose(total.detach(), values.detach().sum(1), 1e-2, 1e-2));
  }
}

TEST(Qmix, TheMixerReadsTheStateOrTheObservationsSideBySide) {
  const auto config = config_of(MixerKind::Qmix, {"network.hidden=[4]", "mixer.embed_dim=4", "mixer.hypernet_hidden=0"});
  ValueDecompositionLearner<UniformSampler> with_state(learner_test_spec(2, 3, 2, 5), config, learner_context(1));
  EXPECT_EQ(with_state.mixer_input_dim(), 5);
  ValueDecompositionLearner<UniformSampler> without_state(learner_test_spec(2, 3, 2, 0), config, learner_context(1));
  EXPECT_EQ(without_state.mixer_input_dim(), 6);
  EXPECT_EQ(without_state.mixer()->options().hypernet_hidden, 0);
}

// One update's loss recomputed from a twin learner (the same seed, so the same initial
// networks), the stored transitions and the minibatch the learner drew:
//   y = r_team + gamma (1 - terminated) Q_tot^target(s', a'),  a'_m = legal argmax of the online
//   network (double), valued by agent m's target network; loss = mean w (y - Q_tot(s, a))^2.
// The twin's online network is perturbed in the same way as the learner's, so that online and
// target differ; the PER weights are unequal after a first update.
void expect_update_loss_by_hand(MixerKind mixer, const std::string& team_reward) {
  SCOPED_TRACE(std::string(mixer == MixerKind::Qmix ? "qmix" : "vdn") + ", team reward " + team_reward);
  const int M = 3, D = 2, A = 3, S = 4, batch = 5, stored = 12;
  const EnvSpec spec = learner_test_spec(M, D, A, S);
  const auto config = config_of(mixer, {"network.hidden=[8]", "replay.capacity=32", "replay.warmup=4", "batch_size=5",
                                        "gamma=0.9", "replay.kind=\"prioritized\"", "target_update=\"hard\"",
                                        "hard_update_every=1000", "grad_clip_norm=0", "target=\"double\"",
                                        "team_reward=\"" + team_reward + "\""});
  using Learner = ValueDecompositionLearner<PrioritizedSampler>;
  Learner learner(spec, config, learner_context(5)), twin(spec, config, learner_context(5));
  Rng rng(11);
  for (Learner* l : {&learner, &twin}) {
    Rng data(11);
    for (int t = 0; t < stored; ++t) {
      std::vector<float> observations(M * D), next_observations(M * D), rewards(M), state(S), next_state(S);
      for (auto* field : {&observations, &next_observations, &state, &next_state})
        for (auto& x : *field) x = static_cast<float>(data.uniform(-1.0, 1.0));
      for (auto& r : rewards) r = static_cast<float>(data.uniform(-2.0, 2.0));
      std::vector<std::uint8_t> masks(M * A, 1), next_masks(M * A, 1);
      next_masks[t % (M * A)] = 0;
      const std::vector<int> actions{t % A, (t + 1) % A, (t + 2) % A};
      l->observe({observations, masks, state, actions, rewards, next_observations, next_masks, next_state, t % 5 == 2,
                  false});
    }
    l->update();  // new priorities: unequal weights from here on
    torch::NoGradGuard no_grad;
    auto parameters = l->online()->parameters();
    for (auto& parameter : parameters)
      parameter.add_(torch::sin(torch::arange(parameter.numel(), torch::kFloat).reshape(parameter.sizes())) * 0.5);
  }
  const ReplayStorage& storage = twin.buffer().storage();
  const auto field = [&](auto member, int width, bool per_agent) {
    const int rows = per_agent ? M : 1;
    torch::Tensor out = torch::zeros({rows, stored, width});
    for (int slot = 0; slot < stored; ++slot) {
      const std::span<const float> values = member(storage.at(slot));
      for (int r = 0; r < rows; ++r)
        for (int k = 0; k < width; ++k) out[r][slot][k] = values[r * width + k];
    }
    return out;
  };
  const Stats stats = learner.update();  // autograd on; the hand computation below needs none
  torch::NoGradGuard no_grad;
  const torch::Tensor obs = field([](const TransitionView& t) { return t.observations; }, D, true);
  const torch::Tensor next_obs = field([](const TransitionView& t) { return t.next_observations; }, D, true);
  // Only QMIX's replay keeps the state (VDN's sum never reads it).
  ASSERT_EQ(storage.state_dim(), mixer == MixerKind::Qmix ? S : 0);
  const int stored_state = storage.state_dim();
  const torch::Tensor states = field([](const TransitionView& t) { return t.state; }, stored_state, false)[0];
  const torch::Tensor next_states = field([](const TransitionView& t) { return t.next_state; }, stored_state, false)[0];
  const torch::Tensor q = twin.agent_q_values(obs);                          // [M, stored, A]
  const torch::Tensor online_next = twin.agent_q_values(next_obs);           // [M, stored, A]
  const torch::Tensor target_next = twin.agent_q_values(next_obs, true);     // [M, stored, A]
  const SampledIndices& sample = learner.last_sample();
  ASSERT_EQ(sample.groups, 1u);
  double loss = 0.0, lightest = 1.0;
  for (int b = 0; b < batch; ++b) {
    const std::size_t slot = sample.slots[b];
    const double weight = sample.weights[b];
    lightest = std::min(lightest, weight);
    const TransitionView transition = storage.at(slot);
    torch::Tensor taken = torch::zeros({1, M}), chosen = torch::zeros({1, M});
    double team = 0.0;
    for (int m = 0; m < M; ++m) {
      int best = -1;
      for (int a = 0; a < A; ++a)
        if (transition.next_masks[m * A + a] &&
            (best < 0 || online_next[m][slot][a].item<float>() > online_next[m][slot][best].item<float>()))
          best = a;
      chosen[0][m] = target_next[m][slot][best];
      taken[0][m] = q[m][slot][transition.actions[m]];
      team += transition.rewards[m];
    }
    if (team_reward == "mean") team /= M;
    const torch::Tensor state = states[static_cast<std::int64_t>(slot)].unsqueeze(0);
    const torch::Tensor next_state = next_states[static_cast<std::int64_t>(slot)].unsqueeze(0);
    const double next_total = twin.mix(chosen, next_state, /*target=*/true).item<double>();
    const double y = team + 0.9 * (transition.terminated ? 0.0 : next_total);
    const double td = y - twin.mix(taken, state).item<double>();
    loss += weight * td * td / batch;
  }
  EXPECT_LT(lightest, 0.999) << "the PER weights should differ after the first update";
  EXPECT_NEAR(stats.at("loss"), loss, 1e-4 * std::max(1.0, loss));
}

TEST(ValueDecomposition, OneUpdatesLossIsTheMixedTdErrorByHand) {
  for (const MixerKind mixer : {MixerKind::Vdn, MixerKind::Qmix})
    for (const char* team : {"sum", "mean"}) expect_update_loss_by_hand(mixer, team);
}

// A checkpoint restores everything: the loaded learner acts and updates as the saved one does.
TEST(ValueDecomposition, ACheckpointContinuesExactly) {
  for (const MixerKind mixer : {MixerKind::Vdn, MixerKind::Qmix}) {
    const EnvSpec spec = learner_test_spec(2, 3, 3, 4);
    const auto config = config_of(mixer, {"network.hidden=[8]", "replay.capacity=64", "replay.warmup=8", "batch_size=4",
                                          "replay.kind=\"prioritized\""});
    ValueDecompositionLearner<PrioritizedSampler> a(spec, config, learner_context(3));
    Rng data(4);
    const auto feed = [&](Learner& learner, Rng& stream, int count) {
      for (int t = 0; t < count; ++t) {
        std::vector<float> obs(6), next(6), rewards(2), state(4), next_state(4);
        for (auto* f : {&obs, &next, &rewards, &state, &next_state})
          for (auto& x : *f) x = static_cast<float>(stream.uniform(-1.0, 1.0));
        const std::vector<std::uint8_t> masks(6, 1);
        const std::vector<int> actions{t % 3, (t + 2) % 3};
        learner.observe({obs, masks, state, actions, rewards, next, masks, next_state, false, t % 7 == 6});
        for (int u = learner.updates_due(); u > 0; --u) learner.update();
      }
    };
    feed(a, data, 20);
    BinaryWriter saved;
    a.save(saved);
    ValueDecompositionLearner<PrioritizedSampler> b(spec, config, learner_context(99));
    BinaryReader reader(saved.bytes(), "checkpoint");
    b.load(reader);
    Rng more_a = data, more_b = data;
    feed(a, more_a, 6);
    feed(b, more_b, 6);
    const Stats sa = a.update(), sb = b.update();
    EXPECT_EQ(sa.at("loss"), sb.at("loss"));
    EXPECT_EQ(sa.at("grad_norm"), sb.at("grad_norm"));
    // (The optimiser's archive names parameters by address, so whole checkpoints are compared
    // through what they restore, not byte for byte.)
    EXPECT_EQ(nn::save_module_bytes(*a.online()), nn::save_module_bytes(*b.online()));
    if (mixer == MixerKind::Qmix) {
      EXPECT_EQ(nn::save_module_bytes(*a.mixer()), nn::save_module_bytes(*b.mixer()));
    }
    EXPECT_EQ(a.diagnostics(), b.diagnostics());
  }
}

// A non-finite Q-value in an update stops it before the optimiser step, naming the agent.
TEST(ValueDecomposition, ANonFiniteAgentValueStopsTheUpdateNamingTheAgent) {
  const EnvSpec spec = learner_test_spec(2, 2, 2, 0);
  ValueDecompositionLearner<UniformSampler> learner(
      spec, config_of(MixerKind::Qmix, {"network.hidden=[4]", "replay.warmup=2", "batch_size=2", "replay.kind=\"uniform\""}),
      learner_context(1));
  for (int t = 0; t < 4; ++t) {
    const std::vector<float> obs{0.1f, 0.2f, 0.3f, 0.4f}, rewards{1.0f, 0.0f};
    const std::vector<std::uint8_t> masks(4, 1);
    const std::vector<int> actions{0, 1};
    learner.observe({obs, masks, {}, actions, rewards, obs, masks, {}, false, false});
  }
  {
    torch::NoGradGuard no_grad;
    // Member 1's output bias: agent 1's every Q-value.
    learner.online()->parameters().back()[1].fill_(std::numeric_limits<float>::quiet_NaN());
  }
  const auto before = nn::save_module_bytes(*learner.mixer());
  try {
    learner.update();
    FAIL() << "expected a NumericalError";
  } catch (const NumericalError& error) {
    EXPECT_EQ(error.fault().quantity, "q_value");
    EXPECT_EQ(error.fault().agent, 1);
    EXPECT_EQ(error.fault().where, "update");
  }
  EXPECT_EQ(nn::save_module_bytes(*learner.mixer()), before) << "the optimiser stepped after the fault";
}

TEST(ValueDecomposition, EachAlgorithmDeclaresItsOwnParameters) {
  const auto& algorithms = registries().algorithms;
  ASSERT_TRUE(algorithms.contains("vdn"));
  ASSERT_TRUE(algorithms.contains("qmix"));
  const auto keys = [](const config::Schema& schema) {
    std::set<std::string> names;
    for (const auto& spec : schema) names.insert(spec.key);
    return names;
  };
  const auto vdn = keys(algorithms.get("vdn").params), qmix = keys(algorithms.get("qmix").params);
  EXPECT_TRUE(qmix.count("mixer.embed_dim") && qmix.count("mixer.hypernet_hidden"));
  EXPECT_FALSE(vdn.count("mixer.embed_dim"));
  EXPECT_TRUE(vdn.count("team_reward") && qmix.count("team_reward"));
  // The joint TD error gives one priority per transition: no per-agent priority mode to choose.
  EXPECT_FALSE(vdn.count("replay.priority"));
  config::Table table;
  config::apply_overrides(table, {"mixer.embed_dim=16"});
  EXPECT_THAT(marl::testing::error_of([&] { config::validate_section("algo", vdn_schema(), table); }),
              HasSubstr("mixer.embed_dim"));
  table.clear();
  config::apply_overrides(table, {"team_reward=\"total\""});
  EXPECT_THAT(marl::testing::error_of([&] { config::validate_section("algo", qmix_schema(), table); }),
              HasSubstr("\"sum\""));
  // VDN has the native backend; QMIX's mixer runs on libtorch only, so the key is not QMIX's.
  EXPECT_TRUE(vdn.count("network.backend"));
  EXPECT_FALSE(qmix.count("network.backend"));
  EXPECT_THAT(marl::testing::error_of([&] { config_of(MixerKind::Vdn, {"network.backend=\"native\"", "device=\"auto\""}); }),
              HasSubstr("device = \"cpu\""));
}

// The online network's parameters of either VDN learner.
std::vector<torch::Tensor> online_parameters(Learner& learner) {
  if (auto* l = dynamic_cast<ValueDecompositionLearner<UniformSampler>*>(&learner)) return l->online()->parameters();
  if (auto* l = dynamic_cast<ValueDecompositionLearner<PrioritizedSampler>*>(&learner)) return l->online()->parameters();
  throw Error("not a ValueDecompositionLearner");
}

// Feeds `count` transitions of random observations, states and rewards from stream `seed`: some
// next actions illegal (for agent 0 at times none), every fifth transition terminal.
void observe_random_transitions(Learner& learner, const EnvSpec& spec, int count, std::uint64_t seed) {
  const int M = spec.num_agents, D = spec.obs_dim, A = spec.num_actions, S = spec.state_dim;
  Rng data(seed);
  for (int t = 0; t < count; ++t) {
    std::vector<float> observations(M * D), next_observations(M * D), rewards(M), state(S), next_state(S);
    for (auto* field : {&observations, &next_observations, &rewards, &state, &next_state})
      for (auto& x : *field) x = static_cast<float>(data.uniform(-1.0, 1.0));
    std::vector<std::uint8_t> masks(M * A, 1), next_masks(M * A, 1);
    next_masks[t % (M * A)] = 0;
    if (t % 7 == 3) std::fill(next_masks.begin(), next_masks.begin() + A, 0);  // agent 0: none legal
    std::vector<int> actions(M);
    for (auto& a : actions) a = static_cast<int>(data.uniform_int(A));
    learner.observe({observations, masks, state, actions, rewards, next_observations, next_masks, next_state,
                     t % 5 == 4, false});
  }
}

// VDN's network.backend = "native" computes what the torch backend computes
// (tests/learner_checks/native_backend_agreement.h) for both target rules, samplers, losses and team
// rewards, parameter sharing, clipping and hard target updates.
TEST(Vdn, NativeBackendUpdatesAndActsAsTheTorchBackend) {
  const int M = 3, D = 5, A = 4, S = 6;
  const EnvSpec spec = learner_test_spec(M, D, A, S);
  const std::vector<std::vector<std::string>> variants = {
      {"target=\"double\"", "replay.kind=\"prioritized\""},
      {"target=\"dqn\"", "replay.kind=\"uniform\"", "team_reward=\"mean\""},
      {"target=\"double\"", "replay.kind=\"uniform\"", "loss=\"huber\"", "huber_delta=0.5"},
      {"target=\"dqn\"", "replay.kind=\"prioritized\"", "grad_clip_norm=0.05"},
      {"target=\"double\"", "replay.kind=\"prioritized\"", "network.share_parameters=true",
       "network.activation=\"tanh\"", "target_update=\"hard\"", "hard_update_every=2"},
  };
  for (const auto& variant : variants) {
    std::vector<std::string> sets{"network.hidden=[16,8]", "replay.capacity=64", "replay.warmup=8", "batch_size=8",
                                  "learning_rate=0.01"};
    sets.insert(sets.end(), variant.begin(), variant.end());
    SCOPED_TRACE(::testing::PrintToString(variant));
    const auto fill = [&](Learner& learner) { observe_random_transitions(learner, spec, 40, 12); };
    marl::testing::expect_native_backend_agrees(
        spec, sets,
        [&](const std::vector<std::string>& with, std::uint64_t seed) {
          return make_value_decomposition_learner(spec, config_of(MixerKind::Vdn, with), learner_context(seed));
        },
        online_parameters, fill, {"loss", "q_total_mean", "q_mean", "td_abs_mean", "grad_norm"});
  }
}

// Every target network follows its online network at its rate: the agents' Q-networks (VDN on
// both backends, QMIX) and QMIX's mixer; soft updates by tau = 0.3 after every update (the
// expected target worked from snapshots, target_updates.h), hard copies at every third update.
TEST(ValueDecomposition, EveryTargetNetworkFollowsItsOnlineNetworkAtItsRate) {
  using marl::testing::parameter_snapshot;
  const int M = 3, D = 4, A = 3, S = 5;
  const EnvSpec spec = learner_test_spec(M, D, A, S);
  const auto fill = [&](Learner& learner) { observe_random_transitions(learner, spec, 30, 21); };
  struct Variant {
    MixerKind mixer;
    const char* backend;
  };
  for (const Variant variant : {Variant{MixerKind::Vdn, "torch"}, Variant{MixerKind::Vdn, "native"},
                                Variant{MixerKind::Qmix, "torch"}}) {
    const bool qmix = variant.mixer == MixerKind::Qmix;
    SCOPED_TRACE(std::string(qmix ? "qmix" : "vdn") + " on " + variant.backend);
    const std::vector<std::string> common{"network.hidden=[8]", "replay.capacity=64", "replay.warmup=8",
                                          "batch_size=8", "learning_rate=0.01", "replay.kind=\"uniform\""};
    std::vector<std::string> common_sets = common;
    if (!qmix) common_sets.push_back(std::string("network.backend=\"") + variant.backend + "\"");  // QMIX: torch only
    {
      std::vector<std::string> sets = common_sets;
      sets.insert(sets.end(), {"target_update=\"soft\"", "tau=0.3"});
      ValueDecompositionLearner<UniformSampler> learner(spec, config_of(variant.mixer, sets), learner_context(3));
      fill(learner);
      learner.update();  // from here on the online and target networks differ
      for (int update = 0; update < 3; ++update) {
        const auto online_before = parameter_snapshot(*learner.online()), target_before = parameter_snapshot(*learner.target());
        std::vector<torch::Tensor> mixer_before, target_mixer_before;
        if (qmix) {
          mixer_before = parameter_snapshot(*learner.mixer());
          target_mixer_before = parameter_snapshot(*learner.target_mixer());
        }
        learner.update();
        const std::string when = ", update " + std::to_string(update);
        marl::testing::expect_soft_update("agent Q-networks" + when, online_before, target_before,
                                          parameter_snapshot(*learner.online()), parameter_snapshot(*learner.target()),
                                          0.3);
        if (qmix)
          marl::testing::expect_soft_update("mixer" + when, mixer_before, target_mixer_before,
                                            parameter_snapshot(*learner.mixer()),
                                            parameter_snapshot(*learner.target_mixer()), 0.3);
      }
    }
    {
      std::vector<std::string> sets = common_sets;
      sets.insert(sets.end(), {"target_update=\"hard\"", "hard_update_every=3"});
      ValueDecompositionLearner<UniformSampler> learner(spec, config_of(variant.mixer, sets), learner_context(3));
      fill(learner);
      // The online and target networks of each pair, as snapshots.
      const auto pairs = [&] {
        std::vector<std::pair<std::vector<torch::Tensor>, std::vector<torch::Tensor>>> out{
            {parameter_snapshot(*learner.online()), parameter_snapshot(*learner.target())}};
        if (qmix) out.emplace_back(parameter_snapshot(*learner.mixer()), parameter_snapshot(*learner.target_mixer()));
        return out;
      };
      auto copied = pairs();
      for (const auto& [online, target] : copied) marl::testing::expect_identical("at the start", online, target);
      for (int update = 1; update <= 7; ++update) {
        learner.update();
        SCOPED_TRACE("update " + std::to_string(update));
        const auto now = pairs();
        for (std::size_t network = 0; network < now.size(); ++network) {
          const std::string name = network == 0 ? "agent Q-networks" : "mixer";
          if (update % 3 == 0) {
            marl::testing::expect_identical(name + ", a copy update", now[network].first, now[network].second);
          } else {
            marl::testing::expect_unchanged(name + ", the target between copies", copied[network].second,
                                            now[network].second);
            EXPECT_GT(marl::testing::largest_difference(copied[network].second, now[network].first), 0.0) << name;
          }
        }
        if (update % 3 == 0) copied = now;
      }
    }
  }
}

}  // namespace
}  // namespace marl::algorithms
