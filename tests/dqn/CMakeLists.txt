marl_add_test(marl_dqn_tests SOURCES test_dqn_targets.cc LINK marl_torch)
# Training runs (seconds to minutes each): label "learning", which the sanitizer run leaves out.
marl_add_test(marl_dqn_learning_tests SOURCES test_dqn_learning.cc LABELS learning LINK marl_torch)
# Numerical guards (a poisoned test scenario; `marl train`'s exit status) and inference cost.
marl_add_test(marl_dqn_guard_tests SOURCES test_numerical_guards.cc LINK marl_torch)
target_compile_definitions(marl_dqn_guard_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_dqn_guard_tests marl_cli)
