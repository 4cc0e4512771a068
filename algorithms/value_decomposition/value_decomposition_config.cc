#include "algorithms/value_decomposition/value_decomposition_config.h"

#include "algorithms/q_learning/q_learning_params.h"

namespace marl::algorithms {
namespace {

config::BoundSchema<ValueDecompositionConfig> value_decomposition_schema(MixerKind mixer) {
  using C = ValueDecompositionConfig;
  config::BoundSchema<C> s;
  s.bind_choice("team_reward", &C::team_reward, {{"sum", TeamReward::Sum}, {"mean", TeamReward::Mean}},
                "how the agents' rewards become the one team reward the mixed value is trained on: their sum or their "
                "mean");
  if (mixer == MixerKind::Qmix) {
    s.bind("mixer.embed_dim", &C::mixing_embed, "width of QMIX's mixing layer (Rashid et al.: 32)").range(1, 65536);
    s.bind("mixer.hypernet_hidden", &C::hypernet_hidden,
           "hidden width of the hypernetworks that produce the mixing weights from the state (Rashid et al.: 64; 0: "
           "one linear layer each)")
        .range(0, 65536);
  }
  QLearningParamsOptions options;
  options.priority_modes = false;
  options.batch_help = "minibatch of joint transitions";
  options.clip_help = "clip the gradient of every network (agents and mixer together) to this L2 norm (0: no clipping)";
  options.share_help = "one Q-network for all agents with a one-hot agent id input (default: one network per agent)";
  bind_q_learning_params(s, options);
  // QMIX's mixer (hypernetworks of the state) runs on libtorch only.
  if (mixer == MixerKind::Vdn) bind_network_backend(s);
  return s;
}

}  // namespace

const config::BoundSchema<ValueDecompositionConfig>& vdn_parameters() {
  static const config::BoundSchema<ValueDecompositionConfig> bound = value_decomposition_schema(MixerKind::Vdn);
  return bound;
}

const config::BoundSchema<ValueDecompositionConfig>& qmix_parameters() {
  static const config::BoundSchema<ValueDecompositionConfig> bound = value_decomposition_schema(MixerKind::Qmix);
  return bound;
}

const config::Schema& vdn_schema() {
  static const config::Schema schema = vdn_parameters().schema();
  return schema;
}

const config::Schema& qmix_schema() {
  static const config::Schema schema = qmix_parameters().schema();
  return schema;
}

ValueDecompositionConfig ValueDecompositionConfig::from_params(const config::Params& params, MixerKind mixer) {
  ValueDecompositionConfig c = (mixer == MixerKind::Qmix ? qmix_parameters() : vdn_parameters()).make(params);
  c.mixer = mixer;
  check_q_learning_params(c, params);
  check_network_backend(c, params);
  return c;
}

}  // namespace marl::algorithms
