# The actor-critic kit: what iac, ppo and maddpg share (README.md). Registers no algorithm.
marl_add_component(marl_kit_actor_critic TORCH SOURCES actor_critic_networks.cc)
