marl_add_test(marl_replay_tests SOURCES test_replay.cc)
