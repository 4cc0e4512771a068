#include "algorithms/dqn/dqn_config.h"

#include <fmt/format.h>

#include "algorithms/dqn/q_learning_params.h"

namespace marl::algorithms {

const config::BoundSchema<DqnConfig>& dqn_parameters() {
  using C = DqnConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    bind_q_learning_params(s);
    s.bind_choice("network.backend", &C::backend, {{"torch", NetworkBackend::Torch}, {"native", NetworkBackend::Native}},
                  "who computes acting and updates: \"torch\" (libtorch, any device) or \"native\" (direct BLAS calls "
                  "with a hand-written backward pass, CPU only; the same network, parameters and checkpoints)");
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
  if (c.backend == NetworkBackend::Native && c.device != "cpu")
    p.fail("network.backend", fmt::format("\"native\" computes on the CPU; it needs device = \"cpu\" (got \"{}\")", c.device));
  return c;
}

}  // namespace marl::algorithms
