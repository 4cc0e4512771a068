#pragma once
// A trained learner's acting network as plain weights: what `marl export` writes and the Python
// package's load_policy runs in NumPy (python/marlcpp/policy.py), without libtorch.
//
// Every network learner here acts through one BatchedMlp (framework/nn/torch_modules.h): M
// members of the same shape, one per agent, or one shared by every agent whose input is the
// observation followed by the agent's one-hot id. Greedy acting is the masked argmax of its
// output, whether the output is Q-values (dqn, vdn, qmix) or policy logits (iac, ippo, mappo,
// maddpg). The file is safetensors (a little-endian u64 header length, a JSON header, the raw
// tensors), which NumPy reads with a few lines and the `safetensors` package reads as it is.

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

namespace marl {

struct ExportedNetwork {
  std::string role;                 // "q_network" or "actor": what its outputs are
  int members = 1;                  // one per agent, or 1 shared
  bool agent_id_input = false;      // a shared member's input ends with the one-hot agent id
  std::vector<int> widths;          // input, hidden..., output
  std::string activation = "relu";  // of the hidden layers: relu, tanh, elu, leaky_relu (slope 0.01)
  std::vector<std::vector<float>> weights;  // per layer: [members, in, out], row-major
  std::vector<std::vector<float>> biases;   // per layer: [members, out]

  // marl::Error naming what is inconsistent (sizes, member count, activation).
  void check(int num_agents, int obs_dim, int num_actions) const;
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
