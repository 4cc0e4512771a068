// `marl export` (framework/core/policy_export.h): every network learner acts greedily exactly as
// the masked argmax of its exported network, and the safetensors file holds those weights.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <set>

#include "framework/cli/commands.h"
#include "framework/config/loader.h"
#include "framework/core/io.h"
#include "framework/core/policy_export.h"
#include "framework/core/registry.h"
#include "framework/core/rng.h"
#include "framework/train/episode.h"
#include "framework/train/experiment.h"
#include "tests/framework/test_helpers.h"

namespace marl {
namespace {

std::unique_ptr<Learner> small_learner(const AlgorithmInfo& algorithm, const EnvSpec& spec, bool shared, bool entity) {
  config::Table overrides;
  std::vector<std::string> sets = testing::small_learner_overrides(algorithm.params);
  if (shared) sets.push_back("network.share_parameters=true");
  if (entity) sets.push_back("network.kind=\"entity\"");
  config::apply_overrides(overrides, sets);
  const config::Params params = config::validate_section("algo", algorithm.params, overrides);
  return make_learner(algorithm, spec, params, testing::learner_context(5));
}

bool declares(const AlgorithmInfo& algorithm, const std::string& key) {
  for (const auto& spec : algorithm.params)
    if (spec.key == key) return true;
  return false;
}

TEST(PolicyExport, EveryNetworkLearnerActsAsTheMaskedArgmaxOfItsExportedNetwork) {
  std::set<std::string> exported, exported_entity;
  for (const std::string scenario_name : {"uavbs", "spread"}) {
    const ScenarioInfo& scenario = registries().scenarios.get(scenario_name);
    // uavbs with its users' positions, so that the entity network also meets padding slots.
    config::Table scenario_table;
    if (scenario_name == "uavbs")
      config::apply_overrides(scenario_table, {"observation.user_position=true", "users.count=5", "users.max_count=8"});
    const config::Params scenario_params = validate_scenario_table(scenario, scenario_table);
    for (const auto& [name, algorithm] : registries().algorithms.entries()) {
      for (const auto& [shared, entity] : {std::pair{false, false}, {true, false}, {false, true}, {true, true}}) {
        if (shared && !declares(algorithm, "network.share_parameters")) continue;
        if (entity && (scenario_name != "uavbs" || !declares(algorithm, "network.kind"))) continue;
        SCOPED_TRACE(scenario_name + " / " + name + (shared ? " (shared)" : "") + (entity ? " (entity)" : ""));
        auto env = scenario.make(scenario_params, 1);
        std::unique_ptr<Learner> learner;
        try {
          learner = small_learner(algorithm, env->spec(), shared, entity);
        } catch (const Error&) {
          continue;  // cbba and the planner refuse scenarios they cannot plan on (Conformance says which)
        }
        if (learner->inference_cost().parameters == 0) {  // the baselines act without a network
          EXPECT_FALSE(learner->export_acting_network().has_value());
          continue;
        }
        Rng rng(2);
        run_episode(*env, *learner, ActMode::Explore, rng, 3, /*learning=*/true);  // weights off their initial values
        learner->end_episode();
        const auto network = learner->export_acting_network();
        ASSERT_TRUE(network.has_value()) << "a learner that acts with a network must export it";
        (entity ? exported_entity : exported).insert(name);
        EXPECT_EQ(network->kind(), entity ? "entity" : "mlp");
        const EnvSpec& spec = env->spec();
        network->check(spec.num_agents, spec.obs_dim, spec.num_actions);
        EXPECT_EQ(network->agent_id_input, shared);
        StepView view = env->reset(11);
        std::vector<int> actions(static_cast<std::size_t>(spec.num_agents));
        for (int t = 0; t < 20 && !view.terminated && !view.truncated; ++t) {
          learner->act(view, ActMode::Greedy, rng, actions);
          const std::vector<float> outputs = exported_forward(*network, view.observations, spec.num_agents);
          EXPECT_EQ(masked_argmax_rows(outputs, view.action_masks, spec.num_agents, spec.num_actions), actions) << "step " << t;
          view = env->step(actions);
        }
      }
    }
  }
  EXPECT_EQ(exported, (std::set<std::string>{"dqn", "iac", "ippo", "maddpg", "mappo", "qmix", "vdn"}));
  EXPECT_EQ(exported_entity, exported) << "every network learner takes network.kind = \"entity\"";
}

TEST(PolicyExport, TheSafetensorsFileHoldsTheWeightsTheProbeAndTheMetadata) {
  ExportedNetwork network;
  network.role = "q_network";
  network.members = 2;
  ExportedLayers& layers = network.parts["layers"];
  layers.widths = {3, 4, 2};
  network.activation = "tanh";
  for (std::size_t l = 0; l < 2; ++l) {
    const auto in = static_cast<std::size_t>(layers.widths[l]), out = static_cast<std::size_t>(layers.widths[l + 1]);
    std::vector<float> weight(2 * in * out), bias(2 * out);
    for (std::size_t i = 0; i < weight.size(); ++i) weight[i] = 0.1f * static_cast<float>(i) - 1.0f;
    for (std::size_t i = 0; i < bias.size(); ++i) bias[i] = 0.01f * static_cast<float>(i);
    layers.weights.push_back(weight);
    layers.biases.push_back(bias);
  }
  const std::vector<float> observation = {0.5f, -1.0f, 2.0f, 1.0f, 0.0f, -0.5f};
  const std::vector<float> outputs = exported_forward(network, observation, 2);
  // Agent 1, by hand: member 1's layers on its observation.
  double hidden[4];
  for (int j = 0; j < 4; ++j) {
    double sum = layers.biases[0][4 + j];
    for (int i = 0; i < 3; ++i) sum += observation[3 + i] * layers.weights[0][12 + i * 4 + j];
    hidden[j] = std::tanh(sum);
  }
  for (int j = 0; j < 2; ++j) {
    double sum = layers.biases[1][2 + j];
    for (int i = 0; i < 4; ++i) sum += hidden[i] * layers.weights[1][8 + i * 2 + j];
    EXPECT_NEAR(outputs[2 + j], sum, 1e-6);
  }
  PolicyProbe probe;
  probe.steps = 1;
  probe.observations = observation;
  probe.masks = {1, 1, 0, 1};
  probe.actions = masked_argmax_rows(outputs, probe.masks, 2, 2);
  EXPECT_EQ(probe.actions[1], 1) << "agent 1's action 0 is masked";
  probe.outputs = outputs;
  testing::TempDir dir;
  const auto path = dir.path() / "policy.safetensors";
  write_policy_safetensors(path, network, 2, 3, probe, {{"algorithm", "dqn"}});

  const std::string file = read_text_file(path);
  std::uint64_t header_size = 0;
  for (int byte = 0; byte < 8; ++byte) header_size |= static_cast<std::uint64_t>(static_cast<unsigned char>(file[byte])) << (8 * byte);
  EXPECT_EQ((8 + header_size) % 8, 0u) << "the tensors start aligned";
  const auto header = nlohmann::json::parse(file.substr(8, header_size));
  EXPECT_EQ(header["__metadata__"]["format"], "marl-policy");
  EXPECT_EQ(header["__metadata__"]["algorithm"], "dqn");
  EXPECT_EQ(header["__metadata__"]["widths"], "[3,4,2]");
  EXPECT_EQ(header["__metadata__"]["activation"], "tanh");
  EXPECT_EQ(header["layers.0.weight"]["shape"], nlohmann::json::array({2, 3, 4}));
  EXPECT_EQ(header["probe.masks"]["dtype"], "U8");
  const auto read_floats = [&](const std::string& name) {
    const auto offsets = header[name]["data_offsets"];
    std::vector<float> values((offsets[1].get<std::size_t>() - offsets[0].get<std::size_t>()) / 4);
    std::memcpy(values.data(), file.data() + 8 + header_size + offsets[0].get<std::size_t>(), values.size() * 4);
    return values;
  };
  EXPECT_EQ(read_floats("layers.1.weight"), layers.weights[1]);
  EXPECT_EQ(read_floats("layers.0.bias"), layers.biases[0]);
  EXPECT_EQ(read_floats("probe.outputs"), outputs);
  EXPECT_EQ(8 + header_size + header["probe.outputs"]["data_offsets"][1].get<std::size_t>(), file.size());

  EXPECT_EQ(header["__metadata__"]["format_version"], "1") << "an MLP's file is as format 1 wrote it";
  layers.widths = {3, 4, 5};
  EXPECT_THROW(network.check(2, 3, 2), Error);
  layers.widths = {3, 4, 2};
  network.activation = "sigmoid";
  EXPECT_THROW(network.check(2, 3, 2), Error);
}

// `marl export`'s probe accepts the learner's action when its exported output is at most
// 1e-4 * (1 + |top|) below the exported argmax's (float learner against double reference), and
// refuses it just beyond: at the tolerance and 10% either side of it, for tops of either sign and of
// several sizes (the relative part).
TEST(PolicyExport, TheProbeAcceptsANearTieAndRefusesAnActionJustBeyondTheTolerance) {
  for (const float top : {0.0f, 2.0f, -2.0f, 1000.0f, -1000.0f}) {
    SCOPED_TRACE(top);
    const float tolerance = 1e-4f * (1.0f + std::abs(top));
    EXPECT_TRUE(cli::exported_action_agrees(top, top));
    EXPECT_TRUE(cli::exported_action_agrees(top + 1.0f, top)) << "above the top is no disagreement";
    EXPECT_TRUE(cli::exported_action_agrees(top - 0.9f * tolerance, top));
    EXPECT_TRUE(cli::exported_action_agrees(top - tolerance, top)) << "exactly the tolerance below still agrees";
    EXPECT_FALSE(cli::exported_action_agrees(top - 1.1f * tolerance, top));
  }
}

// The exported argmax takes the first of equal outputs and a later one as soon as it is one
// float step higher; a masked action never wins, however high.
TEST(PolicyExport, TheMaskedArgmaxBreaksExactTiesOnlyTowardsTheFirstAction) {
  const float value = 0.75f;
  const float one_step_higher = std::nextafter(value, 1.0f);
  EXPECT_EQ(masked_argmax_rows(std::vector<float>{value, value, value}, std::vector<std::uint8_t>{1, 1, 1}, 1, 3),
            std::vector<int>{0});
  EXPECT_EQ(masked_argmax_rows(std::vector<float>{value, one_step_higher, value}, std::vector<std::uint8_t>{1, 1, 1}, 1, 3),
            std::vector<int>{1});
  // Agent 0: its higher action is masked; agent 1: the tie is between its legal actions 1 and 2.
  EXPECT_EQ(masked_argmax_rows(std::vector<float>{value, 5.0f, value, -1.0f, value, value},
                               std::vector<std::uint8_t>{1, 0, 1, 0, 1, 1}, 2, 3),
            (std::vector<int>{0, 1}));
}

}  // namespace
}  // namespace marl
