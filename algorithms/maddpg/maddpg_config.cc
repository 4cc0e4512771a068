#include "algorithms/maddpg/maddpg_config.h"

#include "algorithms/iac/actor_critic_params.h"

namespace marl::algorithms {
const config::Schema& maddpg_schema() {
  using namespace config;
  static const Schema schema = [] {
    Schema specs = actor_critic_network_params();
    const Schema own = {
        param_real("tau", 0.01, "soft target update factor for actors and critics (Section V-A: 0.01)").above(0).at_most(1),
        param_real("temperature", 1.0, "Gumbel-Softmax temperature of the straight-through relaxed actions").above(0),
        param_real("logit_regularization", 1e-3, "weight of mean(logits^2) in the actor loss").at_least(0),
        param_int("batch_size", 256, "minibatch (Table V: 256)").range(1, 1 << 20),
        param_int("replay.capacity", 50000, "transitions kept").at_least(1),
        param_int("replay.warmup", 1000, "transitions stored before the first update").at_least(1),
        param_int("train_every", 1, "environment steps between update rounds").at_least(1),
        param_int("updates_per_step", 1, "gradient steps per update round").range(1, 1000),
        param_real("grad_clip_norm", 0.5, "clip each agent's actor and critic gradient to this L2 norm (0: off)")
            .at_least(0),
        param_string("target_actions", "sample",
                     "next actions of the target actors: \"sample\" (straight-through Gumbel samples, as MADDPG) or "
                     "\"greedy\" (masked argmax)")
            .one_of({"sample", "greedy"}),
        param_real("epsilon.start", 0.0, "extra uniform exploration over legal actions at the start").range(0, 1),
        param_real("epsilon.end", 0.0, "extra exploration at the end").range(0, 1),
        param_real("epsilon.duration", 1000, "episodes from start to end (linear)").above(0),
        param_string("device", "cpu", "where tensors live: cpu, cuda, auto").one_of({"cpu", "cuda", "auto"}),
    };
    specs.insert(specs.end(), own.begin(), own.end());
    return specs;
  }();
  return schema;
}

MaddpgConfig MaddpgConfig::from_params(const config::Params& p) {
  MaddpgConfig c;
  c.actor_hidden = layer_widths(p.get_int_list("actor.hidden"));
  c.critic_hidden = layer_widths(p.get_int_list("critic.hidden"));
  c.activation = nn::parse_activation(p.get_string("network.activation"));
  c.actor_learning_rate = p.get_real("actor.learning_rate");
  c.critic_learning_rate = p.get_real("critic.learning_rate");
  c.gamma = p.get_real("gamma");
  c.tau = p.get_real("tau");
  c.temperature = p.get_real("temperature");
  c.logit_regularization = p.get_real("logit_regularization");
  c.batch_size = static_cast<int>(p.get_int("batch_size"));
  c.capacity = static_cast<int>(p.get_int("replay.capacity"));
  c.warmup_transitions = static_cast<int>(p.get_int("replay.warmup"));
  c.train_every = static_cast<int>(p.get_int("train_every"));
  c.updates_per_step = static_cast<int>(p.get_int("updates_per_step"));
  c.grad_clip_norm = p.get_real("grad_clip_norm");
  c.target_sample = p.get_string("target_actions") == "sample";
  c.epsilon.kind = Schedule::Kind::Linear;
  c.epsilon.start = p.get_real("epsilon.start");
  c.epsilon.end = p.get_real("epsilon.end");
  c.epsilon.duration = p.get_real("epsilon.duration");
  if (c.warmup_transitions > c.capacity) p.fail("replay.warmup", "must not exceed replay.capacity");
  c.device = p.get_string("device");
  return c;
}

}  // namespace marl::algorithms
