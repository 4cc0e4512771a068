#include "algorithms/iac/iac_config.h"

#include "algorithms/iac/actor_critic_params.h"

namespace marl::algorithms {
const config::Schema& iac_schema() {
  using namespace config;
  static const Schema schema = [] {
    Schema specs = actor_critic_network_params();
    const Schema own = {
        param_string("returns", "episode",
                     "return estimate: \"episode\" (Monte-Carlo to the end of the collected segment, bootstrapped "
                     "from V when the horizon or update_every cut it) or \"nstep\"")
            .one_of({"episode", "nstep"}),
        param_int("n_steps", 5, "n of the n-step returns").range(1, 100000),
        param_int("update_every", 0, "environment steps between on-policy updates (0: once per episode)").at_least(0),
        param_real("entropy_coef", 0.01, "entropy bonus weight (entropy of the masked policy)").at_least(0),
        param_real("value_coef", 0.5, "critic loss weight (the critic has its own optimiser; this scales its loss)")
            .above(0),
        param_bool("normalize_advantage", false, "standardise each agent's advantages within an update"),
        param_real("grad_clip_norm", 10.0, "clip each agent's actor and critic gradient to this L2 norm (0: off)")
            .at_least(0),
        param_string("device", "cpu", "where tensors live: cpu, cuda, auto").one_of({"cpu", "cuda", "auto"}),
    };
    specs.insert(specs.end(), own.begin(), own.end());
    return specs;
  }();
  return schema;
}

IacConfig IacConfig::from_params(const config::Params& p) {
  IacConfig c;
  c.actor_hidden = layer_widths(p.get_int_list("actor.hidden"));
  c.critic_hidden = layer_widths(p.get_int_list("critic.hidden"));
  c.activation = nn::parse_activation(p.get_string("network.activation"));
  c.actor_learning_rate = p.get_real("actor.learning_rate");
  c.critic_learning_rate = p.get_real("critic.learning_rate");
  c.gamma = p.get_real("gamma");
  c.returns = p.get_string("returns") == "nstep" ? ReturnKind::NStep : ReturnKind::Episode;
  c.n_steps = static_cast<int>(p.get_int("n_steps"));
  c.update_every = static_cast<int>(p.get_int("update_every"));
  c.entropy_coef = p.get_real("entropy_coef");
  c.value_coef = p.get_real("value_coef");
  c.normalize_advantage = p.get_bool("normalize_advantage");
  c.grad_clip_norm = p.get_real("grad_clip_norm");
  c.device = p.get_string("device");
  return c;
}

}  // namespace marl::algorithms
