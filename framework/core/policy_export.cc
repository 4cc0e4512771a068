#include "framework/core/policy_export.h"

#include <nlohmann/json.hpp>

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "framework/core/error.h"
#include "framework/core/io.h"

namespace marl {
namespace {

double activate(double value, const std::string& activation) {
  if (activation == "relu") return value > 0.0 ? value : 0.0;
  if (activation == "tanh") return std::tanh(value);
  if (activation == "elu") return value > 0.0 ? value : std::expm1(value);
  return value > 0.0 ? value : 0.01 * value;  // leaky_relu (check() admits nothing else)
}

void activate_all(std::vector<double>& values, const std::string& activation) {
  for (double& value : values) value = activate(value, activation);
}

// The stack's output for one member on one input, the activation between layers.
std::vector<double> apply_layers(const ExportedLayers& layers, std::size_t member, std::vector<double> values,
                                 const std::string& activation) {
  const std::size_t count = layers.widths.size() - 1;
  for (std::size_t l = 0; l < count; ++l) {
    const auto in = static_cast<std::size_t>(layers.widths[l]), out = static_cast<std::size_t>(layers.widths[l + 1]);
    const float* weight = layers.weights[l].data() + member * in * out;
    const float* bias = layers.biases[l].data() + member * out;
    std::vector<double> next(bias, bias + out);
    for (std::size_t i = 0; i < in; ++i)
      for (std::size_t j = 0; j < out; ++j) next[j] += values[i] * weight[i * out + j];
    if (l + 1 < count) activate_all(next, activation);
    values = std::move(next);
  }
  return values;
}

int fixed_action_count(const ExportedEntityLayout& layout, int num_actions) {
  return num_actions - (layout.first_action >= 0 ? layout.max_count : 0);
}

// One agent's outputs under the entity network (framework/nn/entity_network.h, whose forward()
// this repeats one sample at a time).
std::vector<double> entity_forward(const ExportedNetwork& network, std::size_t member, std::span<const float> observation,
                                   int agent, int agents) {
  const ExportedEntityLayout& layout = *network.entity;
  const std::string& act = network.activation;
  const auto part = [&](const std::string& name) -> const ExportedLayers* {
    const auto found = network.parts.find(name);
    return found == network.parts.end() ? nullptr : &found->second;
  };
  std::vector<double> own;
  for (const int index : layout.own_indices) own.push_back(observation[static_cast<std::size_t>(index)]);
  if (network.agent_id_input)
    for (int other = 0; other < agents; ++other) own.push_back(other == agent ? 1.0 : 0.0);
  if (own.empty()) own.push_back(0.0);  // nothing of its own: one zero input
  std::vector<double> own_encoding = apply_layers(*part("own_encoder"), member, own, act);
  activate_all(own_encoding, act);

  const auto K = static_cast<std::size_t>(layout.max_count), F = static_cast<std::size_t>(layout.feature_count);
  const auto E = static_cast<std::size_t>(layout.embed_dim);
  const ExportedLayers& entity_encoder = *part("entity_encoder");
  std::vector<std::vector<double>> h(K);
  std::vector<bool> present(K);
  std::size_t present_count = 0;
  for (std::size_t k = 0; k < K; ++k) {
    std::vector<double> features(F);
    for (std::size_t f = 0; f < F; ++f) features[f] = observation[static_cast<std::size_t>(layout.entity_indices[k * F + f])];
    present[k] = layout.presence_feature >= 0 ? features[static_cast<std::size_t>(layout.presence_feature)] != 0.0
                                              : std::any_of(features.begin(), features.end(), [](double x) { return x != 0.0; });
    present_count += present[k] ? 1 : 0;
    h[k] = apply_layers(entity_encoder, member, features, act);
    activate_all(h[k], act);
  }
  // Masked single-head self-attention, h_k += act(W_out sum_j softmax_j(q_k . k_j / sqrt(E)) v_j)
  // over the present j; with none present the mix is zero.
  for (int layer = 0; layer < layout.attention_layers; ++layer) {
    const ExportedLayers& qkv_layer = *part("attention" + std::to_string(layer) + "_qkv");
    const ExportedLayers& out_layer = *part("attention" + std::to_string(layer) + "_out");
    std::vector<std::vector<double>> qkv(K), updates(K);
    for (std::size_t k = 0; k < K; ++k) qkv[k] = apply_layers(qkv_layer, member, h[k], act);
    for (std::size_t k = 0; k < K; ++k) {
      std::vector<double> mixed(E, 0.0);
      if (present_count > 0) {
        std::vector<double> scores(K, 0.0);
        double largest = -std::numeric_limits<double>::infinity();
        for (std::size_t j = 0; j < K; ++j) {
          if (!present[j]) continue;
          for (std::size_t e = 0; e < E; ++e) scores[j] += qkv[k][e] * qkv[j][E + e];
          scores[j] /= std::sqrt(static_cast<double>(E));
          largest = std::max(largest, scores[j]);
        }
        double total = 0.0;
        for (std::size_t j = 0; j < K; ++j) total += present[j] ? std::exp(scores[j] - largest) : 0.0;
        for (std::size_t j = 0; j < K; ++j) {
          if (!present[j]) continue;
          const double weight = std::exp(scores[j] - largest) / total;
          for (std::size_t e = 0; e < E; ++e) mixed[e] += weight * qkv[j][2 * E + e];
        }
      }
      updates[k] = apply_layers(out_layer, member, mixed, act);
      activate_all(updates[k], act);
    }
    for (std::size_t k = 0; k < K; ++k)  // every row's mix reads the encodings from before the layer
      for (std::size_t e = 0; e < E; ++e) h[k][e] += updates[k][e];
  }
  // summary = [own, masked mean, masked max] over the present entities (zero when none is).
  std::vector<double> summary = own_encoding;
  if (layout.pooling != "max") {
    std::vector<double> mean(E, 0.0);
    for (std::size_t k = 0; k < K; ++k)
      if (present[k])
        for (std::size_t e = 0; e < E; ++e) mean[e] += h[k][e];
    for (double& value : mean) value /= static_cast<double>(std::max<std::size_t>(present_count, 1));
    summary.insert(summary.end(), mean.begin(), mean.end());
  }
  if (layout.pooling != "mean") {
    std::vector<double> largest(E, present_count > 0 ? -std::numeric_limits<double>::infinity() : 0.0);
    for (std::size_t k = 0; k < K; ++k)
      if (present[k])
        for (std::size_t e = 0; e < E; ++e) largest[e] = std::max(largest[e], h[k][e]);
    summary.insert(summary.end(), largest.begin(), largest.end());
  }
  std::vector<double> fixed;
  if (const ExportedLayers* head = part("fixed_head")) fixed = apply_layers(*head, member, summary, act);
  if (layout.first_action < 0) return fixed;
  std::vector<double> outputs(fixed.begin(), fixed.begin() + layout.first_action);
  const ExportedLayers& value_input = *part("value_input");
  const ExportedLayers* value_rest = part("value_rest");
  for (std::size_t k = 0; k < K; ++k) {  // Q_k = MLP_value([summary, h_k])
    std::vector<double> input = summary;
    input.insert(input.end(), h[k].begin(), h[k].end());
    std::vector<double> value = apply_layers(value_input, member, input, act);
    if (value_rest) {
      activate_all(value, act);
      value = apply_layers(*value_rest, member, value, act);
    }
    outputs.push_back(value.front());
  }
  outputs.insert(outputs.end(), fixed.begin() + layout.first_action, fixed.end());
  return outputs;
}

}  // namespace

int ExportedNetwork::output_width() const {
  if (!entity) {
    const auto found = parts.find("layers");
    return found == parts.end() || found->second.widths.empty() ? 0 : found->second.widths.back();
  }
  const auto fixed = parts.find("fixed_head");
  const int fixed_count = fixed == parts.end() || fixed->second.widths.empty() ? 0 : fixed->second.widths.back();
  return fixed_count + (entity->first_action >= 0 ? entity->max_count : 0);
}

void ExportedNetwork::check(int num_agents, int obs_dim, int num_actions) const {
  const auto fail = [](const std::string& problem) { throw Error("exported network: " + problem); };
  if (role != "q_network" && role != "actor") fail("role '" + role + "' is neither q_network nor actor");
  if (activation != "relu" && activation != "tanh" && activation != "elu" && activation != "leaky_relu")
    fail("unknown activation '" + activation + "'");
  if (members != 1 && members != num_agents)
    fail(std::to_string(members) + " members for " + std::to_string(num_agents) + " agents (1 shared, or one per agent)");
  if (agent_id_input && members != 1) fail("only a shared network takes the agent id");
  // Every part: the sizes its widths and members give.
  for (const auto& [name, layers] : parts) {
    if (layers.widths.size() < 2) fail(name + ": fewer than two widths");
    const std::size_t count = layers.widths.size() - 1;
    if (layers.weights.size() != count || layers.biases.size() != count) fail(name + ": weights or biases missing");
    for (std::size_t l = 0; l < count; ++l) {
      const auto in = static_cast<std::size_t>(layers.widths[l]), out = static_cast<std::size_t>(layers.widths[l + 1]);
      if (layers.weights[l].size() != static_cast<std::size_t>(members) * in * out ||
          layers.biases[l].size() != static_cast<std::size_t>(members) * out)
        fail(name + ": layer " + std::to_string(l) + " has the wrong size");
    }
  }
  // The widths one part must have, or its absence (-1, -1).
  const auto expect = [&](const std::string& name, int input, int output) {
    const auto found = parts.find(name);
    if (input < 0) {
      if (found != parts.end()) fail("part " + name + " is not expected here");
      return;
    }
    if (found == parts.end()) fail("part " + name + " is missing");
    const std::vector<int>& widths = found->second.widths;
    if (widths.front() != input || widths.back() != output)
      fail(fmt::format("part {} maps {} to {}; expected {} to {}", name, widths.front(), widths.back(), input, output));
  };
  if (!entity) {
    if (parts.size() != 1 || !parts.contains("layers")) fail("an MLP has exactly one part, 'layers'");
    expect("layers", obs_dim + (agent_id_input ? num_agents : 0), num_actions);
    return;
  }
  const ExportedEntityLayout& layout = *entity;
  const auto in_observation = [&](const std::vector<int>& indices, const std::string& what) {
    for (const int index : indices)
      if (index < 0 || index >= obs_dim)
        fail(fmt::format("{} index {} is outside the observation of {}", what, index, obs_dim));
  };
  in_observation(layout.own_indices, "own feature");
  in_observation(layout.entity_indices, "entity feature");
  if (layout.max_count < 1 || layout.feature_count < 1 ||
      layout.entity_indices.size() != static_cast<std::size_t>(layout.max_count) * layout.feature_count)
    fail(fmt::format("{} entity indices for {} slots of {} features", layout.entity_indices.size(), layout.max_count,
                     layout.feature_count));
  if (layout.presence_feature >= layout.feature_count) fail("presence feature outside the entity's features");
  if (layout.pooling != "mean" && layout.pooling != "max" && layout.pooling != "mean_max")
    fail("pooling '" + layout.pooling + "' is none of mean, max, mean_max");
  if (layout.embed_dim < 1 || layout.attention_layers < 0) fail("embed_dim < 1 or attention_layers < 0");
  const int fixed = fixed_action_count(layout, num_actions);
  if (fixed < 0 || layout.first_action > fixed) fail("first_action or max_count do not fit the actions");
  const int E = layout.embed_dim, context = E + (layout.pooling == "mean_max" ? 2 * E : E);
  const int own = static_cast<int>(layout.own_indices.size()) + (agent_id_input ? num_agents : 0);
  std::size_t expected_parts = 2;
  expect("own_encoder", std::max(own, 1), E);
  expect("entity_encoder", layout.feature_count, E);
  for (int layer = 0; layer < layout.attention_layers; ++layer) {
    expect("attention" + std::to_string(layer) + "_qkv", E, 3 * E);
    expect("attention" + std::to_string(layer) + "_out", E, E);
    expected_parts += 2;
  }
  expect("fixed_head", fixed > 0 ? context : -1, fixed);
  expected_parts += fixed > 0 ? 1 : 0;
  if (layout.first_action >= 0) {
    const auto input = parts.find("value_input");
    if (input == parts.end()) fail("part value_input is missing");
    const int width = input->second.widths.back();
    expect("value_input", context + E, width);
    if (parts.contains("value_rest")) {
      expect("value_rest", width, 1);
      ++expected_parts;
    } else if (width != 1) {
      fail("value_input gives " + std::to_string(width) + " outputs and no value_rest follows");
    }
    ++expected_parts;
  }
  if (parts.size() != expected_parts) fail("parts other than the entity network's");
}

std::string ExportedNetwork::shape_text() const {
  std::string text;
  if (entity)
    text = fmt::format("entity (E = {}, {}, attention {}): ", entity->embed_dim, entity->pooling, entity->attention_layers);
  bool first = true;
  for (const auto& [name, layers] : parts) {
    text += fmt::format("{}{} [{}]", first ? "" : ", ", name, fmt::join(layers.widths, ", "));
    first = false;
  }
  return text;
}

std::vector<float> exported_forward(const ExportedNetwork& network, std::span<const float> observations, int agents) {
  const std::size_t obs_dim = observations.size() / static_cast<std::size_t>(agents);
  const auto out_width = static_cast<std::size_t>(network.output_width());
  std::vector<float> outputs(static_cast<std::size_t>(agents) * out_width);
  for (int agent = 0; agent < agents; ++agent) {
    const std::size_t member = network.members == 1 ? 0 : static_cast<std::size_t>(agent);
    const std::span<const float> observation = observations.subspan(static_cast<std::size_t>(agent) * obs_dim, obs_dim);
    std::vector<double> values;
    if (network.entity) {
      values = entity_forward(network, member, observation, agent, agents);
    } else {
      values.assign(observation.begin(), observation.end());
      if (network.agent_id_input)
        for (int other = 0; other < agents; ++other) values.push_back(other == agent ? 1.0 : 0.0);
      values = apply_layers(network.parts.at("layers"), member, std::move(values), network.activation);
    }
    for (std::size_t j = 0; j < out_width; ++j) outputs[static_cast<std::size_t>(agent) * out_width + j] = static_cast<float>(values[j]);
  }
  return outputs;
}

std::vector<int> masked_argmax_rows(std::span<const float> outputs, std::span<const std::uint8_t> masks, int agents,
                                    int num_actions) {
  std::vector<int> best(static_cast<std::size_t>(agents), -1);
  for (int agent = 0; agent < agents; ++agent) {
    const std::size_t row = static_cast<std::size_t>(agent) * num_actions;
    for (int a = 0; a < num_actions; ++a)
      if (masks[row + a] && (best[agent] < 0 || outputs[row + a] > outputs[row + best[agent]])) best[agent] = a;
  }
  return best;
}

void write_policy_safetensors(const std::filesystem::path& path, const ExportedNetwork& network, int num_agents,
                              int obs_dim, const PolicyProbe& probe, const std::map<std::string, std::string>& metadata) {
  network.check(num_agents, obs_dim, network.output_width());
  struct Tensor {
    std::string name, dtype;
    std::vector<std::int64_t> shape;
    const void* data;
    std::size_t bytes;
  };
  std::vector<Tensor> tensors;
  const auto M = static_cast<std::int64_t>(network.members);
  // "{part}.{layer}.weight": an MLP's one part is "layers", so its names are those of format 1.
  for (const auto& [name, layers] : network.parts)
    for (std::size_t l = 0; l + 1 < layers.widths.size(); ++l) {
      const std::int64_t in = layers.widths[l], out = layers.widths[l + 1];
      const std::string prefix = name + "." + std::to_string(l);
      tensors.push_back({prefix + ".weight", "F32", {M, in, out}, layers.weights[l].data(), layers.weights[l].size() * 4});
      tensors.push_back({prefix + ".bias", "F32", {M, out}, layers.biases[l].data(), layers.biases[l].size() * 4});
    }
  const std::int64_t P = probe.steps, A = num_agents, n = network.output_width();
  tensors.push_back({"probe.observations", "F32", {P, A, obs_dim}, probe.observations.data(), probe.observations.size() * 4});
  tensors.push_back({"probe.masks", "U8", {P, A, n}, probe.masks.data(), probe.masks.size()});
  tensors.push_back({"probe.actions", "I32", {P, A}, probe.actions.data(), probe.actions.size() * 4});
  tensors.push_back({"probe.outputs", "F32", {P, A, n}, probe.outputs.data(), probe.outputs.size() * 4});

  nlohmann::ordered_json header;
  std::size_t offset = 0;
  for (const Tensor& tensor : tensors) {
    header[tensor.name] = {{"dtype", tensor.dtype}, {"shape", tensor.shape}, {"data_offsets", {offset, offset + tensor.bytes}}};
    offset += tensor.bytes;
  }
  nlohmann::ordered_json meta = nlohmann::ordered_json::object();
  meta["format"] = "marl-policy";
  // Format 1 is the MLP as it always was; format 2 adds the entity kind, which a reader of 1
  // refuses by its version rather than misreads.
  meta["format_version"] = network.entity ? "2" : "1";
  meta["role"] = network.role;
  meta["members"] = std::to_string(network.members);
  meta["agent_id_input"] = network.agent_id_input ? "true" : "false";
  if (network.entity) {
    const ExportedEntityLayout& layout = *network.entity;
    meta["kind"] = "entity";
    nlohmann::ordered_json parts = nlohmann::ordered_json::object();
    for (const auto& [name, layers] : network.parts) parts[name] = layers.widths;
    meta["parts"] = parts.dump();
    meta["entity"] = nlohmann::ordered_json{{"own_indices", layout.own_indices},
                                            {"max_count", layout.max_count},
                                            {"feature_count", layout.feature_count},
                                            {"entity_indices", layout.entity_indices},
                                            {"presence_feature", layout.presence_feature},
                                            {"first_action", layout.first_action},
                                            {"embed_dim", layout.embed_dim},
                                            {"pooling", layout.pooling},
                                            {"attention_layers", layout.attention_layers}}
                         .dump();
  } else {
    meta["widths"] = nlohmann::json(network.parts.at("layers").widths).dump();
  }
  meta["activation"] = network.activation;
  meta["num_agents"] = std::to_string(num_agents);
  meta["obs_dim"] = std::to_string(obs_dim);
  for (const auto& [key, value] : metadata) meta[key] = value;
  header["__metadata__"] = meta;
  std::string text = header.dump();
  text.append((8 - text.size() % 8) % 8, ' ');  // the tensors start 8-byte aligned
  std::string file(8, '\0');
  const std::uint64_t size = text.size();
  for (int byte = 0; byte < 8; ++byte) file[static_cast<std::size_t>(byte)] = static_cast<char>((size >> (8 * byte)) & 0xFF);
  file += text;
  for (const Tensor& tensor : tensors) file.append(static_cast<const char*>(tensor.data), tensor.bytes);
  write_file_atomically(path, file);
}

}  // namespace marl
