marl_add_test(marl_uavbs_physics_tests SOURCES test_uavbs_physics.cc)
marl_add_test(marl_uavbs_env_tests SOURCES test_uavbs_env.cc test_uavbs_entities.cc test_uavbs_cli.cc alloc_counter.cc)
target_compile_definitions(marl_uavbs_env_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_uavbs_env_tests marl_cli)
# The full-information baselines on uavbs (scenarios/uavbs/baselines/).
marl_add_test(marl_uavbs_baselines_tests SOURCES test_uavbs_baselines.cc)
# Extreme but valid configs through the trainer with the dqn cpu preset and the baselines.
marl_add_test(marl_uavbs_extreme_tests SOURCES test_uavbs_extreme.cc)
# The evaluation outputs of uavbs runs (metrics, eval_trace.json) and scripts/plot.py's figures.
marl_add_test(marl_uavbs_eval_tests SOURCES test_uavbs_eval.cc)
target_compile_definitions(marl_uavbs_eval_tests PRIVATE MARL_BINARY_PATH="$<TARGET_FILE:marl_cli>")
add_dependencies(marl_uavbs_eval_tests marl_cli)
# The main job's preset trains to full association (minutes): label "learning".
marl_add_test(marl_uavbs_learning_tests SOURCES test_uavbs_learning.cc LABELS learning LINK marl_torch)
# scenarios/uavbs/MODEL.md's reference values, regenerated from the equations by a Python
# implementation of its own (the C++ tests assert the same values of the C++ code).
add_test(NAME UavbsModel.ReferenceValuesRegenerateFromTheEquations
  COMMAND python3 ${PROJECT_SOURCE_DIR}/scripts/uavbs_reference_values.py --check)
set_tests_properties(UavbsModel.ReferenceValuesRegenerateFromTheEquations PROPERTIES LABELS unit)
