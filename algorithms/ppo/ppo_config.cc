#include "algorithms/ppo/ppo_config.h"

namespace marl::algorithms {

const config::BoundSchema<PpoConfig>& ppo_parameters() {
  using C = PpoConfig;
  static const config::BoundSchema<C> bound = [] {
    config::BoundSchema<C> s;
    s.bind("actor.hidden", &C::actor_hidden, "actor hidden widths (MAPPO: 64, 64)").at_least(1);
    s.bind("critic.hidden", &C::critic_hidden, "critic hidden widths (MAPPO: 64, 64)").at_least(1);
    s.bind_choice("network.activation", &C::activation, nn::activation_choices(), "hidden activation");
    s.bind("network.share_parameters", &C::share_parameters,
           "one actor and one critic for all agents, each input with a one-hot agent id (default: one of each per agent)");
    nn::bind_network_kind_params(s, &C::actor_network);
    s.bind("actor.learning_rate", &C::actor_learning_rate, "actor Adam learning rate").above(0).at_most(1);
    s.bind("critic.learning_rate", &C::critic_learning_rate, "critic Adam learning rate").above(0).at_most(1);
    s.bind("gamma", &C::gamma, "discount factor").range(0, 1);
    s.bind("gae_lambda", &C::gae_lambda, "lambda of generalised advantage estimation (1: Monte-Carlo, 0: one-step TD)")
        .range(0, 1);
    s.bind("num_envs", &C::num_envs,
           "environment copies whose episodes are collected in lockstep: one update per round of num_envs episodes")
        .range(1, 4096);
    s.bind("epochs", &C::epochs, "passes over each rollout").range(1, 1000);
    s.bind("minibatches", &C::minibatches, "minibatches per epoch (each a random share of the rollout's steps)")
        .range(1, 1 << 20);
    s.bind("clip", &C::clip, "clip of the probability ratio in the surrogate objective (epsilon)").above(0).at_most(1);
    s.bind("value_clip", &C::value_clip, "clip of the value change per update, as the ratio's (0: no value clipping)")
        .at_least(0);
    s.bind("value_normalization", &C::value_normalization,
           "train the critic on returns standardised by their running mean and variance (MAPPO's value normalisation)");
    s.bind_choice("value_loss", &C::value_loss, {{"mse", ValueLoss::Mse}, {"huber", ValueLoss::Huber}},
                  "critic loss: squared error or Huber");
    s.bind("huber_delta", &C::huber_delta, "Huber threshold of the value loss (MAPPO: 10)").above(0);
    s.bind("entropy_coef", &C::entropy_coef, "entropy bonus weight (entropy of the masked policy)").at_least(0);
    s.bind("normalize_advantage", &C::normalize_advantage, "standardise the advantages over the whole rollout");
    s.bind("grad_clip_norm", &C::grad_clip_norm, "clip each agent's actor and critic gradient to this L2 norm (0: off)")
        .at_least(0);
    s.bind("device", &C::device, "where tensors live: cpu, cuda, auto").one_of({"cpu", "cuda", "auto"});
    return s;
  }();
  return bound;
}

const config::Schema& ippo_schema() {
  static const config::Schema schema = ppo_parameters().schema();
  return schema;
}

const config::Schema& mappo_schema() { return ippo_schema(); }

PpoConfig PpoConfig::from_params(const config::Params& params, CriticInput critic_input) {
  PpoConfig c = ppo_parameters().make(params);
  c.critic_input = critic_input;
  return c;
}

}  // namespace marl::algorithms
