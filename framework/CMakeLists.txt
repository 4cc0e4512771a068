marl_add_component(marl_framework_core CORE SOURCES
  core/env.cc core/batched_env.cc core/compute_threads.cc core/policy_export.cc core/io.cc core/folder_lock.cc core/stop_signal.cc core/registry.cc core/plugin.cc
  config/value.cc config/params.cc config/loader.cc
  io/tensorboard.cc
  train/experiment.cc train/table_file.cc train/progress.cc train/statistics.cc train/episode.cc
  train/evaluation_summary.cc train/evaluation_log.cc train/inference_timing.cc train/run_folder.cc train/trainer.cc train/population.cc
  experiments/sweep.cc experiments/results_store.cc experiments/report.cc experiments/marl_eval_export.cc
  experiments/aggregate_statistics.cc experiments/aggregate_report.cc
  cli/commands.cc cli/check_env.cc
  DEPENDS ZLIB::ZLIB)
# The learners' building blocks (libmarl.so).
if(MARL_BUILD_LEARNERS)
  add_subdirectory(replay)
  add_subdirectory(nn)
endif()

# Sweeps across MPI ranks (`mpirun -np K marl sweep ...`, experiments/sweep_mpi.h), through the MPI C
# API, when CMake finds an MPI (Debian: openmpi-bin libopenmpi-dev). Only experiments/sweep_mpi.cc
# includes <mpi.h>; the sweep command and sweep.cc learn of it through MARL_HAVE_MPI.
# -DCMAKE_DISABLE_FIND_PACKAGE_MPI=ON builds without it. FindMPI's C component checks its
# compiler wrapper with a C test program, so C is enabled (no marl source is C).
include(CheckLanguage)
check_language(C)
if(CMAKE_C_COMPILER)
  enable_language(C)
  find_package(MPI COMPONENTS C)
endif()
if(MPI_C_FOUND)
  message(STATUS "marl: MPI sweeps enabled (MPI ${MPI_C_VERSION}, ${MPIEXEC_EXECUTABLE})")
  marl_add_component(marl_sweep_mpi CORE SOURCES experiments/sweep_mpi.cc DEPENDS MPI::MPI_C)
  set_source_files_properties(cli/commands.cc experiments/sweep.cc PROPERTIES COMPILE_DEFINITIONS MARL_HAVE_MPI)
else()
  message(STATUS "marl: MPI not found: `marl sweep` runs its local pool only, and refuses to run under mpirun "
                 "(install openmpi-bin and libopenmpi-dev, scripts/install_deps.sh, for sweeps across MPI ranks)")
endif()
