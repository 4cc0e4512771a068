marl_add_test(marl_value_decomposition_tests SOURCES test_value_decomposition.cc LINK marl_torch)
# Training runs (seconds each): label "learning", which the sanitizer run leaves out.
marl_add_test(marl_value_decomposition_learning_tests SOURCES test_value_decomposition_learning.cc LABELS learning
  LINK marl_torch)
