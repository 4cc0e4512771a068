marl_add_test(marl_spread_tests SOURCES test_spread.cc)
