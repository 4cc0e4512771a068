marl_add_component(marl_algorithm_dqn TORCH SOURCES dqn_config.cc dqn_learner.cc)
