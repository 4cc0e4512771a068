marl_add_test(marl_actor_critic_tests SOURCES test_ac_units.cc LINK marl_torch)
# Training runs (seconds to minutes each): label "learning", which the sanitizer run leaves out.
marl_add_test(marl_actor_critic_learning_tests SOURCES test_ac_learning.cc LABELS learning LINK marl_torch)
# Numerical guards of iac and maddpg (the poisoned test scenario of tests/dqn) and inference cost.
marl_add_test(marl_actor_critic_guard_tests SOURCES test_ac_numerical_guards.cc LINK marl_torch)
