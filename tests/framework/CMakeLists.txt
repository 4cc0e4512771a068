marl_add_test(marl_framework_tests SOURCES
  test_config.cc test_archive.cc test_registry.cc test_trainer.cc test_check_env.cc test_cli.cc
  test_tensorboard.cc test_statistics.cc test_sweep.cc test_presets.cc test_parser_regressions.cc
  test_conformance.cc test_population.cc test_batched_env.cc test_policy_export.cc test_plugin_runs.cc
  test_entity_learners.cc)
target_compile_definitions(marl_framework_tests PRIVATE
  MARL_EXAMPLE_PLUGIN_PATH="$<TARGET_FILE:marl_example_corridor>"
  MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>"
  MARL_LIBRARY_PATH="$<TARGET_FILE:marl>")
add_dependencies(marl_framework_tests marl_example_corridor marl_cli)

# Fault injection: `marl train` SIGKILLed at seeded points and resumed (docs/reliability.md).
marl_add_test(marl_fault_injection_tests SOURCES test_fault_injection.cc)
target_compile_definitions(marl_fault_injection_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_fault_injection_tests marl_cli)

# Inference cost (Table VIII): summary.json "inference", the results store and the report.
marl_add_test(marl_report_inference_tests SOURCES test_report_inference.cc)

# `marl report --aggregate`: the statistics on values worked by hand, the normalisation, the tables.
marl_add_test(marl_aggregate_tests SOURCES test_aggregates.cc)
target_compile_definitions(marl_aggregate_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_aggregate_tests marl_cli)

# Sweeps across MPI ranks against the local pool (mpirun -np 2; skipped without mpirun).
# Labelled "mpi", not "unit": scripts/sanitize.sh runs the unit tests under LeakSanitizer, and
# tests/sanitizer/ has no suppressions for OpenMPI, which the ranks would run under it.
marl_add_test(marl_sweep_mpi_tests SOURCES test_sweep_mpi.cc LABELS mpi)
target_compile_definitions(marl_sweep_mpi_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_sweep_mpi_tests marl_cli)
