# The uavbs adapter is built only when the uavbs scenario and the planner (its uavbs helpers) are.
set(cbba_sources cbba.cc cbba_learner.cc)
if(NOT "uavbs" IN_LIST MARL_EXCLUDE AND NOT "planner" IN_LIST MARL_EXCLUDE
   AND EXISTS ${PROJECT_SOURCE_DIR}/scenarios/uavbs/uavbs_env.h)
  list(APPEND cbba_sources cbba_uavbs.cc)
  set(cbba_with_uavbs ON)
endif()
marl_add_component(marl_algorithm_cbba SOURCES ${cbba_sources})
if(cbba_with_uavbs)
  target_compile_definitions(marl_algorithm_cbba PRIVATE MARL_WITH_UAVBS=1)
endif()
