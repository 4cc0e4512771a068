// Tests of the entity network (framework/nn/entity_network.h) and of the entity declaration it
// reads (framework/core/env.h): its outputs against a computation written out here from its
// parameters, permutation equivariance, padding, weights that do not depend on the number of
// slots, and the declaration's checks.

#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <numeric>
#include <string>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/nn/agent_network.h"
#include "framework/nn/entity_network.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {
namespace {

// A scenario-shaped spec: 2 own features, then `slots` entity slots of 3 interleaved features
// (presence first), then one own feature; actions: 2 fixed, one per slot, 1 fixed.
EnvSpec entity_spec(int slots, int agents = 2, bool presence_bit = true) {
  EnvSpec spec;
  spec.name = "entities";
  spec.num_agents = agents;
  spec.obs_dim = 2 + 3 * slots + 1;
  spec.num_actions = 2 + slots + 1;
  EntitySet set;
  set.name = "things";
  set.max_count = slots;
  set.features = {{"present", 2, 3}, {"a", 3, 3}, {"b", 4, 3}};
  set.presence_feature = presence_bit ? 0 : -1;
  set.first_action = 2;
  spec.entities = set;
  return spec;
}

EntityNetworkSettings entity_settings(EntityPooling pooling = EntityPooling::kMeanMax, int attention_layers = 0) {
  EntityNetworkSettings settings;
  settings.kind = NetworkKind::kEntity;
  settings.embed_dim = 8;
  settings.pooling = pooling;
  settings.attention_layers = attention_layers;
  return settings;
}

EntityNetwork make_network(const EnvSpec& spec, EntityNetworkSettings settings, bool shared = false, std::uint64_t seed = 3) {
  return EntityNetwork(EntityNetworkOptions::for_spec(spec, shared, {6, 5}, Activation::kTanh, settings, seed));
}

// Observations [agents, batch, obs_dim] with every slot present and random features.
torch::Tensor random_observations(const EnvSpec& spec, int batch, std::uint64_t seed) {
  torch::manual_seed(seed);
  torch::Tensor obs = torch::randn({spec.num_agents, batch, spec.obs_dim});
  for (int slot = 0; slot < spec.entities->max_count; ++slot) obs.select(-1, spec.entities->observation_index(slot, 0)).fill_(1.0);
  return obs;
}

// The same observations with the slots reordered: slot i of the result is slot order[i].
torch::Tensor permute_slots(const EnvSpec& spec, const torch::Tensor& obs, const std::vector<int>& order) {
  torch::Tensor out = obs.clone();
  const EntitySet& set = *spec.entities;
  for (int slot = 0; slot < set.max_count; ++slot)
    for (int f = 0; f < set.feature_count(); ++f)
      out.select(-1, set.observation_index(slot, f)).copy_(obs.select(-1, set.observation_index(order[slot], f)));
  return out;
}

std::vector<int> entity_actions(const EnvSpec& spec) {
  std::vector<int> actions(spec.entities->max_count);
  std::iota(actions.begin(), actions.end(), spec.entities->first_action);
  return actions;
}

std::vector<int> fixed_actions(const EnvSpec& spec) {
  std::vector<int> actions;
  const auto entity = entity_actions(spec);
  for (int a = 0; a < spec.num_actions; ++a)
    if (std::find(entity.begin(), entity.end(), a) == entity.end()) actions.push_back(a);
  return actions;
}

torch::Tensor columns(const torch::Tensor& values, const std::vector<int>& index) {
  return values.index_select(-1, torch::tensor(std::vector<std::int64_t>(index.begin(), index.end()), torch::kLong));
}

struct Variant {
  EntityPooling pooling;
  int attention_layers;
  bool shared;
};

// Every pooling, with and without attention, per-agent and shared members.
constexpr Variant kVariants[] = {{EntityPooling::kMeanMax, 0, false}, {EntityPooling::kMean, 0, true},
                                 {EntityPooling::kMax, 0, false},     {EntityPooling::kMeanMax, 1, false},
                                 {EntityPooling::kMeanMax, 2, true}};

std::string variant_name(const Variant& v) {
  return std::string(entity_pooling_name(v.pooling)) + ", attention " + std::to_string(v.attention_layers) +
         (v.shared ? ", shared" : "");
}

TEST(EntityNetwork, PermutingEntitiesPermutesTheirValuesAndKeepsTheFixedOnes) {
  for (const Variant& variant : kVariants) {
    SCOPED_TRACE(variant_name(variant));
    const EnvSpec spec = entity_spec(5);
    EntityNetwork net = make_network(spec, entity_settings(variant.pooling, variant.attention_layers), variant.shared);
    const torch::Tensor obs = random_observations(spec, 4, 11);
    const std::vector<int> order{3, 0, 4, 1, 2};
    torch::NoGradGuard no_grad;
    const torch::Tensor q = net->forward(obs);
    const torch::Tensor q_permuted = net->forward(permute_slots(spec, obs, order));
    ASSERT_EQ(q.sizes(), (std::vector<std::int64_t>{2, 4, spec.num_actions}));
    EXPECT_TRUE(torch::allclose(columns(q_permuted, fixed_actions(spec)), columns(q, fixed_actions(spec)), 1e-5, 1e-6));
    std::vector<int> permuted_actions;
    for (int slot : order) permuted_actions.push_back(spec.entities->first_action + slot);
    EXPECT_TRUE(torch::allclose(columns(q_permuted, entity_actions(spec)), columns(q, permuted_actions), 1e-5, 1e-6));
    // And the entities matter: another entity's features change the values.
    torch::Tensor other = obs.clone();
    other.select(-1, spec.entities->observation_index(2, 1)).add_(1.5);
    EXPECT_FALSE(torch::allclose(net->forward(other), q, 1e-4, 1e-5));
  }
}

TEST(EntityNetwork, AnEmptySlotChangesNothingButItsOwnValue) {
  for (const Variant& variant : kVariants) {
    SCOPED_TRACE(variant_name(variant));
    const EnvSpec spec = entity_spec(5);
    EntityNetwork net = make_network(spec, entity_settings(variant.pooling, variant.attention_layers), variant.shared);
    torch::Tensor obs = random_observations(spec, 3, 12);
    obs.select(-1, spec.entities->observation_index(4, 0)).fill_(0.0);  // slot 4 empty
    torch::Tensor changed = obs.clone();
    changed.select(-1, spec.entities->observation_index(4, 1)).fill_(7.0);  // whatever an empty slot holds
    changed.select(-1, spec.entities->observation_index(4, 2)).fill_(-3.0);
    torch::NoGradGuard no_grad;
    const torch::Tensor q = net->forward(obs), q_changed = net->forward(changed);
    std::vector<int> others(spec.num_actions);
    std::iota(others.begin(), others.end(), 0);
    others.erase(others.begin() + spec.entities->first_action + 4);
    EXPECT_TRUE(torch::allclose(columns(q_changed, others), columns(q, others), 1e-6, 1e-7));
  }
}


TEST(EntityNetwork, WeightsDoNotDependOnTheNumberOfSlotsAndLoadIntoMoreSlots) {
  const EntityNetworkSettings settings = entity_settings(EntityPooling::kMeanMax, 1);
  EntityNetwork three = make_network(entity_spec(3), settings);
  EntityNetwork forty = make_network(entity_spec(40), settings, false, /*seed=*/99);
  EXPECT_EQ(parameter_count(*three), parameter_count(*forty));
  load_module_bytes(*forty, save_module_bytes(*three));
  // The three-slot observation, padded to forty slots with empty ones, gives the same values.
  const EnvSpec small = entity_spec(3), large = entity_spec(40);
  const torch::Tensor obs = random_observations(small, 2, 13);
  torch::Tensor padded = torch::zeros({2, 2, large.obs_dim});
  padded.narrow(-1, 0, 2).copy_(obs.narrow(-1, 0, 2));
  padded.narrow(-1, 2, 9).copy_(obs.narrow(-1, 2, 9));
  padded.select(-1, large.obs_dim - 1).copy_(obs.select(-1, small.obs_dim - 1));
  torch::NoGradGuard no_grad;
  const torch::Tensor q_small = three->forward(obs), q_large = forty->forward(padded);
  EXPECT_TRUE(torch::allclose(q_large.narrow(-1, 0, 2 + 3), q_small.narrow(-1, 0, 2 + 3), 1e-5, 1e-6));
  EXPECT_TRUE(torch::allclose(q_large.narrow(-1, large.num_actions - 1, 1), q_small.narrow(-1, small.num_actions - 1, 1),
                              1e-5, 1e-6));
}

TEST(EntityNetwork, OutputsEqualTheFormulaComputedFromItsParameters) {
  // One agent, mean-max pooling, no attention: eq. by eq. from the named parameters.
  const EnvSpec spec = entity_spec(3, /*agents=*/1);
  EntityNetwork net = make_network(spec, entity_settings());
  const torch::Tensor obs = random_observations(spec, 2, 14);
  obs.select(-1, spec.entities->observation_index(1, 0)).fill_(0.0);  // slot 1 empty
  std::map<std::string, torch::Tensor> p;
  for (const auto& item : net->named_parameters()) p[item.key()] = item.value().detach()[0];  // member 0
  const auto linear = [&](const std::string& name, int layer, const torch::Tensor& x) {
    return torch::matmul(x, p[name + ".weight" + std::to_string(layer)]) + p[name + ".bias" + std::to_string(layer)][0];
  };
  const auto mlp = [&](const std::string& name, torch::Tensor x) {  // hidden {6, 5}, tanh
    x = torch::tanh(linear(name, 0, x));
    x = torch::tanh(linear(name, 1, x));
    return linear(name, 2, x);
  };
  torch::NoGradGuard no_grad;
  const torch::Tensor q = net->forward(obs)[0];  // [batch, actions]
  for (int row = 0; row < 2; ++row) {
    const torch::Tensor x = obs[0][row];
    const torch::Tensor own = torch::tanh(linear("own_encoder", 0, torch::stack({x[0], x[1], x[spec.obs_dim - 1]})));
    std::vector<torch::Tensor> h;
    for (int slot = 0; slot < 3; ++slot) {
      const int base = 2 + 3 * slot;
      h.push_back(torch::tanh(linear("entity_encoder", 0, x.narrow(0, base, 3))));
    }
    const torch::Tensor mean = (h[0] + h[2]) / 2, largest = torch::maximum(h[0], h[2]);  // slot 1 is empty
    const torch::Tensor context = torch::cat({own, mean, largest});
    const torch::Tensor fixed = mlp("fixed_head", context);
    EXPECT_TRUE(torch::allclose(q[row].narrow(0, 0, 2), fixed.narrow(0, 0, 2), 1e-5, 1e-6));
    EXPECT_TRUE(torch::allclose(q[row][spec.num_actions - 1], fixed[2], 1e-5, 1e-6));
    for (int slot = 0; slot < 3; ++slot) {
      // The value head: one layer over [context, h_i] (hidden 6), then 6 -> 5 -> 1.
      torch::Tensor value = torch::tanh(linear("value_input", 0, torch::cat({context, h[slot]})));
      value = linear("value_rest", 1, torch::tanh(linear("value_rest", 0, value)));
      EXPECT_NEAR(q[row][2 + slot].item<double>(), value[0].item<double>(), 1e-5) << "slot " << slot;
    }
  }
}

TEST(EntityNetwork, ItsExportedWeightsGiveItsOutputs) {
  // `marl export`'s plain weights and exported_forward (framework/core/policy_export.h), the
  // reference marlcpp.load_policy is checked against, on rows with empty slots and a row with
  // none present, for every variant.
  for (const Variant& variant : kVariants) {
    for (const bool presence_bit : {true, false}) {
      SCOPED_TRACE(variant_name(variant) + (presence_bit ? "" : ", no presence bit"));
      const EnvSpec spec = entity_spec(4, 2, presence_bit);
      EntityNetwork net = make_network(spec, entity_settings(variant.pooling, variant.attention_layers), variant.shared);
      const ExportedNetwork exported = net->export_weights("q_network");
      exported.check(spec.num_agents, spec.obs_dim, spec.num_actions);
      EXPECT_EQ(exported.kind(), "entity");
      EXPECT_EQ(exported.agent_id_input, variant.shared);
      EXPECT_EQ(exported.output_width(), spec.num_actions);
      torch::Tensor obs = random_observations(spec, 3, 21);
      const auto empty = [&](int row, int slot) {
        for (int f = 0; f < 3; ++f) obs[0][row].select(-1, spec.entities->observation_index(slot, f)).fill_(0.0);
        for (int f = 0; f < 3; ++f) obs[1][row].select(-1, spec.entities->observation_index(slot, f)).fill_(0.0);
      };
      empty(1, 2);
      for (int slot = 0; slot < 4; ++slot) empty(2, slot);
      torch::NoGradGuard no_grad;
      const torch::Tensor q = net->forward(obs);
      for (int row = 0; row < 3; ++row) {
        const torch::Tensor joint = obs.select(1, row).contiguous();  // [agents, obs_dim]
        const std::vector<float> values(joint.data_ptr<float>(), joint.data_ptr<float>() + joint.numel());
        const std::vector<float> outputs = exported_forward(exported, values, spec.num_agents);
        const torch::Tensor expected = q.select(1, row).contiguous();
        for (std::size_t j = 0; j < outputs.size(); ++j)
          EXPECT_NEAR(outputs[j], expected.data_ptr<float>()[j], 1e-5 * (1.0 + std::abs(outputs[j]))) << "row " << row << ", entry " << j;
      }
    }
  }
}

TEST(EntityNetwork, AnExportThatDoesNotFitIsRefusedByName) {
  const EnvSpec spec = entity_spec(3);
  EntityNetwork net = make_network(spec, entity_settings(EntityPooling::kMeanMax, 1));
  const ExportedNetwork good = net->export_weights("actor");
  const auto refusal = [&](ExportedNetwork bad) {
    try {
      bad.check(spec.num_agents, spec.obs_dim, spec.num_actions);
    } catch (const Error& error) {
      return std::string(error.what());
    }
    return std::string("accepted");
  };
  ExportedNetwork missing = good;
  missing.parts.erase("attention0_out");
  EXPECT_NE(refusal(missing).find("attention0_out is missing"), std::string::npos) << refusal(missing);
  ExportedNetwork outside = good;
  outside.entity->entity_indices.back() = spec.obs_dim;
  EXPECT_NE(refusal(outside).find("outside the observation"), std::string::npos) << refusal(outside);
  ExportedNetwork pooled = good;
  pooled.entity->pooling = "mean";  // the heads were built for mean and max side by side
  EXPECT_NE(refusal(pooled).find("fixed_head maps"), std::string::npos) << refusal(pooled);
  ExportedNetwork truncated = good;
  truncated.parts["entity_encoder"].weights[0].pop_back();
  EXPECT_NE(refusal(truncated).find("entity_encoder: layer 0 has the wrong size"), std::string::npos) << refusal(truncated);
  EXPECT_EQ(refusal(good), "accepted");
}

TEST(EntityNetwork, WithoutAPresenceBitAnAllZeroSlotIsEmpty) {
  const EnvSpec spec = entity_spec(4, 1, /*presence_bit=*/false);
  EntityNetwork net = make_network(spec, entity_settings(EntityPooling::kMean));
  torch::Tensor obs = random_observations(spec, 2, 15);
  for (int f = 0; f < 3; ++f) obs.select(-1, spec.entities->observation_index(3, f)).fill_(0.0);
  const torch::Tensor present = net->presence(obs);
  EXPECT_TRUE(present.narrow(-1, 0, 3).all().item<bool>());
  EXPECT_FALSE(present.select(-1, 3).any().item<bool>());
}

TEST(EntityNetwork, NoEntityPresentGivesFiniteValuesAndGradients) {
  const EnvSpec spec = entity_spec(3);
  EntityNetwork net = make_network(spec, entity_settings(EntityPooling::kMeanMax, 2));
  torch::Tensor obs = random_observations(spec, 2, 16);
  for (int slot = 0; slot < 3; ++slot) obs.select(-1, spec.entities->observation_index(slot, 0)).fill_(0.0);
  const torch::Tensor q = net->forward(obs);
  q.sum().backward();
  EXPECT_TRUE(torch::isfinite(q).all().item<bool>());
  for (const auto& parameter : net->parameters())
    if (parameter.grad().defined()) EXPECT_TRUE(torch::isfinite(parameter.grad()).all().item<bool>());
}

TEST(EntityNetwork, AgentNetworkChoosesTheKindAndTargetsStartEqual) {
  const EnvSpec spec = entity_spec(4);
  AgentNetworkOptions options;
  options.mlp.members = 2;
  options.mlp.shape = MlpShape{spec.obs_dim, {6}, spec.num_actions};
  options.mlp.seed = 5;
  AgentNetwork mlp(spec, options);
  EXPECT_EQ(mlp.kind(), NetworkKind::kMlp);
  EXPECT_NE(mlp.mlp(), nullptr);
  options.entity = entity_settings();
  AgentNetwork online, target;
  make_online_and_target(spec, options, torch::kCPU, online, target);
  EXPECT_EQ(online.kind(), NetworkKind::kEntity);
  EXPECT_EQ(online.mlp(), nullptr);
  EXPECT_THROW(online.require_mlp("the native backend"), Error);
  const torch::Tensor obs = random_observations(spec, 3, 17);
  EXPECT_TRUE(torch::equal(online.forward(obs), target.forward(obs)));
  for (const auto& parameter : target->parameters()) EXPECT_FALSE(parameter.requires_grad());
  EXPECT_GT(online.inference_flops(), 0);
  EXPECT_NE(online.shape_text().find("entity(E=8"), std::string::npos);
}

TEST(EntityNetwork, IsRefusedForAScenarioWithoutEntities) {
  EnvSpec spec = entity_spec(3);
  spec.entities.reset();
  try {
    make_network(spec, entity_settings());
    FAIL() << "accepted a spec without entities";
  } catch (const Error& error) {
    EXPECT_NE(std::string(error.what()).find("declares no entities"), std::string::npos) << error.what();
  }
}

TEST(EntityDeclaration, ProblemsNameTheFeatureAndSlot) {
  EXPECT_TRUE(entity_set_problems(entity_spec(3)).empty());
  EnvSpec overlapping = entity_spec(3);
  overlapping.entities->features[2].offset = 3;  // "b" on top of "a"
  auto problems = entity_set_problems(overlapping);
  ASSERT_EQ(problems.size(), 1u);
  EXPECT_NE(problems[0].find("both entry"), std::string::npos) << problems[0];
  EnvSpec outside = entity_spec(3);
  outside.entities->features[1].stride = 4;
  problems = entity_set_problems(outside);
  ASSERT_FALSE(problems.empty());
  EXPECT_NE(problems[0].find("feature 'a' of slot"), std::string::npos) << problems[0];
  EnvSpec actions = entity_spec(3);
  actions.entities->first_action = 4;  // 4 + 3 slots > 6 actions
  problems = entity_set_problems(actions);
  ASSERT_FALSE(problems.empty());
  EXPECT_NE(problems[0].find("there are 6 actions"), std::string::npos) << problems[0];
  EnvSpec presence = entity_spec(3);
  presence.entities->presence_feature = 3;
  EXPECT_FALSE(entity_set_problems(presence).empty());
}

TEST(EntityDeclaration, OwnFeaturesAreTheEntriesNoEntityClaims) {
  EXPECT_EQ(own_feature_indices(entity_spec(2)), (std::vector<int>{0, 1, 8}));
  EnvSpec plain = entity_spec(2);
  plain.entities.reset();
  EXPECT_EQ(own_feature_indices(plain).size(), 9u);
}

}  // namespace
}  // namespace marl::nn
