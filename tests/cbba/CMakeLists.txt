marl_add_test(marl_cbba_tests SOURCES test_cbba.cc test_planner.cc test_task_allocation.cc)
