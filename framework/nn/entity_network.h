#pragma once
// The entity network: a network over a set of entities that scores each entity-addressed action
// from the entity it addresses, as HPN (Hao et al., ICLR 2023) and UPDeT (Hu et al., ICLR 2021)
// bind actions to entities. For one agent's observation (framework/core/env.h, EntitySet):
//
//   own      = act(W_own [own features, one-hot agent id])               the agent's encoding, E wide
//   h_i      = act(W_ent x_i)                                             every entity, the same weights
//   h_i     += act(W_out attention(h)_i)                                  optional, masked self-attention
//   summary  = [masked mean_i h_i, masked max_i h_i]                      over present entities only
//   Q_fixed  = MLP_fixed([own, summary])                                  the fixed actions (uavbs: moves)
//   Q_i      = MLP_value([own, summary, h_i])                             action first_action + i
//
// Permuting the entity slots permutes the Q_i and leaves Q_fixed unchanged; an empty slot
// (padding: presence 0) changes no output but its own Q_i, which the scenario masks; and the
// number of weights does not depend on max_count, so one network takes any number of entities.
// Every layer is a BatchedMlp with one member per agent (or one shared member), so the agents'
// networks are evaluated together and learners clip, copy and save them as they do their MLPs.
//
// A torch header: include it only from torch translation units.

#include <torch/torch.h>

#include <cstdint>
#include <vector>

#include "framework/core/env.h"
#include "framework/core/policy_export.h"
#include "framework/nn/network_kind.h"
#include "framework/nn/torch_modules.h"

namespace marl::nn {

struct EntityNetworkOptions {
  int agents = 1;          // agents whose observations arrive as [agents, batch, obs_dim]
  bool shared = false;     // one member for every agent, the one-hot agent id among its own features
  int obs_dim = 1;
  int num_actions = 1;     // outputs: the fixed actions and, from first_action, one per entity slot
  EntitySet entities;      // the scenario's declaration (checked by the constructor)
  std::vector<int> hidden{64, 64};  // hidden widths of the two heads
  Activation activation = Activation::kRelu;
  EntityNetworkSettings settings;
  std::uint64_t seed = 0;

  // From the scenario's spec; marl::Error when it declares no usable entity set.
  static EntityNetworkOptions for_spec(const EnvSpec& spec, bool shared, std::vector<int> hidden, Activation activation,
                                       EntityNetworkSettings settings, std::uint64_t seed);
  int members() const { return shared ? 1 : agents; }
  int fixed_actions() const { return num_actions - (entities.addresses_actions() ? entities.max_count : 0); }
};

class EntityNetworkImpl : public torch::nn::Cloneable<EntityNetworkImpl> {
 public:
  explicit EntityNetworkImpl(EntityNetworkOptions options);

  // [agents, batch, obs_dim] -> [agents, batch, num_actions].
  torch::Tensor forward(const torch::Tensor& observations);
  // Which slots hold an entity, [agents, batch, max_count] bool (EntitySet::presence_feature).
  torch::Tensor presence(const torch::Tensor& observations) const;

  void reset() override;
  const EntityNetworkOptions& options() const { return options_; }
  int members() const { return options_.members(); }
  // One forward pass of one agent on one sample, counted as mlp_inference_flops counts an MLP
  // (every layer, for each of `entity_count` entities where it runs per entity), plus the
  // attention's score and mix products (2 * K * K * E each).
  std::int64_t inference_flops(int entity_count) const;
  // "entity(E=64, mean_max, attention 1; own 6-64, entity 3-64, fixed 192-64-64-7, value 256-64-64-1)".
  std::string shape_text() const;

  void pretty_print(std::ostream& stream) const override;
  // Its parts and layout as plain weights (framework/core/policy_export.h, kind "entity").
  ExportedNetwork export_weights(const std::string& role) const;

 private:
  torch::Tensor attend(std::size_t layer, const torch::Tensor& encodings, const torch::Tensor& present);

  EntityNetworkOptions options_;
  std::vector<int> own_indices_;
  // The observation entries gathered: not buffers, so that the saved weights hold nothing that
  // depends on max_count and load into a network for another number of slots.
  torch::Tensor own_index_, entity_index_;
  BatchedMlp own_encoder_{nullptr}, entity_encoder_{nullptr}, fixed_head_{nullptr};
  // The value head of the entity actions: its first layer over [summary, h_i], then the rest.
  BatchedMlp value_input_{nullptr}, value_rest_{nullptr};
  std::vector<BatchedMlp> attention_inputs_, attention_outputs_;  // per layer: E -> 3E (q, k, v), E -> E
};
TORCH_MODULE(EntityNetwork);

}  // namespace marl::nn
