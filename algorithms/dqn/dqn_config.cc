#include "algorithms/dqn/dqn_config.h"

#include "algorithms/q_learning/q_learning_params.h"

namespace marl::algorithms {

const config::BoundSchema<DqnConfig>& dqn_parameters() {
  using C = DqnConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    bind_q_learning_params(s);
    bind_network_backend(s);
    return s;
  }();
  return bound;
}

const config::Schema& dqn_schema() {
  static const config::Schema schema = dqn_parameters().schema();
  return schema;
}

DqnConfig DqnConfig::from_params(const config::Params& p) {
  DqnConfig c = dqn_parameters().make(p);
  check_q_learning_params(c, p);
  check_network_backend(c, p);
  return c;
}

}  // namespace marl::algorithms
