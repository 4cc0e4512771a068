#pragma once
// A trained learner's acting network as plain weights: what `marl export` writes and the Python
// package's load_policy runs in NumPy (python/marlcpp/policy.py), without libtorch.
//
// Every network learner here acts through an nn::AgentNetwork (framework/nn/agent_network.h):
// either one BatchedMlp (kind "mlp": M members of the same shape, one per agent, or one shared
// by every agent whose input is the observation followed by the agent's one-hot id), or an
// entity network (kind "entity", framework/nn/entity_network.h), whose parts are BatchedMlps of
// the same M members. Greedy acting is the masked argmax of its output, whether the output is
// Q-values (dqn, vdn, qmix) or policy logits (iac, ippo, mappo, maddpg). The file is safetensors
// (a little-endian u64 header length, a JSON header, the raw tensors), which NumPy reads with a
// few lines and the `safetensors` package reads as it is.

#include <cstdint>
#include <filesystem>
#include <map>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace marl {

// A stack of fully connected layers with M members: the activation between layers, none after
// the last.
struct ExportedLayers {
  std::vector<int> widths;                  // input, hidden..., output
  std::vector<std::vector<float>> weights;  // per layer: [members, in, out], row-major
  std::vector<std::vector<float>> biases;   // per layer: [members, out]
};

// Where an entity network finds its inputs in the observation and how it combines its parts
// (the formulas of framework/nn/entity_network.h, which exported_forward repeats).
struct ExportedEntityLayout {
  std::vector<int> own_indices;     // observation entries of the agent's own features
  int max_count = 0;                // entity slots
  int feature_count = 0;            // features per slot
  std::vector<int> entity_indices;  // [max_count, feature_count]: observation entry of slot i's feature f
  int presence_feature = -1;        // the feature that says a slot is filled; -1: any nonzero feature
  int first_action = -1;            // action first_action + i addresses slot i; -1: none do
  int embed_dim = 0;
  std::string pooling = "mean_max"; // mean, max or mean_max
  int attention_layers = 0;
};

struct ExportedNetwork {
  std::string role;                 // "q_network" or "actor": what its outputs are
  int members = 1;                  // one per agent, or 1 shared
  bool agent_id_input = false;      // a shared member's input ends with (entity: its own features end with) the one-hot agent id
  std::string activation = "relu";  // of the hidden layers: relu, tanh, elu, leaky_relu (slope 0.01)
  // Kind "mlp": one part, "layers". Kind "entity": own_encoder, entity_encoder, attention{l}_qkv
  // and attention{l}_out per attention layer, fixed_head (when there are fixed actions),
  // value_input and value_rest (when entities address actions and the heads have hidden layers).
  std::map<std::string, ExportedLayers> parts;
  std::optional<ExportedEntityLayout> entity;  // set for kind "entity"

  std::string kind() const { return entity ? "entity" : "mlp"; }
  int output_width() const;  // one output per action
  // marl::Error naming what is inconsistent (sizes, member count, activation, indices).
  void check(int num_agents, int obs_dim, int num_actions) const;
  // "layers [206, 128, 128, 47]" or "entity (E = 64, mean_max, attention 0): own_encoder [6, 64], ...".
  std::string shape_text() const;
};

// The outputs [agents, out] of the network for one joint observation [agents, obs_dim]
// (double accumulation; the reference the NumPy forward pass is checked against).
std::vector<float> exported_forward(const ExportedNetwork& network, std::span<const float> observations, int agents);

// The legal argmax of each agent's row of `outputs` [agents, num_actions] (the first on ties).
std::vector<int> masked_argmax_rows(std::span<const float> outputs, std::span<const std::uint8_t> masks, int agents,
                                    int num_actions);

// Joint observations of greedy play with the learner's own actions, stored beside the weights so
// that a reader can check its forward pass against marl's (marlcpp.load_policy does).
struct PolicyProbe {
  int steps = 0;
  std::vector<float> observations;   // [steps, agents, obs_dim]
  std::vector<std::uint8_t> masks;   // [steps, agents, num_actions]
  std::vector<std::int32_t> actions; // [steps, agents]: the learner's greedy actions
  std::vector<float> outputs;        // [steps, agents, out]: exported_forward of the observations
};

// Writes the network, the probe and `metadata` (strings: algorithm, scenario, run, ...) as one
// safetensors file, atomically.
void write_policy_safetensors(const std::filesystem::path& path, const ExportedNetwork& network, int num_agents,
                              int obs_dim, const PolicyProbe& probe, const std::map<std::string, std::string>& metadata);

}  // namespace marl
