#include "framework/nn/entity_network.h"

#include "framework/nn/agent_network.h"

#include <fmt/format.h>

#include <cmath>
#include <limits>
#include <sstream>

#include "framework/core/error.h"
#include "framework/core/rng.h"

namespace marl::nn {

EntityNetworkOptions EntityNetworkOptions::for_spec(const EnvSpec& spec, bool shared, std::vector<int> hidden,
                                                    Activation activation, EntityNetworkSettings settings,
                                                    std::uint64_t seed) {
  check_entity_network_fits(spec);
  EntityNetworkOptions options;
  options.agents = spec.num_agents;
  options.shared = shared;
  options.obs_dim = spec.obs_dim;
  options.num_actions = spec.num_actions;
  options.entities = *spec.entities;
  options.hidden = std::move(hidden);
  options.activation = activation;
  options.settings = settings;
  options.seed = seed;
  return options;
}

namespace {

BatchedMlpOptions layer_options(int members, int input, const std::vector<int>& hidden, int output, Activation activation,
                                std::uint64_t seed) {
  BatchedMlpOptions options;
  options.members = members;
  options.shape.input_dim = input;
  options.shape.hidden = hidden;
  options.shape.output_dim = output;
  options.activation = activation;
  options.seed = seed;
  return options;
}

}  // namespace

EntityNetworkImpl::EntityNetworkImpl(EntityNetworkOptions options) : options_(std::move(options)) {
  EnvSpec spec;
  spec.name = "entity network";
  spec.obs_dim = options_.obs_dim;
  spec.num_actions = options_.num_actions;
  spec.entities = options_.entities;
  const auto problems = entity_set_problems(spec);
  if (!problems.empty()) throw Error(problems.front());
  if (options_.agents < 1) throw Error("EntityNetwork: needs at least one agent");
  if (options_.settings.embed_dim < 1) throw Error("EntityNetwork: embed_dim must be >= 1");
  if (options_.fixed_actions() < 0) throw Error("EntityNetwork: fewer actions than entity slots");
  own_indices_ = own_feature_indices(spec);
  reset();
}

void EntityNetworkImpl::reset() {
  const EntityNetworkOptions& o = options_;
  const int members = o.members(), E = o.settings.embed_dim, F = o.entities.feature_count();
  const std::vector<int> none;
  std::vector<std::int64_t> own(own_indices_.begin(), own_indices_.end());
  own_index_ = torch::tensor(own, torch::kLong);
  std::vector<std::int64_t> entity;  // slot-major: slot i's F features together
  for (int slot = 0; slot < o.entities.max_count; ++slot)
    for (int f = 0; f < F; ++f) entity.push_back(o.entities.observation_index(slot, f));
  entity_index_ = torch::tensor(entity, torch::kLong);

  const int context = E + o.settings.pooled_width();
  const int own_width = static_cast<int>(own_indices_.size()) + (o.shared ? o.agents : 0);  // own features, agent id
  // Each part its own seed from the network's, so that adding a part leaves the others' draws.
  own_encoder_ = register_module(
      "own_encoder", BatchedMlp(layer_options(members, std::max(own_width, 1), none, E, o.activation, derive_seed(o.seed, 1))));
  entity_encoder_ = register_module(
      "entity_encoder", BatchedMlp(layer_options(members, F, none, E, o.activation, derive_seed(o.seed, 2))));
  attention_inputs_.clear();
  attention_outputs_.clear();
  for (int layer = 0; layer < o.settings.attention_layers; ++layer) {
    attention_inputs_.push_back(register_module(
        fmt::format("attention{}_qkv", layer),
        BatchedMlp(layer_options(members, E, none, 3 * E, o.activation, derive_seed(o.seed, 10 + 2 * layer)))));
    attention_outputs_.push_back(register_module(
        fmt::format("attention{}_out", layer),
        BatchedMlp(layer_options(members, E, none, E, o.activation, derive_seed(o.seed, 11 + 2 * layer)))));
  }
  if (o.fixed_actions() > 0)
    fixed_head_ = register_module("fixed_head", BatchedMlp(layer_options(members, context, o.hidden, o.fixed_actions(),
                                                                         o.activation, derive_seed(o.seed, 3))));
  if (o.entities.addresses_actions()) {
    // The value head's first layer over [context, h_i], one Linear initialised as such; forward()
    // applies its context rows once per sample and its entity rows once per entity.
    const int first_width = o.hidden.empty() ? 1 : o.hidden.front();
    value_input_ = register_module(
        "value_input", BatchedMlp(layer_options(members, context + E, none, first_width, o.activation, derive_seed(o.seed, 4))));
    if (!o.hidden.empty())
      value_rest_ = register_module(
          "value_rest", BatchedMlp(layer_options(members, first_width, std::vector<int>(o.hidden.begin() + 1, o.hidden.end()),
                                                 1, o.activation, derive_seed(o.seed, 5))));
  }
}

torch::Tensor EntityNetworkImpl::presence(const torch::Tensor& observations) const {
  const EntitySet& set = options_.entities;
  const torch::Tensor index = entity_index_.to(observations.device());
  const torch::Tensor features =
      observations.index_select(-1, index).reshape({observations.size(0), observations.size(1), set.max_count, -1});
  if (set.presence_feature >= 0) return features.select(-1, set.presence_feature) != 0;
  return (features != 0).any(-1);
}

torch::Tensor EntityNetworkImpl::attend(std::size_t layer, const torch::Tensor& encodings, const torch::Tensor& present) {
  // encodings [G, R, K, E], present [G, R, K]. Scaled dot-product attention (one head) over the
  // present entities; a row with no present entity attends to nothing (its output is zero).
  const auto G = encodings.size(0), R = encodings.size(1), K = encodings.size(2), E = encodings.size(3);
  const torch::Tensor qkv = attention_inputs_[layer]->forward(encodings.reshape({G, R * K, E})).reshape({G, R, K, 3 * E});
  const auto parts = qkv.chunk(3, -1);
  torch::Tensor scores = torch::matmul(parts[0], parts[1].transpose(-1, -2)) / std::sqrt(static_cast<double>(E));
  const torch::Tensor any_present = present.any(-1, /*keepdim=*/true);  // [G, R, 1]
  // Absent keys are excluded; in a row without any key the scores stay finite (no NaN from an
  // all -inf softmax) and the result is zeroed below.
  const torch::Tensor excluded = present.logical_not().logical_and(any_present).unsqueeze(2);  // [G, R, 1, K]
  scores = scores.masked_fill(excluded, -std::numeric_limits<double>::infinity());
  const torch::Tensor weights = torch::softmax(scores, -1) * any_present.unsqueeze(-1).to(scores.dtype());
  const torch::Tensor mixed = torch::matmul(weights, parts[2]);  // [G, R, K, E]
  return activate(attention_outputs_[layer]->forward(mixed.reshape({G, R * K, E})), options_.activation)
      .reshape({G, R, K, E});
}

torch::Tensor EntityNetworkImpl::forward(const torch::Tensor& observations) {
  const EntityNetworkOptions& o = options_;
  if (observations.dim() != 3 || observations.size(0) != o.agents || observations.size(2) != o.obs_dim) {
    std::ostringstream shape;
    shape << observations.sizes();
    throw Error(fmt::format("EntityNetwork: observations have shape {}, expected [{}, batch, {}]", shape.str(), o.agents,
                            o.obs_dim));
  }
  const auto agents = observations.size(0), batch = observations.size(1);
  const std::int64_t G = o.members(), R = o.shared ? agents * batch : batch;
  const std::int64_t K = o.entities.max_count, F = o.entities.feature_count(), E = o.settings.embed_dim;

  torch::Tensor own = observations.index_select(-1, own_index_.to(observations.device()));
  if (o.shared) {
    const torch::Tensor ids = torch::eye(agents, observations.options()).unsqueeze(1).expand({agents, batch, agents});
    own = torch::cat({own, ids}, -1);
  }
  if (own.size(-1) == 0) own = torch::zeros({agents, batch, 1}, observations.options());  // nothing of its own
  const torch::Tensor own_encoding = activate(own_encoder_->forward(own.reshape({G, R, -1})), o.activation);  // [G, R, E]

  const torch::Tensor present = presence(observations).reshape({G, R, K});
  const torch::Tensor entities =
      observations.index_select(-1, entity_index_.to(observations.device())).reshape({G, R * K, F});
  torch::Tensor h = activate(entity_encoder_->forward(entities), o.activation).reshape({G, R, K, E});
  for (std::size_t layer = 0; layer < attention_inputs_.size(); ++layer) h = h + attend(layer, h, present);

  // The summary over present entities only: padding slots contribute to neither.
  const torch::Tensor weight = present.unsqueeze(-1).to(h.dtype());  // [G, R, K, 1]
  const torch::Tensor count = weight.sum(2);                         // [G, R, 1]
  std::vector<torch::Tensor> context{own_encoding};
  if (o.settings.pooling != EntityPooling::kMax) context.push_back((h * weight).sum(2) / count.clamp_min(1.0));
  if (o.settings.pooling != EntityPooling::kMean) {
    const torch::Tensor largest =
        h.masked_fill(present.logical_not().unsqueeze(-1), -std::numeric_limits<double>::infinity()).amax(2);
    context.push_back(torch::where(count > 0, largest, torch::zeros_like(largest)));
  }
  const torch::Tensor summary = torch::cat(context, -1);  // [G, R, E + pooled]

  std::vector<torch::Tensor> outputs;
  const int first = o.entities.addresses_actions() ? o.entities.first_action : o.num_actions;
  torch::Tensor fixed;
  if (fixed_head_) fixed = fixed_head_->forward(summary);  // [G, R, fixed]
  if (fixed.defined() && first > 0) outputs.push_back(fixed.narrow(-1, 0, first));
  if (value_input_) {
    // Q_i = MLP([summary, h_i]): the first layer is W_c summary + W_h h_i + b, its summary part
    // computed once per sample rather than once per entity.
    const std::int64_t C = summary.size(-1);
    const torch::Tensor& weight = value_input_->weight(0);  // [G, C + E, width]
    const torch::Tensor from_summary = torch::baddbmm(value_input_->bias(0), summary, weight.narrow(1, 0, C));
    const torch::Tensor from_entity = torch::bmm(h.reshape({G, R * K, E}), weight.narrow(1, C, E));
    torch::Tensor value = from_entity.reshape({G, R, K, -1}) + from_summary.unsqueeze(2);  // [G, R, K, width]
    if (value_rest_) {
      activate_(value, o.activation);
      value = value_rest_->forward(value.reshape({G, R * K, -1}));
    }
    outputs.push_back(value.reshape({G, R, K}));
  }
  if (fixed.defined() && first < fixed.size(-1)) outputs.push_back(fixed.narrow(-1, first, fixed.size(-1) - first));
  return torch::cat(outputs, -1).reshape({agents, batch, o.num_actions});
}

std::int64_t EntityNetworkImpl::inference_flops(int entity_count) const {
  const std::int64_t K = entity_count, E = options_.settings.embed_dim;
  std::int64_t flops = mlp_inference_flops(own_encoder_->options().shape) + E;  // + the activation after it
  flops += K * (mlp_inference_flops(entity_encoder_->options().shape) + E);
  for (std::size_t layer = 0; layer < attention_inputs_.size(); ++layer) {
    flops += K * (mlp_inference_flops(attention_inputs_[layer]->options().shape) +
                  mlp_inference_flops(attention_outputs_[layer]->options().shape) + E);
    flops += 2 * (2 * K * K * E);  // scores q k^T and the mix of v
  }
  flops += 2 * K * E;  // the pooling
  if (fixed_head_) flops += mlp_inference_flops(fixed_head_->options().shape);
  if (value_input_) {
    // The first layer's summary rows once, its entity rows, bias and activation per entity.
    const MlpShape& first = value_input_->options().shape;
    const std::int64_t width = first.output_dim, summary_width = first.input_dim - E;
    flops += 2 * summary_width * width + K * (2 * E * width + 2 * width);
    if (value_rest_) flops += K * mlp_inference_flops(value_rest_->options().shape);
  }
  return flops;
}

std::string EntityNetworkImpl::shape_text() const {
  const auto& s = options_.settings;
  std::string text = fmt::format("entity(E={}, {}, attention {}; own {}, entity {}", s.embed_dim, entity_pooling_name(s.pooling),
                                 s.attention_layers, mlp_shape_text(own_encoder_->options().shape),
                                 mlp_shape_text(entity_encoder_->options().shape));
  if (fixed_head_) text += ", fixed " + mlp_shape_text(fixed_head_->options().shape);
  if (value_input_) {
    text += ", value " + mlp_shape_text(value_input_->options().shape);
    if (value_rest_) text += "-" + mlp_shape_text(value_rest_->options().shape).substr(
                                       mlp_shape_text(value_rest_->options().shape).find('-') + 1);
  }
  return text + ")";
}

void EntityNetworkImpl::pretty_print(std::ostream& stream) const {
  stream << "marl::nn::EntityNetwork(members=" << members() << ", " << shape_text() << ")";
}

ExportedNetwork EntityNetworkImpl::export_weights(const std::string& role) const {
  const EntityNetworkOptions& o = options_;
  ExportedNetwork out;
  out.role = role;
  out.members = o.members();
  out.agent_id_input = o.shared;
  out.activation = std::string(activation_name(o.activation));
  for (const auto& child : named_children())  // every part is a BatchedMlp (reset())
    out.parts[child.key()] = export_layers(*std::dynamic_pointer_cast<BatchedMlpImpl>(child.value()));
  ExportedEntityLayout layout;
  layout.own_indices = own_indices_;
  layout.max_count = o.entities.max_count;
  layout.feature_count = o.entities.feature_count();
  for (int slot = 0; slot < layout.max_count; ++slot)
    for (int f = 0; f < layout.feature_count; ++f) layout.entity_indices.push_back(o.entities.observation_index(slot, f));
  layout.presence_feature = o.entities.presence_feature;
  layout.first_action = o.entities.addresses_actions() ? o.entities.first_action : -1;
  layout.embed_dim = o.settings.embed_dim;
  layout.pooling = std::string(entity_pooling_name(o.settings.pooling));
  layout.attention_layers = o.settings.attention_layers;
  out.entity = std::move(layout);
  return out;
}

// ---------------------------------------------------------------------------------------------
// AgentNetwork (agent_network.h), here so that both kinds share one torch translation unit

AgentNetwork::AgentNetwork(const EnvSpec& spec, const AgentNetworkOptions& options) : shared_(options.shared) {
  if (options.entity.kind == NetworkKind::kMlp) {
    mlp_ = BatchedMlp(options.mlp);
    return;
  }
  if (options.mlp.shape.output_dim != spec.num_actions)
    throw Error(fmt::format("network.kind = \"entity\" gives one output per action ({}), not {}", spec.num_actions,
                            options.mlp.shape.output_dim));
  entity_ = EntityNetwork(EntityNetworkOptions::for_spec(spec, options.shared, options.mlp.shape.hidden,
                                                         options.mlp.activation, options.entity, options.mlp.seed));
}

torch::Tensor AgentNetwork::forward(const torch::Tensor& observations) {
  if (entity_) return entity_->forward(observations);
  return agent_network_forward(*mlp_, observations, shared_);
}

BatchedMlpImpl& AgentNetwork::require_mlp(const std::string& what) const {
  if (!mlp_) throw Error(what + " needs network.kind = \"mlp\"; this network is an entity network");
  return *mlp();
}

torch::nn::Module& AgentNetwork::module() const {
  if (entity_) return *entity();
  if (!mlp_) throw Error("AgentNetwork: used before it was built");
  return *mlp();
}

int AgentNetwork::members() const { return entity_ ? entity_->members() : require_mlp("members").members(); }

std::int64_t AgentNetwork::inference_flops() const {
  if (entity_) return entity_->inference_flops(entity_->options().entities.max_count);
  return mlp_inference_flops(require_mlp("inference_flops").options().shape);
}

std::string AgentNetwork::shape_text() const {
  if (entity_) return entity_->shape_text();
  return mlp_shape_text(require_mlp("shape_text").options().shape);
}

InferenceCost agent_network_cost(const AgentNetwork& network, int agents, const std::string& role) {
  InferenceCost cost;
  cost.flops_per_step = static_cast<std::int64_t>(agents) * network.inference_flops();
  cost.parameters = parameter_count(*network);
  cost.networks = role + " " + std::to_string(network.members()) + " x " + network.shape_text();
  return cost;
}

ExportedNetwork export_agent_network(const AgentNetwork& network, const std::string& role, bool shared) {
  if (network.entity()) return network.entity()->export_weights(role);
  return export_network(network.require_mlp("export"), role, shared);
}

void check_network_takes(const AgentNetwork& network, const EnvSpec& trained, const EnvSpec& other) {
  if (trained.num_agents != other.num_agents)
    throw Error(fmt::format("the network was trained for {} agents; this setting has {}", trained.num_agents,
                            other.num_agents));
  if (network.kind() == NetworkKind::kMlp) {
    if (trained.obs_dim != other.obs_dim || trained.num_actions != other.num_actions)
      throw Error(fmt::format("network.kind = \"mlp\" reads the whole observation: it was trained on {} observation "
                              "entries and {} actions, this setting gives {} and {}; only network.kind = \"entity\" "
                              "takes other numbers of entities",
                              trained.obs_dim, trained.num_actions, other.obs_dim, other.num_actions));
    return;
  }
  check_entity_network_fits(other, "the run's network.kind");
  const EntitySet &was = *trained.entities, &now = *other.entities;
  const auto names = [](const EntitySet& set) {
    std::string text;
    for (const auto& feature : set.features) text += (text.empty() ? "" : ", ") + feature.name;
    return text;
  };
  if (names(was) != names(now) || was.presence_feature != now.presence_feature)
    throw Error(fmt::format("the entity network was trained on {} with features [{}]; this setting gives [{}]", was.name,
                            names(was), names(now)));
  if (own_feature_indices(trained).size() != own_feature_indices(other).size())
    throw Error(fmt::format("the entity network was trained on {} own features; this setting gives {}",
                            own_feature_indices(trained).size(), own_feature_indices(other).size()));
  const auto fixed = [](const EnvSpec& spec) {
    return std::pair{spec.entities->addresses_actions() ? spec.entities->first_action : spec.num_actions,
                     spec.num_actions - (spec.entities->addresses_actions() ? spec.entities->max_count : 0)};
  };
  if (fixed(trained) != fixed(other) || was.addresses_actions() != now.addresses_actions())
    throw Error(fmt::format("the entity network was trained with {} fixed actions; this setting has {}",
                            fixed(trained).second, fixed(other).second));
}

void make_online_and_target(const EnvSpec& spec, const AgentNetworkOptions& options, const torch::Device& device,
                            AgentNetwork& online, AgentNetwork& target) {
  online = AgentNetwork(spec, options);
  target = AgentNetwork(spec, options);
  hard_copy(*target, *online);
  online->to(device);
  target->to(device);
  for (auto& parameter : target->parameters()) parameter.set_requires_grad(false);
}

}  // namespace marl::nn
