#include "algorithms/iac/iac_config.h"


namespace marl::algorithms {

const config::BoundSchema<IacConfig>& iac_parameters() {
  using C = IacConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    bind_actor_critic_network_params(s);
    s.bind_choice("returns", &C::returns, {{"episode", ReturnKind::Episode}, {"nstep", ReturnKind::NStep}},
                  "return estimate: \"episode\" (Monte-Carlo to the end of the collected segment, bootstrapped from V "
                  "when the horizon or update_every cut it) or \"nstep\"");
    s.bind("n_steps", &C::n_steps, "n of the n-step returns").range(1, 100000);
    s.bind("update_every", &C::update_every, "environment steps between on-policy updates (0: once per episode)")
        .at_least(0);
    s.bind("entropy_coef", &C::entropy_coef, "entropy bonus weight (entropy of the masked policy)").at_least(0);
    s.bind("value_coef", &C::value_coef, "critic loss weight (the critic has its own optimiser; this scales its loss)")
        .above(0);
    s.bind("normalize_advantage", &C::normalize_advantage, "standardise each agent's advantages within an update");
    s.bind("grad_clip_norm", &C::grad_clip_norm, "clip each agent's actor and critic gradient to this L2 norm (0: off)")
        .at_least(0);
    s.bind("device", &C::device, "where tensors live: cpu, cuda, auto").one_of({"cpu", "cuda", "auto"});
    return s;
  }();
  return bound;
}

const config::Schema& iac_schema() {
  static const config::Schema schema = iac_parameters().schema();
  return schema;
}

IacConfig IacConfig::from_params(const config::Params& p) { return iac_parameters().make(p); }

}  // namespace marl::algorithms
