#include "algorithms/maddpg/maddpg_config.h"


namespace marl::algorithms {

const config::BoundSchema<MaddpgConfig>& maddpg_parameters() {
  using C = MaddpgConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    bind_actor_critic_network_params(s);
    s.bind("tau", &C::tau, "soft target update factor for actors and critics (Section V-A: 0.01)").above(0).at_most(1);
    s.bind("temperature", &C::temperature, "Gumbel-Softmax temperature of the straight-through relaxed actions")
        .above(0);
    s.bind("logit_regularization", &C::logit_regularization, "weight of mean(logits^2) in the actor loss").at_least(0);
    s.bind("batch_size", &C::batch_size, "minibatch (Table V: 256, the uavbs presets')").range(1, 1 << 20);
    s.bind("replay.capacity", &C::capacity, "transitions kept").at_least(1);
    s.bind("replay.warmup", &C::warmup_transitions, "transitions stored before the first update").at_least(1);
    s.bind("train_every", &C::train_every, "environment steps between update rounds").at_least(1);
    s.bind("updates_per_step", &C::updates_per_step, "gradient steps per update round").range(1, 1000);
    s.bind("grad_clip_norm", &C::grad_clip_norm, "clip each agent's actor and critic gradient to this L2 norm (0: off)")
        .at_least(0);
    s.bind_choice("target_actions", &C::target_sample, {{"sample", true}, {"greedy", false}},
                  "next actions of the target actors: \"sample\" (straight-through Gumbel samples, as MADDPG) or "
                  "\"greedy\" (masked argmax)");
    s.bind("epsilon.start", [](C& c) -> auto& { return c.epsilon.start; },
           "extra uniform exploration over legal actions at the start")
        .range(0, 1);
    s.bind("epsilon.end", [](C& c) -> auto& { return c.epsilon.end; }, "extra exploration at the end").range(0, 1);
    s.bind("epsilon.duration", [](C& c) -> auto& { return c.epsilon.duration; }, "episodes from start to end (linear)")
        .above(0);
    s.bind("device", &C::device, "where tensors live: cpu, cuda, auto").one_of({"cpu", "cuda", "auto"});
    return s;
  }();
  return bound;
}

const config::Schema& maddpg_schema() {
  static const config::Schema schema = maddpg_parameters().schema();
  return schema;
}

MaddpgConfig MaddpgConfig::from_params(const config::Params& p) {
  MaddpgConfig c = maddpg_parameters().make(p);
  if (c.warmup_transitions > c.capacity) p.fail("replay.warmup", "must not exceed replay.capacity");
  return c;
}

}  // namespace marl::algorithms
