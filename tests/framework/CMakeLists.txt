marl_add_test(marl_framework_tests SOURCES
  test_config.cc test_archive.cc test_registry.cc test_trainer.cc test_check_env.cc test_cli.cc
  test_tensorboard.cc test_statistics.cc test_sweep.cc test_presets.cc)
target_compile_definitions(marl_framework_tests PRIVATE
  MARL_EXAMPLE_PLUGIN_PATH="$<TARGET_FILE:marl_example_corridor>"
  MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>"
  MARL_LIBRARY_PATH="$<TARGET_FILE:marl>")
add_dependencies(marl_framework_tests marl_example_corridor marl_cli)
