# The full-information baselines fitted to uavbs: adapters of the generic cbba and planner
# (algorithms/cbba, algorithms/planner), registered for scenario "uavbs". Each is built when
# its algorithm is.
set(baseline_sources region_snr_table.cc)
if(NOT "cbba" IN_LIST MARL_EXCLUDE)
  list(APPEND baseline_sources cbba_on_uavbs.cc)
endif()
if(NOT "planner" IN_LIST MARL_EXCLUDE)
  list(APPEND baseline_sources planner_on_uavbs.cc)
endif()
marl_add_component(marl_scenario_uavbs_baselines SOURCES ${baseline_sources} DEPENDS marl_scenario_uavbs)
