marl_add_component(marl_algorithm_ppo TORCH SOURCES ppo_config.cc ppo_learner.cc)
