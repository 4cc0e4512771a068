# The uavbs scenario: indoor users served by UAV base stations (scenarios/uavbs/MODEL.md).

# Pure physics: geometry, path loss, SINR, MCS, energy.
marl_add_component(marl_uavbs_physics CORE SOURCES geometry.cc path_loss.cc sinr.cc mcs.cc energy.cc)
# The channel kernels (path_loss.cc) are plain loops left to the auto-vectoriser. None of these
# options changes a result: errno and floating-point traps are never used (they let sqrt and
# selects vectorise), the dynamic cost model lets GCC vectorise at -O2 loops whose trip count is
# not a multiple of the vector width, and no contraction into fused multiply-adds keeps the
# kernel and the per-pair path (which shares geometry.cc's arithmetic) bit-identical on every
# machine.
set_source_files_properties(geometry.cc path_loss.cc PROPERTIES COMPILE_OPTIONS
  "$<$<CXX_COMPILER_ID:GNU,Clang>:-fno-math-errno;-fno-trapping-math;-ffp-contract=off>;$<$<CXX_COMPILER_ID:GNU>:-fvect-cost-model=dynamic>")

# The environment (registered as scenario "uavbs"), its configuration (uavbs_params.cc: the
# parameters and from_params; layout_file.cc: the layout CSV), the readers of its commands' input
# (uavbs_inputs.cc) and the commands (marl probe, marl rollout).
marl_add_component(marl_scenario_uavbs CORE SOURCES uavbs_env.cc uavbs_params.cc layout_file.cc trace.cc uavbs_inputs.cc
  uavbs_commands.cc DEPENDS marl_uavbs_physics)

# The full-information baselines on uavbs (adapters of cbba and planner, registered beside the
# scenario rather than in the algorithms' folders, which name no scenario).
add_subdirectory(baselines)
