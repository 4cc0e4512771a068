marl_add_test(marl_ppo_tests SOURCES test_ppo.cc LINK marl_torch)
# Training runs (seconds each): label "learning", which the sanitizer run leaves out.
marl_add_test(marl_ppo_learning_tests SOURCES test_ppo_learning.cc LABELS learning LINK marl_torch)
