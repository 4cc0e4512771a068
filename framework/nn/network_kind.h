#pragma once
// Which network an agent acts with, without torch: the plain MLP over the whole observation, or
// the entity network (entity_network.h), which encodes every entity of the scenario's declared
// EntitySet (framework/core/env.h) with the same weights. Learners bind the keys with
// bind_network_kind_params, so that every learner spells them alike:
//
//   network.kind = "mlp" | "entity"
//   network.entity.embed_dim, network.entity.pooling, network.entity.attention_layers

#include <cstdint>
#include <string>
#include <type_traits>

#include "framework/config/bound_schema.h"
#include "framework/core/env.h"
#include "framework/core/error.h"
#include "framework/nn/mlp_shape.h"

namespace marl::nn {

enum class NetworkKind { kMlp, kEntity };
// How the entity network summarises its entities for the fixed actions and for each entity's
// value: masked mean, masked max, or both side by side.
enum class EntityPooling { kMean, kMax, kMeanMax };

struct EntityNetworkSettings {
  NetworkKind kind = NetworkKind::kMlp;  // network.kind
  int embed_dim = 64;                    // network.entity.embed_dim: width of every entity's encoding
  EntityPooling pooling = EntityPooling::kMeanMax;  // network.entity.pooling
  int attention_layers = 0;              // network.entity.attention_layers: masked self-attention over entities

  int pooled_width() const { return pooling == EntityPooling::kMeanMax ? 2 * embed_dim : embed_dim; }
};

inline std::string_view network_kind_name(NetworkKind kind) { return kind == NetworkKind::kMlp ? "mlp" : "entity"; }
inline std::string_view entity_pooling_name(EntityPooling pooling) {
  return pooling == EntityPooling::kMean ? "mean" : pooling == EntityPooling::kMax ? "max" : "mean_max";
}

// The keys of EntityNetworkSettings, bound to `member` of the learner's config.
// `member` may belong to a base of Config (QLearningConfig's, for dqn's DqnConfig).
template <typename Config, typename Owner>
void bind_network_kind_params(config::BoundSchema<Config>& s, EntityNetworkSettings Owner::*member) {
  static_assert(std::is_base_of_v<Owner, Config>, "the member must belong to Config or a base of it");
  s.bind_choice("network.kind", [member](Config& c) -> auto& { return (c.*member).kind; },
                {{"mlp", NetworkKind::kMlp}, {"entity", NetworkKind::kEntity}},
                "\"mlp\": one MLP over the whole observation; \"entity\": every entity the scenario declares "
                "(EnvSpec::entities, e.g. uavbs's users) encoded by the same weights, each entity-addressed action "
                "valued from its entity (any number of entities, permutation-equivariant)");
  s.bind("network.entity.embed_dim", [member](Config& c) -> auto& { return (c.*member).embed_dim; },
         "network.kind = \"entity\": width of each entity's and the agent's encoding")
      .range(1, 4096);
  s.bind_choice("network.entity.pooling", [member](Config& c) -> auto& { return (c.*member).pooling; },
                {{"mean", EntityPooling::kMean}, {"max", EntityPooling::kMax}, {"mean_max", EntityPooling::kMeanMax}},
                "network.kind = \"entity\": the summary of the entities (masked mean, max, or both)");
  s.bind("network.entity.attention_layers", [member](Config& c) -> auto& { return (c.*member).attention_layers; },
         "network.kind = \"entity\": masked self-attention layers over the entities before pooling (0: none)")
      .range(0, 8);
}

// marl::Error when `spec` cannot be read by the entity network: no entity set, or an
// inconsistent one (entity_set_problems). `key` names the setting that asked for it.
inline void check_entity_network_fits(const EnvSpec& spec, const std::string& key = "network.kind") {
  if (!spec.entities)
    throw Error(key + " = \"entity\": scenario '" + spec.name +
                "' declares no entities (EnvSpec::entities); use \"mlp\", or a scenario that declares them (uavbs, "
                "task_allocation)");
  const auto problems = entity_set_problems(spec);
  if (!problems.empty()) throw Error(key + " = \"entity\": " + problems.front());
}

}  // namespace marl::nn
