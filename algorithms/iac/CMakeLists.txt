marl_add_component(marl_algorithm_iac TORCH SOURCES iac_config.cc iac_learner.cc)
