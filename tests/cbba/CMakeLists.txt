set(cbba_test_sources test_cbba.cc test_planner.cc test_task_allocation.cc)
if(NOT "uavbs" IN_LIST MARL_EXCLUDE AND NOT "planner" IN_LIST MARL_EXCLUDE
   AND EXISTS ${PROJECT_SOURCE_DIR}/scenarios/uavbs/uavbs_env.h)
  list(APPEND cbba_test_sources test_uavbs_baselines.cc)
endif()
marl_add_test(marl_cbba_tests SOURCES ${cbba_test_sources})
