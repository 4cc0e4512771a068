#pragma once
// The network an agent acts with, whichever kind network.kind chose (network_kind.h): a
// BatchedMlp over the whole observation, or an EntityNetwork over the scenario's entities. The
// learners hold AgentNetworks, so that acting, updates, target copies, clipping and checkpoints
// are written once for both kinds; what only one kind has (the native backend) asks for mlp()
// and says so when it is absent.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <optional>
#include <string>

#include "framework/core/env.h"
#include "framework/core/learner.h"
#include "framework/core/policy_export.h"
#include "framework/nn/entity_network.h"
#include "framework/nn/network_kind.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {

struct AgentNetworkOptions {
  // The MLP (network.kind = "mlp"); for the entity network its members, hidden widths (the
  // heads'), activation and seed serve the entity network's parts.
  BatchedMlpOptions mlp;
  bool shared = false;  // one member for all agents, the one-hot agent id in its input
  EntityNetworkSettings entity;
};

class AgentNetwork {
 public:
  AgentNetwork() = default;
  AgentNetwork(const EnvSpec& spec, const AgentNetworkOptions& options);

  // [agents, batch, obs_dim] -> [agents, batch, outputs] (agent_network_forward for the MLP).
  torch::Tensor forward(const torch::Tensor& observations);

  NetworkKind kind() const { return entity_ ? NetworkKind::kEntity : NetworkKind::kMlp; }
  explicit operator bool() const { return static_cast<bool>(mlp_) || static_cast<bool>(entity_); }  // built
  // The MLP, or nullptr for an entity network (and the other way round).
  // (A handle to shared modules, as torch's ModuleHolder: const does not make the module const.)
  BatchedMlpImpl* mlp() const { return mlp_ ? mlp_.ptr().get() : nullptr; }
  EntityNetworkImpl* entity() const { return entity_ ? entity_.ptr().get() : nullptr; }
  // The mlp, or marl::Error saying that `what` needs network.kind = "mlp".
  BatchedMlpImpl& require_mlp(const std::string& what) const;

  torch::nn::Module& module() const;
  torch::nn::Module& operator*() const { return module(); }
  torch::nn::Module* operator->() const { return &module(); }
  int members() const;

  // One agent's forward pass on one sample (Learner::inference_cost) and the shape's text.
  std::int64_t inference_flops() const;
  std::string shape_text() const;

 private:
  BatchedMlp mlp_{nullptr};
  EntityNetwork entity_{nullptr};
  bool shared_ = false;
};

// What `agents` agents acting once each through `network` cost (Learner::inference_cost),
// named "<role> <members> x <shape>".
InferenceCost agent_network_cost(const AgentNetwork& network, int agents, const std::string& role);
// The network as `marl export` writes it, `role` naming its outputs ("q_network", "actor"): kind
// "mlp" or "entity" as the network is.
ExportedNetwork export_agent_network(const AgentNetwork& network, const std::string& role, bool shared);

// marl::Error, saying what differs, unless `network` (built for `trained`) reads the
// observations and writes the actions of `other`: for the MLP the same sizes; for the entity
// network the same agents, own features, entity features and fixed actions, any number of
// entity slots.
void check_network_takes(const AgentNetwork& network, const EnvSpec& trained, const EnvSpec& other);

// The online network and its target copy, as make_online_and_target for the MLP.
void make_online_and_target(const EnvSpec& spec, const AgentNetworkOptions& options, const torch::Device& device,
                            AgentNetwork& online, AgentNetwork& target);

}  // namespace marl::nn
