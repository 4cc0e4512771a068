#include "algorithms/actor_critic/actor_critic_networks.h"

#include "framework/core/rng.h"

namespace marl::algorithms::ac {

ActorCriticOptions actor_critic_options(const ActorCriticShapes& shapes, std::uint64_t learner_seed) {
  ActorCriticOptions options;
  options.actor.mlp.members = shapes.members;
  options.actor.mlp.shape = {shapes.actor_input_dim, shapes.actor_hidden, shapes.num_actions};
  options.actor.mlp.activation = shapes.activation;
  options.actor.mlp.seed = derive_seed(learner_seed, 1);
  options.actor.shared = shapes.shared;
  options.actor.entity = shapes.actor_network;
  options.critic = options.actor.mlp;
  options.critic.shape = {shapes.critic_input_dim, shapes.critic_hidden, 1};
  options.critic.seed = derive_seed(learner_seed, 3);
  return options;
}

ActorCritic make_actor_critic(const EnvSpec& spec, const ActorCriticOptions& options, double actor_learning_rate,
                              double critic_learning_rate, const torch::Device& device, bool with_targets) {
  ActorCritic networks;
  if (with_targets) {
    nn::make_online_and_target(spec, options.actor, device, networks.actor, networks.target_actor);
    nn::make_online_and_target(options.critic, device, networks.critic, networks.target_critic);
  } else {
    networks.actor = nn::AgentNetwork(spec, options.actor);
    networks.critic = nn::BatchedMlp(options.critic);
    networks.actor->to(device);
    networks.critic->to(device);
  }
  networks.actor_optimizer = std::make_unique<torch::optim::Adam>(networks.actor->parameters(),
                                                                  torch::optim::AdamOptions(actor_learning_rate));
  networks.critic_optimizer = std::make_unique<torch::optim::Adam>(networks.critic->parameters(),
                                                                   torch::optim::AdamOptions(critic_learning_rate));
  return networks;
}

void copy_trained_actor(const ActorCritic& trained, ActorCritic& copy) {
  nn::load_module_bytes(*copy.actor, nn::save_module_bytes(*trained.actor));
  if (trained.target_actor && copy.target_actor)
    nn::load_module_bytes(*copy.target_actor, nn::save_module_bytes(*trained.target_actor));
}

}  // namespace marl::algorithms::ac
