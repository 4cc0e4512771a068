marl_add_component(marl_algorithm_cbba SOURCES cbba.cc cbba_learner.cc)
