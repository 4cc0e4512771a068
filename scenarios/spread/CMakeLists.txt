marl_add_component(marl_scenario_spread CORE SOURCES spread.cc)
