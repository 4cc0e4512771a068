marl_add_test(marl_uavbs_physics_tests SOURCES test_uavbs_physics.cc)
marl_add_test(marl_uavbs_env_tests SOURCES test_uavbs_env.cc test_uavbs_cli.cc alloc_counter.cc)
target_compile_definitions(marl_uavbs_env_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_uavbs_env_tests marl_cli)
