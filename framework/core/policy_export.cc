#include "framework/core/policy_export.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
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

}  // namespace

void ExportedNetwork::check(int num_agents, int obs_dim, int num_actions) const {
  const auto fail = [](const std::string& problem) { throw Error("exported network: " + problem); };
  if (role != "q_network" && role != "actor") fail("role '" + role + "' is neither q_network nor actor");
  if (activation != "relu" && activation != "tanh" && activation != "elu" && activation != "leaky_relu")
    fail("unknown activation '" + activation + "'");
  if (members != 1 && members != num_agents)
    fail(std::to_string(members) + " members for " + std::to_string(num_agents) + " agents (1 shared, or one per agent)");
  if (agent_id_input && members != 1) fail("only a shared network takes the agent id");
  if (widths.size() < 2) fail("fewer than two widths");
  if (widths.front() != obs_dim + (agent_id_input ? num_agents : 0))
    fail("input width " + std::to_string(widths.front()) + " for observations of " + std::to_string(obs_dim));
  if (widths.back() != num_actions)
    fail("output width " + std::to_string(widths.back()) + " for " + std::to_string(num_actions) + " actions");
  const std::size_t layers = widths.size() - 1;
  if (weights.size() != layers || biases.size() != layers) fail("weights or biases missing");
  for (std::size_t l = 0; l < layers; ++l) {
    const auto in = static_cast<std::size_t>(widths[l]), out = static_cast<std::size_t>(widths[l + 1]);
    if (weights[l].size() != static_cast<std::size_t>(members) * in * out || biases[l].size() != static_cast<std::size_t>(members) * out)
      fail("layer " + std::to_string(l) + " has the wrong size");
  }
}

std::vector<float> exported_forward(const ExportedNetwork& network, std::span<const float> observations, int agents) {
  const int obs_dim = network.widths.front() - (network.agent_id_input ? agents : 0);
  const std::size_t layers = network.widths.size() - 1;
  const auto out_width = static_cast<std::size_t>(network.widths.back());
  std::vector<float> outputs(static_cast<std::size_t>(agents) * out_width);
  for (int agent = 0; agent < agents; ++agent) {
    const std::size_t member = network.members == 1 ? 0 : static_cast<std::size_t>(agent);
    std::vector<double> values(observations.begin() + static_cast<std::ptrdiff_t>(agent) * obs_dim,
                               observations.begin() + static_cast<std::ptrdiff_t>(agent + 1) * obs_dim);
    if (network.agent_id_input)
      for (int other = 0; other < agents; ++other) values.push_back(other == agent ? 1.0 : 0.0);
    for (std::size_t l = 0; l < layers; ++l) {
      const auto in = static_cast<std::size_t>(network.widths[l]), out = static_cast<std::size_t>(network.widths[l + 1]);
      const float* weight = network.weights[l].data() + member * in * out;
      const float* bias = network.biases[l].data() + member * out;
      std::vector<double> next(bias, bias + out);
      for (std::size_t i = 0; i < in; ++i)
        for (std::size_t j = 0; j < out; ++j) next[j] += values[i] * weight[i * out + j];
      if (l + 1 < layers)
        for (double& value : next) value = activate(value, network.activation);
      values = std::move(next);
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
  network.check(num_agents, obs_dim, network.widths.back());
  struct Tensor {
    std::string name, dtype;
    std::vector<std::int64_t> shape;
    const void* data;
    std::size_t bytes;
  };
  std::vector<Tensor> tensors;
  const auto M = static_cast<std::int64_t>(network.members);
  for (std::size_t l = 0; l + 1 < network.widths.size(); ++l) {
    const std::int64_t in = network.widths[l], out = network.widths[l + 1];
    tensors.push_back({"layers." + std::to_string(l) + ".weight", "F32", {M, in, out}, network.weights[l].data(), network.weights[l].size() * 4});
    tensors.push_back({"layers." + std::to_string(l) + ".bias", "F32", {M, out}, network.biases[l].data(), network.biases[l].size() * 4});
  }
  const std::int64_t P = probe.steps, A = num_agents, n = network.widths.back();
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
  meta["format_version"] = "1";
  meta["role"] = network.role;
  meta["members"] = std::to_string(network.members);
  meta["agent_id_input"] = network.agent_id_input ? "true" : "false";
  meta["widths"] = nlohmann::json(network.widths).dump();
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
