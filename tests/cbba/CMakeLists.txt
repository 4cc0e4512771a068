marl_add_test(marl_cbba_tests SOURCES test_cbba.cc test_cbba_learner.cc)
