marl_add_component(marl_scenario_cartpole CORE SOURCES cartpole.cc)
